"""End-to-end tests of the command line and of scenario validation (exit code 2, one line, nothing written)."""

import csv
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from pinavoid.cli import main
from pinavoid.scenarios import load_scenario
from pinavoid.scenarios.loader import BUILTIN_DIR

PAPER = (BUILTIN_DIR / "paper-fig2.toml").read_text()


def write_scene(tmp_path: Path, text: str = PAPER, name: str = "scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def short(text: str = PAPER, duration: float = 0.3) -> str:
    return text.replace("duration = 9.0", f"duration = {duration}")


def test_default_run_from_the_console_script(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "pinavoid", "run", "--quiet", "--out", str(out)], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("scenario", "strategy", "steps", "dt_s", "sim_time_s", "wall_time_s", "realtime_factor",
                "min_clearance_m", "contact_steps", "max_tracking_error_m", "rms_tracking_error_m",
                "mean_manipulability", "max_abs_torque_Nm"):  # fmt: skip
        assert key in metrics
    assert metrics["scenario"] == "paper-fig2" and metrics["strategy"] == "force"
    assert metrics["min_clearance_m"] > 0.0 and metrics["max_tracking_error_m"] < 0.03
    with np.load(out / "trajectory.npz") as data:
        for key in ("t", "q", "dq", "tau", "tau_task", "tau_null", "tau_obstacle", "tau_bias", "x", "xd",
                    "xd_dot", "xd_ddot", "clearance", "manipulability"):  # fmt: skip
            assert data[key].shape[0] == metrics["steps"] == 9000
    for png in ("configurations", "tracking_error", "clearance", "manipulability", "torques"):
        assert (out / f"{png}.png").stat().st_size > 10_000


def test_dynamics_override_runs_the_compiled_loop(tmp_path, capsys):
    """`--dynamics compiled` runs the compiled loop (the same run as the default to round-off); a bad value is
    refused with one line and exit 2."""
    scene = write_scene(tmp_path, short())
    runs = {}
    for dynamics in ("compiled", None):
        out = tmp_path / str(dynamics)
        extra = [] if dynamics is None else ["--dynamics", dynamics]
        assert main(["run", str(scene), "--quiet", "--no-plots", "--out", str(out), *extra]) == 0
        runs[dynamics] = json.loads((out / "metrics.json").read_text())
        with np.load(out / "trajectory.npz") as data:
            runs[dynamics]["q"] = data["q"]
    np.testing.assert_allclose(runs["compiled"]["q"], runs[None]["q"], atol=1e-11)
    assert runs["compiled"]["min_clearance_m"] == pytest.approx(runs[None]["min_clearance_m"], abs=1e-12)
    assert main(["run", str(scene), "--dynamics", "numpy", "--out", str(tmp_path / "bad")]) == 2
    assert "sim.dynamics: unknown value 'numpy'; allowed: pinocchio, compiled" in capsys.readouterr().err
    # asked for, but not covered: the summary says which loop ran and why
    for strategy, line, extra in (("force", None, []), ("tactile", None, []),
                                  ("force", "the per-step loop, not the compiled one: ", ["--safety"])):  # fmt: skip
        out = tmp_path / f"{strategy}{len(extra)}"
        assert main(["run", str(scene), "--dynamics", "compiled", "--strategy", strategy, "--no-plots", "--out",
                     str(out), *extra]) == 0  # fmt: skip
        printed = capsys.readouterr().out
        assert (line is not None and line in printed) or (line is None and "per-step loop" not in printed)


def test_strategy_override_and_summary(tmp_path, capsys):
    scene = write_scene(tmp_path, short())
    out = tmp_path / "none"
    assert main(["run", str(scene), "--strategy", "none", "--out", str(out), "--no-plots"]) == 0
    printed = capsys.readouterr().out
    assert "[none]" in printed and "min clearance to the obstacles +" in printed
    # the planar arm's effort limits are reported, not enforced: the summary says saturation is off
    assert "max |tau|/tau_max" in printed and "(saturation off: robot.saturate = false" in printed
    assert json.loads((out / "metrics.json").read_text())["strategy"] == "none"
    assert not list(out.glob("*.png"))


def test_summary_says_what_each_figure_means():
    from pinavoid.cli.main import summary

    m = {"realtime_factor": 0.5, "sim_time_s": 1.0, "steps": 1000, "dt_s": 0.001, "wall_time_s": 2.0,
         "min_clearance_m": None, "contact_steps": 0, "min_self_clearance_m": 0.01, "self_contact_steps": 0,
         "max_tracking_error_m": 1e-3, "rms_tracking_error_m": 5e-4, "max_orientation_error_deg": 0.5,
         "mean_manipulability": 0.1, "max_abs_torque_Nm": 30.0, "max_effort_ratio": 1.2, "saturated_steps": 7,
         "min_joint_limit_margin_rad": -0.01, "max_joint_limit_violation_rad": 0.01, "max_contact_force_N": 10.0,
         "contact_impulse_Ns": 0.5, "max_penetration_m": 1e-3}  # fmt: skip
    text = summary("s", "force", m, Path("out"), meta={"saturate": True, "contact": "compliant"})
    assert "2.0x slower than real time" in text and "no obstacles" in text and "min self-clearance +0.0100 m" in text
    assert "max |tau|/tau_max 1.20 before saturation (7 steps saturated at the effort limits)" in text
    assert "contact in the plant: peak force 10.0 N" in text and "orientation error max 0.500 deg" in text
    assert "joint limits exceeded by up to 0.010 rad" in text
    off = summary("s", "force", m, Path("out"), meta={"saturate": False, "contact": "none"})
    assert "(saturation off: robot.saturate = false, applied as commanded)" in off and "contact in" not in off


def test_planar_urdf_subcommand(tmp_path):
    path = tmp_path / "planar3.urdf"
    assert main(["planar-urdf", "3", "-o", str(path)]) == 0
    from pinavoid.model import Robot

    assert Robot(path).nv == 3


def test_scenarios_listed(capsys):
    assert main(["scenarios"]) == 0
    assert "paper-fig2" in capsys.readouterr().out


def test_scenario_urdf_relative_to_file(tmp_path):
    (tmp_path / "robots").mkdir()
    main(["planar-urdf", "10", "-o", str(tmp_path / "robots" / "arm.urdf")])
    scene = write_scene(tmp_path, short().replace('urdf = "planar10"', 'urdf = "robots/arm.urdf"'))
    assert main(["run", str(scene), "--quiet", "--no-plots", "--out", str(tmp_path / "o")]) == 0


BAD = [
    ("unknown key", lambda t: t.replace("Kv = 80.0", "Kv = 80.0\nKd = 3.0"), "control.Kd: unknown key"),
    ("missing field", lambda t: t.replace("task_frame = \"tip\"\n", ""), "robot.task_frame: missing required"),
    ("wrong type", lambda t: t.replace("Kp = 1000.0", 'Kp = "high"'), "control.Kp: expected a number"),
    ("negative radius", lambda t: t.replace("radius = 0.25              # [m]", "radius = -0.25"),
     "obstacles[0].radius: must be > 0"),
    ("negative gain", lambda t: t.replace("Kn = 30.0", "Kn = -30.0"), "control.Kn: must be >= 0"),
    ("q0 length", lambda t: t.replace("q0 = [1.5707963, -0.4,", "q0 = [1.5707963,"), "robot.q0: expected 10"),
    ("unknown frame", lambda t: t.replace('task_frame = "tip"', 'task_frame = "hand"'),
     "robot.task_frame: frame 'hand' not in the model"),
    ("missing urdf", lambda t: t.replace('urdf = "planar10"', 'urdf = "nowhere.urdf"'), "robot.urdf: URDF"),
    ("unknown strategy", lambda t: t.replace('strategy = "force"', 'strategy = "magic"'),
     "control.strategy: unknown value 'magic'; allowed: force, velocity-mk, velocity-pinv, none"),
    ("waypoint width", lambda t: t.replace("[6.0, -1.5]", "[6.0, -1.5, 0.0]"), "path.waypoints"),
    ("shape field", lambda t: t.replace("radius = 0.25              # [m]", "size = [1.0, 1.0, 1.0]"),
     "obstacles[0].radius: required for shape 'sphere'"),
    ("not toml", lambda t: t + "\n[[[", "not valid TOML"),
    ("tuning length", lambda t: t + "\n[tuning.force]\nKp = [1.0, 2.0, 3.0]\n",
     "tuning.force.Kp: expected a number or 2 numbers (one per task row), got 3"),
    ("no step", lambda t: t.replace("duration = 0.3", "duration = 0.0004"),
     "sim.duration: must be at least one control period (control.dt = 0.001 s)"),
    ("task not reachable", lambda t: t.replace('task = "xy"  ', 'task = "xyz" ').replace(
        "[[6.0, -1.5], [7.0, 0.5], [6.0, 2.5], [4.0, 3.5]]", "[[6.0, -1.5, 0.0]]"),
     "robot.task: the task rows 'xyz' of frame 'tip' are not all controllable at q0 (J has rank 2 of 3)"),
    ("base frame", lambda t: t.replace('task_frame = "tip"', 'task_frame = "universe"'),
     "robot.task: the task rows 'xy' of frame 'universe' are not all controllable"),
]  # fmt: skip


@pytest.mark.parametrize("label, edit, message", BAD, ids=[b[0] for b in BAD])
def test_bad_scenarios_exit_2_with_one_line(tmp_path, label, edit, message):
    scene = write_scene(tmp_path, edit(short()))
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "pinavoid", "run", str(scene), "--quiet", "--out", str(out)],
        capture_output=True, text=True, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("pinavoid: error: ")
    assert message in lines[0]
    assert "Traceback" not in proc.stderr
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name != "scene.toml"]


