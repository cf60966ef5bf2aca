"""Each run records where it was computed (``meta["build"]``, ``metrics.json``): the CPU model and the builds of
the numerical libraries, the condition under which two runs promise identical figures."""

import csv
import importlib.metadata
import json

import numpy as np

from pinavoid import build_simulation, load_result, load_scenario
from pinavoid.cli import main
from pinavoid.provenance import LIBRARIES, build_info, cpu_model, same_build
from test_cli import short, write_scene


def test_the_build_names_the_cpu_and_every_library():
    info = build_info()
    assert info["cpu"] == cpu_model() and info["cpu"] not in ("", "unknown")
    for name, dist in LIBRARIES.items():
        assert info[name] == importlib.metadata.version(dist)
    assert info["numpy"] == np.__version__
    assert info["blas_lapack"] and all(isinstance(line, str) and line for line in info["blas_lapack"])
    assert any("openblas" in line.lower() or "mkl" in line.lower() for line in info["blas_lapack"])
    info["cpu"] = "changed"  # a copy: the process's record is not changed by a caller
    assert build_info()["cpu"] == cpu_model()


def test_same_build_tells_machines_apart():
    info = build_info()
    assert same_build(info, build_info())
    assert same_build(info, json.loads(json.dumps(info)))  # lists, not tuples, after JSON
    other_cpu = {**info, "cpu": "AMD EPYC 7B13 64-Core Processor"}
    other_blas = {**info, "blas_lapack": ["openblas 0.3.21 (Zen kernel) libopenblas.so"]}
    other_numpy = {**info, "numpy": "1.26.4"}
    assert not any(same_build(info, o) for o in (other_cpu, other_blas, other_numpy, None, {}))
    assert same_build(info, {**info, "system": "another kernel release"})  # the OS release changes no rounding


def test_a_run_records_its_build_in_meta_metrics_json_and_csv(tmp_path):
    scene = write_scene(tmp_path, short(duration=0.05))
    out = tmp_path / "run"
    assert main(["run", str(scene), "--quiet", "--no-plots", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert same_build(metrics["build"], build_info())
    assert same_build(load_result(out).meta["build"], build_info())
    result = build_simulation(load_scenario(str(scene)), "none").run()
    assert result.meta["build"] == result.metrics()["build"] == build_info()
    compared = tmp_path / "compare"
    assert main(["compare", str(scene), "--strategies", "none,force", "--quiet", "--out", str(compared)]) == 0
    with (compared / "comparison.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [row["build.cpu"] for row in rows] == [cpu_model()] * 2  # one column per field of the record
    assert rows[0]["build.blas_lapack"] == "; ".join(build_info()["blas_lapack"])
    assert "build" not in rows[0]
