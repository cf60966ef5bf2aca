"""pinavoid sweep on Dask under faults (a worker killed during a point, a point that raises, the sweep itself
SIGKILLed) and across workers (a point's metrics bit-identical on each worker and in ``pinavoid run``: the promise
holds on the same machine and library build, which each run's ``build`` record names).

The faults are injected by replacing ``sweep.run_point`` (looked up when each point is submitted) with a function
of this module; the workers import it by name, as they share this process's ``sys.path``. The tests that kill no
worker share one two-worker cluster, reached with ``--scheduler``.
"""

import contextlib
import csv
import json
import logging
import os
import signal
import subprocess
import sys
import time
from functools import partial
from pathlib import Path

import dask
import pytest
from distributed import Client, LocalCluster

from pinavoid.cli import main
from pinavoid.experiments import sweep as sweep_module
from pinavoid.provenance import same_build
from pinavoid.scenarios import load_scenario
from test_cli import short, write_scene

TIMING = {"wall_time_s", "realtime_factor"}  # all that may differ between two runs of a point (one build)


@pytest.fixture(scope="module")
def cluster():
    """A running two-worker cluster on loopback, for ``--scheduler``."""
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
                      silence_logs=logging.ERROR) as running:  # fmt: skip
        yield running


def untimed(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k not in TIMING}


def records_of(out: Path) -> dict[float, dict]:
    """The records under ``out/points``, by their control.Kn."""
    records = [json.loads(p.read_text()) for p in sorted((out / "points").glob("*.json"))]
    return {r["params"]["control.Kn"]: r for r in records}


def _kill_worker_once(marker: str, kn: float, config, base_dir, strategy, values):
    """On a worker: the point at control.Kn = ``kn`` SIGKILLs its own worker process, the first time only (the
    process that creates ``marker`` writes its pid there); every point's record also gets the pid that ran it."""
    if values["control.Kn"] == kn:
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            pass
        else:
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            os.kill(os.getpid(), signal.SIGKILL)
    return {**sweep_module.run_point(config, base_dir, strategy, values), "pid": os.getpid()}


def _kill_worker_always(kn: float, config, base_dir, strategy, values):
    if values["control.Kn"] == kn:
        os.kill(os.getpid(), signal.SIGKILL)
    return sweep_module.run_point(config, base_dir, strategy, values)


def _raise_at(kn: float, config, base_dir, strategy, values):
    if values["control.Kn"] == kn:
        raise RuntimeError(f"boom at Kn={kn}")
    return sweep_module.run_point(config, base_dir, strategy, values)


def test_a_killed_worker_reruns_its_point_elsewhere(tmp_path, monkeypatch):
    scene = write_scene(tmp_path, short(duration=0.1))
    marker = tmp_path / "killed.pid"
    monkeypatch.setattr(sweep_module, "run_point", partial(_kill_worker_once, str(marker), 20.0))
    out = tmp_path / "s"
    args = ["sweep", str(scene), "--param", "control.Kn=10,20,30,40", "--workers", "2", "--out", str(out), "--quiet"]
    assert main(args) == 0
    killed = int(marker.read_text())  # the point did kill its worker...
    records = records_of(out)
    assert sorted(records) == [10.0, 20.0, 30.0, 40.0]  # ...and nothing is lost
    assert all(r["metrics"]["status"] == "ok" and r["metrics"]["steps"] == 100 for r in records.values())
    assert records[20.0]["pid"] != killed  # run again in another worker process
    # and the rerun gives the metrics of the same point run here, bit for bit
    monkeypatch.undo()
    scenario = load_scenario(str(scene))
    here = sweep_module.run_point(scenario.config, str(scenario.base_dir), "force", {"control.Kn": 20.0})
    assert untimed(records[20.0]["metrics"]) == json.loads(json.dumps(untimed(here["metrics"])))


def test_a_point_whose_workers_keep_dying_is_recorded_as_failed(tmp_path, monkeypatch, capsys):
    scene = write_scene(tmp_path, short(duration=0.1))
    monkeypatch.setattr(sweep_module, "run_point", partial(_kill_worker_always, 20.0))
    out = tmp_path / "s"
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):  # KilledWorker on the first death
        code = main(["sweep", str(scene), "--param", "control.Kn=10,20,30", "--workers", "1", "--out", str(out),
                     "--quiet"])  # fmt: skip
    assert code == 1
    records = records_of(out)
    assert sorted(records) == [10.0, 20.0, 30.0]  # the other points ran, on the worker started again
    assert records[10.0]["metrics"]["status"] == records[30.0]["metrics"]["status"] == "ok"
    assert records[20.0]["metrics"]["status"] == "failed"
    assert records[20.0]["metrics"]["error"].startswith("KilledWorker: ")
    assert "pinavoid: point [force] control.Kn=20.0 failed: KilledWorker: " in capsys.readouterr().err