def test_unparsable_urdf_and_bad_strategy_flag(tmp_path, capsys):
    (tmp_path / "bad.urdf").write_text("<robot name='x'><link name='a'>")
    scene = write_scene(tmp_path, short().replace('urdf = "planar10"', 'urdf = "bad.urdf"'))
    assert main(["run", str(scene), "--quiet", "--out", str(tmp_path / "o")]) == 2
    assert "cannot parse URDF" in capsys.readouterr().err
    assert main(["run", str(write_scene(tmp_path, short(), "ok.toml")), "--strategy", "magic"]) == 2
    allowed = "allowed: force, velocity-mk, velocity-pinv, none"
    assert f"strategy: unknown strategy 'magic'; {allowed}" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_diverged_run_keeps_partial_results(tmp_path, capsys):
    scene = write_scene(tmp_path, short(duration=5.0).replace("dt = 0.001", "dt = 0.05"))
    out = tmp_path / "div"
    assert main(["run", str(scene), "--quiet", "--no-plots", "--out", str(out)]) == 1
    assert "diverged" in capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "diverged" and 0 < metrics["steps"] < 100


def test_builtin_scenario_is_valid_toml_with_units():
    document = tomllib.loads(PAPER)
    assert document["control"]["strategy"] == "force"
    assert load_scenario("paper-fig2").config["robot"]["friction"] == 0.5


