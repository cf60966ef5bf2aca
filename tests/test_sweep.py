"""pinavoid sweep: the grid on a Dask LocalCluster, points written as they finish, --resume, bad input."""

import csv
import json

import pytest

from pinavoid.cli import main
from pinavoid.errors import ConfigError
from pinavoid.experiments.sweep import apply_param, parse_param
from test_cli import short, write_scene


def test_parse_param_checks_the_schema():
    assert parse_param("control.Kn=3,10,30").values == (3.0, 10.0, 30.0)
    assert parse_param("sim.substeps=1,2").values == (1, 2)
    assert parse_param("control.inverse=consistent,pinv").values == ("consistent", "pinv")
    with pytest.raises(ConfigError, match=r"control\.Kd: no such field in the scenario schema; control has: .*Kn"):
        parse_param("control.Kd=1,2")
    with pytest.raises(ConfigError, match=r"control\.Kn: expected a number or an array of numbers"):
        parse_param("control.Kn=3,high")
    with pytest.raises(ConfigError, match=r"control\.Kn: must be >= 0"):
        parse_param("control.Kn=-1")
    with pytest.raises(ConfigError, match="cannot be swept"):
        parse_param("robot.q0=1")
    with pytest.raises(ConfigError, match="expected PATH=V1,V2"):
        parse_param("control.Kn")
    with pytest.raises(ConfigError, match="chosen with --strategies"):
        parse_param("control.strategy=none,force")
    assert parse_param("tuning.force.Ks=100,200").values == (100.0, 200.0)


def test_swept_control_value_wins_over_tuning():
    document = {"control": {"Kn": 30.0}, "tuning": {"velocity-mk": {"Kn": 100.0, "v_max": 2.0}}}
    apply_param(document, "control.Kn", 3.0)
    assert document == {"control": {"Kn": 3.0}, "tuning": {"velocity-mk": {"v_max": 2.0}}}
    apply_param(document, "tuning.velocity-mk.v_max", 0.5)
    assert document["tuning"]["velocity-mk"] == {"v_max": 0.5}


def test_point_ids_are_exact_and_tied_to_the_scenario():
    from pinavoid import load_scenario
    from pinavoid.experiments.sweep import point_id, scenario_digest

    assert point_id("force", {"control.Kp": 1000000.0}) != point_id("force", {"control.Kp": 1000001.0})
    base = load_scenario()
    assert scenario_digest(base) != scenario_digest(base.with_overrides(sim={"duration": 1.0}))
    assert point_id("force", {"control.Kn": 3.0}, "a") != point_id("force", {"control.Kn": 3.0}, "b")


def test_sweep_on_a_local_cluster_and_resume(tmp_path, capsys):
    scene = write_scene(tmp_path, short(duration=0.3))
    out = tmp_path / "sweep"
    args = ["sweep", str(scene), "--param", "control.Kn=3,30", "--param", "control.Ks=100,1000",
            "--strategies", "force,velocity-mk", "--workers", "2", "--out", str(out), "--quiet"]  # fmt: skip
    assert main(args) == 0
    points = sorted((out / "points").glob("*.json"))
    assert len(points) == 8  # 2 x 2 x 2 strategies
    records = [json.loads(p.read_text()) for p in points]
    assert {(r["strategy"], r["params"]["control.Kn"], r["params"]["control.Ks"]) for r in records} == {
        (s, kn, ks) for s in ("force", "velocity-mk") for kn in (3.0, 30.0) for ks in (100.0, 1000.0)
    }
    assert all(r["metrics"]["steps"] == 300 and r["metrics"]["status"] == "ok" for r in records)
    with (out / "sweep.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 8 and {"control.Kn", "control.Ks", "min_clearance_m", "oscillation_index_per_s"} <= set(rows[0])
    assert (out / "sweep.md").read_text().count("\n| ") == 9
    for key in ("min_clearance_m", "max_tracking_error_m", "oscillation_index_per_s"):
        assert (out / f"sweep_{key}.png").stat().st_size > 10_000

    # an interrupted sweep: one point lost, one half-written; --resume recomputes exactly those two
    points[0].unlink()
    points[1].write_text("{not json")
    kept = {p: p.stat().st_mtime_ns for p in points[2:]}
    assert main([*args, "--resume"]) == 0
    assert all(p.stat().st_mtime_ns == t for p, t in kept.items())
    assert points[0].exists() and json.loads(points[1].read_text())["metrics"]["steps"] == 300


def test_resume_does_not_reuse_points_of_an_edited_scenario(tmp_path):
    out = tmp_path / "s"
    first = write_scene(tmp_path, short(duration=0.05), "a.toml")
    second = write_scene(tmp_path, short(duration=0.1), "b.toml")
    base = ["--param", "control.Kn=10", "--workers", "1", "--out", str(out), "--quiet"]
    assert main(["sweep", str(first), *base]) == 0
    assert main(["sweep", str(second), *base, "--resume"]) == 0
    records = [json.loads(p.read_text()) for p in (out / "points").glob("*.json")]
    assert sorted(r["metrics"]["steps"] for r in records) == [50, 100]
    with (out / "sweep.csv").open() as f:
        assert [row["steps"] for row in csv.DictReader(f)] == ["100"]


def test_sweep_unreachable_scheduler_exits_2(tmp_path, capsys):
    out = tmp_path / "s"
    args = ["sweep", "paper-fig2", "--param", "control.Kn=1", "--scheduler", "notanaddress::", "--out", str(out)]
    assert main(args) == 2
    assert "--scheduler: cannot connect to 'notanaddress::'" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(
    "param, message",
    [
        ("control.Kd=1,2", "control.Kd: no such field"),
        ("control.Kn=fast", "control.Kn: expected a number"),
        ("controls.Kn=1", "controls.Kn: no such field"),
    ],
)
def test_sweep_bad_params_exit_2(tmp_path, capsys, param, message):
    out = tmp_path / "s"
    assert main(["sweep", "paper-fig2", "--param", param, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists()


def test_sweep_unknown_strategy_exit_2(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["sweep", "paper-fig2", "--param", "control.Kn=1", "--strategies", "magic", "--out", str(out)]) == 2
    assert "unknown strategy magic" in capsys.readouterr().err
    assert not out.exists()


def test_sweep_on_a_running_scheduler(tmp_path):
    """--scheduler ADDRESS: the grid goes to an existing cluster (here one started on loopback for the test)."""
    import logging

    from distributed import LocalCluster

    scene = write_scene(tmp_path, short(duration=0.2))
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster:  # fmt: skip
        out = tmp_path / "remote"
        code = main(["sweep", str(scene), "--param", "control.Kn=10,20", "--scheduler", cluster.scheduler_address,
                     "--out", str(out), "--quiet"])  # fmt: skip
        assert code == 0
        assert len(list((out / "points").glob("*.json"))) == 2
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