def test_a_point_that_raises_is_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch, capsys, cluster):
    scene = write_scene(tmp_path, short(duration=0.1))
    monkeypatch.setattr(sweep_module, "run_point", partial(_raise_at, 20.0))
    out = tmp_path / "s"
    args = ["sweep", str(scene), "--param", "control.Kn=10,20,30", "--scheduler", cluster.scheduler_address,
            "--out", str(out), "--quiet"]  # fmt: skip
    assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["pinavoid: point [force] control.Kn=20.0 failed: RuntimeError: boom at Kn=20.0"]
    records = records_of(out)
    assert sorted(records) == [10.0, 20.0, 30.0]
    failed = records[20.0]
    assert failed["metrics"]["status"] == "failed" and failed["metrics"]["error"] == "RuntimeError: boom at Kn=20.0"
    assert "_raise_at" in failed["traceback"] and "RuntimeError: boom" in failed["traceback"]
    assert all(records[kn]["metrics"]["status"] == "ok" and records[kn]["metrics"]["steps"] == 100 for kn in (10, 30))
    with (out / "sweep.csv").open() as f:
        rows = {float(row["control.Kn"]): row for row in csv.DictReader(f)}
    assert rows[20.0]["status"] == "failed" and rows[20.0]["error"] == "RuntimeError: boom at Kn=20.0"
    assert rows[10.0]["status"] == "ok" and rows[10.0]["steps"] == "100"

    # --resume runs the failed point again (here it now succeeds) and leaves the finished ones alone
    monkeypatch.undo()
    kept = {p: p.stat().st_mtime_ns for p in (out / "points").glob("*.json") if "20.0" not in p.name}
    assert len(kept) == 2
    assert main([*args, "--resume"]) == 0
    assert all(p.stat().st_mtime_ns == t for p, t in kept.items())
    assert records_of(out)[20.0]["metrics"]["status"] == "ok"


def test_a_sigkilled_sweep_leaves_whole_points_and_resume_completes_it(tmp_path, cluster):
    scene = write_scene(tmp_path, short(duration=1.0))
    out = tmp_path / "s"
    kns = [float(k) for k in range(10, 110, 10)]
    args = ["sweep", str(scene), "--param", "control.Kn=" + ",".join(f"{k:g}" for k in kns), "--out", str(out),
            "--quiet"]  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-m", "pinavoid", *args, "--workers", "2"], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 60.0
        while not list(out.glob("points/*.json")):
            assert proc.poll() is None and time.monotonic() < deadline, "the sweep ended before writing a point"
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=10) == -signal.SIGKILL
    finally:
        with contextlib.suppress(ProcessLookupError):  # its LocalCluster's workers, in the session it leads
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    written = sorted(out.glob("points/*.json"))
    assert 1 <= len(written) < len(kns)  # killed mid-run
    for path in written:  # every point on disk is whole
        record = json.loads(path.read_text())
        assert record["metrics"]["status"] == "ok" and record["metrics"]["steps"] == 1000
    assert not (out / "sweep.csv").exists()
    # what a kill during a write would leave: a temporary file, never read as a point, removed by the next run
    (out / "points" / f"{written[0].stem}.12345.tmp").write_text('{"strategy": "force", "met')
    kept = {p: p.stat().st_mtime_ns for p in written}

    assert main([*args, "--resume", "--scheduler", cluster.scheduler_address]) == 0
    assert all(p.stat().st_mtime_ns == t for p, t in kept.items())
    records = records_of(out)
    assert sorted(records) == kns
    assert all(r["metrics"]["status"] == "ok" and r["metrics"]["steps"] == 1000 for r in records.values())
    assert not list(out.glob("points/*.tmp"))
    with (out / "sweep.csv").open() as f:
        assert sorted(float(row["control.Kn"]) for row in csv.DictReader(f)) == kns


def test_a_point_is_bit_identical_on_each_worker_and_in_pinavoid_run_of_one_build(tmp_path, cluster):
    scene = write_scene(tmp_path, short(duration=0.2))
    out = tmp_path / "s"
    args = ["sweep", str(scene), "--param", "control.Kn=10,20", "--scheduler", cluster.scheduler_address,
            "--out", str(out), "--quiet"]  # fmt: skip
    assert main(args) == 0
    swept = records_of(out)
    assert untimed(swept[10.0]["metrics"]) != untimed(swept[20.0]["metrics"])  # K_n matters: not a vacuous check
    scenario = load_scenario(str(scene))
    with Client(cluster) as client:  # the same point pinned to each of the two workers
        workers = sorted(client.scheduler_info()["workers"])
        assert len(workers) == 2
        futures = [client.submit(sweep_module.run_point, scenario.config, str(scenario.base_dir), "force",
                                 {"control.Kn": 10.0}, workers=[w], allow_other_workers=False, pure=False)
                   for w in workers]  # fmt: skip
        on_each = [json.loads(json.dumps(r["metrics"])) for r in client.gather(futures)]
    run_scene = write_scene(tmp_path, short(duration=0.2).replace("Kn = 30.0", "Kn = 10.0"), "kn10.toml")
    assert main(["run", str(run_scene), "--no-plots", "--quiet", "--out", str(tmp_path / "run")]) == 0
    plain = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert plain["steps"] == 200 and plain["min_clearance_m"] is not None
    builds = [swept[10.0]["metrics"]["build"], on_each[0]["build"], on_each[1]["build"], plain["build"]]
    assert all(same_build(builds[0], b) for b in builds)  # the condition of the promise: one machine, one build
    assert untimed(swept[10.0]["metrics"]) == untimed(on_each[0]) == untimed(on_each[1]) == untimed(plain)