def test_compare_writes_tables_and_overlays(tmp_path, capsys):
    scene = write_scene(tmp_path, short(duration=0.4))
    out = tmp_path / "cmp"
    assert main(["compare", str(scene), "--strategies", "force,velocity-mk,none", "--out", str(out), "--quiet"]) == 0
    table = (out / "comparison.md").read_text()
    assert table.count("\n| ") == 4  # header + three strategies
    for name in ("force", "velocity-mk", "none"):
        assert f"| {name} | ok |" in table
        assert json.loads((out / name / "metrics.json").read_text())["strategy"] == name
    rows = (out / "comparison.csv").read_text().splitlines()
    header = rows[0].split(",")
    for key in ("strategy", "min_clearance_m", "max_joint_speed_rad_s", "max_force_N", "max_avoid_speed_m_s",
                "min_singular_value", "oscillation_index_per_s", "Kn"):  # fmt: skip
        assert key in header
    assert len(rows) == 4
    kn = {r["strategy"]: float(r["Kn"]) for r in csv.DictReader(rows)}
    assert kn == {"force": 30.0, "velocity-mk": 100.0, "none": 30.0}  # [tuning.velocity-mk]
    for png in ("clearance", "tracking_error", "manipulability", "torques", "configurations"):
        assert (out / f"{png}.png").stat().st_size > 10_000


def test_compare_rejects_unknown_strategies(tmp_path, capsys):
    assert main(["compare", "--strategies", "force,magic", "--out", str(tmp_path / "c")]) == 2
    assert "--strategies: unknown strategy magic; allowed: force, velocity-mk, velocity-pinv, none" in (
        capsys.readouterr().err
    )
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("command", ["run", "compare"])
def test_output_folder_that_cannot_be_made_exits_2_before_running(tmp_path, capsys, command):
    scene = write_scene(tmp_path, short())
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    for out, message in ((blocker, "exists and is not a folder"), (blocker / "sub", "is a file, so")):
        assert main([command, str(scene), "--quiet", "--out", str(out)]) == 2
        assert message in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "scene.toml"]


def test_planar_urdf_onto_a_folder_exits_2(tmp_path, capsys):
    assert main(["planar-urdf", "3", "-o", str(tmp_path)]) == 2
    assert "--output: " in capsys.readouterr().err


def test_compare_runs_a_repeated_strategy_once(tmp_path):
    scene = write_scene(tmp_path, short(duration=0.05))
    out = tmp_path / "c"
    assert main(["compare", str(scene), "--strategies", "none,none", "--out", str(out), "--quiet"]) == 0
    assert (out / "comparison.md").read_text().count("| none |") == 1


def test_plots_draw_every_obstacle_shape(tmp_path):
    from pinavoid import build_simulation, scenario_from_dict
    from pinavoid.results import write_run

    document = tomllib.loads(short(duration=0.05))
    document["obstacles"] = [
        {"name": "b", "shape": "box", "position": [2.0, 2.0, 0.0], "size": [0.3, 0.2, 0.2], "rpy": [0.0, 0.0, 0.5]},
        {"name": "c", "shape": "cylinder", "position": [3.0, 0.0, 0.0], "radius": 0.1, "length": 0.5},
        {"name": "k", "shape": "capsule", "position": [1.0, 2.5, 0.0], "rpy": [0.0, 1.5708, 0.0],
         "radius": 0.1, "length": 0.5},
    ]  # fmt: skip
    sim = build_simulation(scenario_from_dict(document))
    written = write_run(sim.run(), tmp_path / "o", scene=sim)
    assert (tmp_path / "o" / "configurations.png") in written
    assert (tmp_path / "o" / "configurations.png").stat().st_size > 10_000
