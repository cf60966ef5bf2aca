"""Long runs (issue 9): a decimated (``sim.log_every``) or streamed (``Simulation.run(log_dir=...)``, what
``pinavoid run`` does) log keeps the metrics of every step bit for bit, streams in blocks, survives an interrupt, a
divergence or a crash, loads with one call (``load_result``), and a log that cannot fit on disk is refused up front.
Short runs with small blocks, so every path crosses several blocks."""

import json
import shutil
import signal
from types import SimpleNamespace

import numpy as np
import pytest

import pinavoid
from pinavoid import ConfigError, SimulationDiverged, build_simulation, load_result, load_scenario
from pinavoid.cli import main
from pinavoid.results import io as results_io
from pinavoid.results.io import drawable
from pinavoid.scenarios.loader import BUILTIN_DIR
from pinavoid.sim import Result, simulator
from pinavoid.sim.result import RunningMetrics

UNTIMED = ("wall_time_s", "realtime_factor")


def untimed(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k not in UNTIMED}


def same(a: dict, b: dict) -> bool:
    """Equal to the last bit (NaN equal to NaN)."""
    return a.keys() == b.keys() and all(a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]) for k in a)


def sim_of(scenario, every: int = 1, chunk: int = 64):
    sim = build_simulation(scenario)
    sim.log_every, sim.chunk_steps = every, chunk
    return sim


def run(sim, **kwargs) -> Result:
    try:
        return sim.run(**kwargs)
    except SimulationDiverged as exc:
        return exc.result


# paper-fig2 with a K_prox so wide that a step has more than 8 critical points from t = 1.375 s: the critical-point
# log widens mid-run, after blocks of it were written
WIDE = load_scenario().with_overrides(sim={"duration": 1.5}, control={"Kprox": 1.1})
SCENES = {
    "wide-planar": WIDE,
    "pose": load_scenario("panda-pose-ball").with_overrides(sim={"duration": 0.2}),
    "contact": load_scenario("contact-start").with_overrides(sim={"duration": 0.3}),
}


@pytest.fixture(scope="module")
def references() -> dict:
    """Each scene's in-memory run, every step logged."""
    return {name: run(build_simulation(scene)) for name, scene in SCENES.items()}


@pytest.mark.parametrize("name", sorted(SCENES))
@pytest.mark.parametrize("streamed", [False, True], ids=["memory", "streamed"])
def test_a_decimated_log_keeps_every_nth_row_and_the_metrics_of_every_step(references, tmp_path, name, streamed):
    reference = references[name]
    every = 7
    result = run(sim_of(SCENES[name], every, chunk=50), log_dir=tmp_path / "log" if streamed else None)
    assert result.meta["log_every"] == every and result.steps == -(-reference.steps // every)
    for key, values in reference.arrays.items():  # the very rows, at the same widths
        np.testing.assert_array_equal(result.arrays[key], values[::every], err_msg=key)
    assert same(untimed(result.metrics()), untimed(reference.metrics()))
    assert result.metrics()["steps"] == reference.steps
    if streamed:
        assert isinstance(result.q, np.memmap) and result.source == tmp_path / "log"
        assert same(untimed(load_result(tmp_path / "log").metrics()), untimed(reference.metrics()))
    if name == "wide-planar":
        assert reference.critical_pairs.shape[1] > 8 and np.all(reference.n_critical[:1375] <= 8)


def test_a_streamed_log_loads_with_one_call_as_memory_maps(references, tmp_path):
    reference = references["wide-planar"]
    sim = sim_of(WIDE, chunk=128)
    result = sim.run(log_dir=tmp_path / "log")
    assert sim.log_bytes(128) < sim.log_bytes() / 10  # the loop holds one block, not the run
    loaded = load_result(tmp_path / "log")
    assert loaded.meta["status"] == "ok" and loaded.steps == reference.steps
    assert all(isinstance(a, np.memmap) and not a.flags.writeable for a in loaded.arrays.values() if a.size)
    for key, values in reference.arrays.items():
        np.testing.assert_array_equal(loaded.arrays[key], values, err_msg=key)
    assert same(untimed(loaded.metrics()), untimed(reference.metrics()))
    loaded.summary = None  # from the files' rows, block by block (a log of every step): the same bits
    assert same(untimed(loaded.metrics()), untimed(reference.metrics()))
    blocks = list(loaded.blocks(100, ("t", "q")))
    assert len(blocks) == 15 and not isinstance(blocks[0]["q"], np.memmap)
    np.testing.assert_array_equal(np.concatenate([b["q"] for b in blocks]), reference.q)
    assert result.metrics() == loaded.metrics() and pinavoid.load_result is load_result


def test_metrics_do_not_depend_on_the_blocks(references):
    reference = references["wide-planar"]
    expected = untimed(reference.metrics())
    for rows in (1, 17, 1000):
        running = RunningMetrics(reference.meta, reference.arrays)
        for block in reference.blocks(rows):
            running.update(block)
        assert same(untimed(running.metrics(reference.meta)), expected), rows


def test_an_interrupted_streamed_run_keeps_its_steps_and_says_so(tmp_path):
    scenario = load_scenario().with_overrides(sim={"duration": 1.0})
    memory, streamed = build_simulation(scenario), sim_of(scenario, chunk=64)

    def stop(done, total):
        if done >= 300:
            raise KeyboardInterrupt

    for sim, log_dir in ((memory, None), (streamed, tmp_path / "log")):
        with pytest.raises(KeyboardInterrupt):
            sim.run(progress=stop, progress_every=100, log_dir=log_dir)
    partial = streamed.partial_result
    # progress(300) comes after step 299: the 300 steps complete are kept
    assert partial is not None and partial.meta["status"] == "interrupted" and partial.steps == 300
    loaded = load_result(tmp_path / "log")
    assert loaded.meta["status"] == "interrupted" and loaded.steps == 300
    assert same(untimed(loaded.metrics()), untimed(memory.partial_result.metrics()))


def test_a_ctrl_c_while_a_block_is_written_lands_after_it(tmp_path, monkeypatch):
    """The interrupt is held while a block goes to the metrics and the files, so it is counted once, whole."""
    scenario = load_scenario().with_overrides(sim={"duration": 0.5})
    reference = build_simulation(scenario).run()
    first = Result({name: a[:128] for name, a in reference.arrays.items()}, reference.meta).metrics()
    update = RunningMetrics.update

    def interrupted(self, block):
        update(self, block)
        if self.steps == 128:  # the second block: Ctrl-C in the middle of its flush
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(RunningMetrics, "update", interrupted)
    sim = sim_of(scenario, chunk=64)
    with pytest.raises(KeyboardInterrupt):
        sim.run(log_dir=tmp_path / "log")
    loaded = load_result(tmp_path / "log")
    assert loaded.steps == 128 and loaded.meta["status"] == "interrupted"
    status = {"status": "interrupted", "error": "interrupted at t = 0.1280 s"}
    assert same(untimed(loaded.metrics()), untimed(first | status))


def test_a_ctrl_c_inside_a_compiled_kernel_is_an_interrupt(tmp_path):
    """A signal landing in numba's unpickling inside a kernel surfaces as a SystemError of a SystemError of the
    KeyboardInterrupt: still an interrupted run that keeps its steps."""

    def observe(step, t, q):
        if step == 100:
            try:
                try:
                    raise KeyboardInterrupt
                except KeyboardInterrupt as interrupt:
                    raise SystemError("_numba_unpickle returned a result with an exception set") from interrupt
            except SystemError as inner:
                raise SystemError("CPUDispatcher returned a result with an exception set") from inner

    sim = sim_of(load_scenario().with_overrides(sim={"duration": 0.3}), chunk=64)
    with pytest.raises(KeyboardInterrupt):
        sim.run(observe=observe, log_dir=tmp_path / "log")
    assert load_result(tmp_path / "log").meta["status"] == "interrupted" and sim.partial_result.steps == 100


def test_a_diverged_streamed_run_keeps_its_steps(tmp_path):
    scenario = load_scenario().with_overrides(control={"dt": 0.01}, sim={"duration": 5.0})  # 20 steps
    with pytest.raises(SimulationDiverged) as plain:
        build_simulation(scenario).run()
    with pytest.raises(SimulationDiverged) as info:
        sim_of(scenario, chunk=6).run(log_dir=tmp_path / "log")
    partial = info.value.result
    assert partial.meta["status"] == "diverged" and partial.steps == plain.value.result.steps == 20
    loaded = load_result(tmp_path / "log")
    assert loaded.meta["status"] == "diverged" and "diverged" in loaded.meta["error"]
    assert same(untimed(loaded.metrics()), untimed(plain.value.result.metrics()))


def test_a_crashed_run_leaves_the_blocks_it_wrote(tmp_path):
    """An error no one catches (a killed process alike): the blocks flushed stay loadable, status "running"."""
    scenario = load_scenario().with_overrides(sim={"duration": 0.5})

    def crash(step, t, q):
        if step == 200:
            raise RuntimeError("crash")

    with pytest.raises(RuntimeError):
        sim_of(scenario, chunk=64).run(observe=crash, log_dir=tmp_path / "log")
    loaded = load_result(tmp_path / "log")
    assert loaded.meta["status"] == "running" and loaded.steps == 192 and loaded.summary is None
    assert loaded.metrics()["steps"] == 192  # from the rows
    # the observed run's loop (per step): the compiled loop's run is the same to round-off only
    reference = build_simulation(scenario).run(observe=lambda step, t, q: None)
    np.testing.assert_array_equal(loaded.tau, reference.tau[:192])


def test_a_log_that_cannot_fit_on_disk_is_refused_up_front(tmp_path, monkeypatch, capsys):
    scenario = load_scenario().with_overrides(sim={"duration": 0.5})
    sim = build_simulation(scenario)
    free = 200 * 2**20  # less than the reserve of packing and plots
    monkeypatch.setattr(shutil, "disk_usage", lambda path: SimpleNamespace(total=free, used=0, free=free))
    with pytest.raises(ConfigError, match="GiB of disk") as info:
        sim.run(log_dir=tmp_path / "log")
    assert info.value.field == "sim.duration" and not (tmp_path / "log").exists()
    assert sim.run().steps == 500  # in memory: no disk needed
    scene = tmp_path / "scene.toml"
    scene.write_text((BUILTIN_DIR / "paper-fig2.toml").read_text().replace("duration = 9.0", "duration = 0.5"))
    assert main(["run", str(scene), "--quiet", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pinavoid: error: sim.duration: ") and "disk" in err[0], err
    assert not (tmp_path / "out").exists()
    # a log every 100th step needs 1/100 of the disk
    big = 2**30 + 500 * sim.row_bytes() // 100
    monkeypatch.setattr(shutil, "disk_usage", lambda path: SimpleNamespace(total=big, used=0, free=big))
    sim.log_every = 100
    assert sim.run(log_dir=tmp_path / "log").steps == 5


def test_a_streamed_run_is_not_refused_for_a_log_bigger_than_memory(tmp_path, monkeypatch):
    scenario = load_scenario().with_overrides(sim={"duration": 0.3})
    sim = sim_of(scenario, chunk=32)
    monkeypatch.setattr(simulator, "_available_memory", lambda: sim.log_bytes() // 2)
    with pytest.raises(ConfigError, match="GiB of memory"):
        sim.run()
    assert sim.run(log_dir=tmp_path / "log").steps == 300


def test_log_every_is_a_scenario_field():
    assert build_simulation(load_scenario().with_overrides(sim={"log_every": 10})).log_every == 10
    assert build_simulation(load_scenario()).log_every == 1
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ConfigError) as info:
            load_scenario().with_overrides(sim={"log_every": bad})
        assert info.value.field == "sim.log_every"


def test_pinavoid_run_streams_packs_a_short_log_and_keeps_a_long_one(tmp_path, monkeypatch):
    scene = tmp_path / "scene.toml"
    text = (BUILTIN_DIR / "paper-fig2.toml").read_text()
    assert text.count("duration = 9.0") == 1
    scene.write_text(text.replace("duration = 9.0", "duration = 0.6\nlog_every = 3"))
    reference = build_simulation(load_scenario(str(scene)).with_overrides(sim={"log_every": 1})).run()
    out = tmp_path / "out"
    # a "long" log: stays as trajectory/, its plots drawn from an envelope of its rows
    monkeypatch.setattr(results_io, "PACK_BYTES", 0)
    monkeypatch.setattr(results_io, "DRAW_ROWS", 50)
    assert main(["run", str(scene), "--quiet", "--out", str(out)]) == 0
    assert (out / "trajectory" / "meta.json").is_file() and not (out / "trajectory.npz").exists()
    assert (out / "clearance.png").stat().st_size > 10_000
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["steps"] == 600 and untimed(metrics) == json.loads(json.dumps(untimed(reference.metrics())))
    loaded = load_result(out)
    assert loaded.steps == 200 and loaded.source == out / "trajectory" and loaded.metrics() == metrics
    # the same folder again with a short log: packed into trajectory.npz, trajectory/ gone
    monkeypatch.setattr(results_io, "PACK_BYTES", 256 * 2**20)
    assert main(["run", str(scene), "--quiet", "--no-plots", "--out", str(out)]) == 0
    assert not (out / "trajectory").exists()
    packed = load_result(out)
    assert packed.source is None and packed.steps == 200 and untimed(packed.metrics()) == untimed(metrics)
    with np.load(out / "trajectory.npz") as data:
        np.testing.assert_array_equal(data["q"], reference.q[::3])
        assert json.loads(str(data["meta"]))["meta"]["log_every"] == 3


def test_drawn_rows_keep_each_series_extremes(references):
    reference = references["wide-planar"]
    thin = drawable(reference, rows=100, buckets=20)
    assert 20 < thin.steps < reference.steps / 4 and np.all(np.diff(thin.t) > 0)
    for key in ("clearance", "manipulability", "tau", "q"):
        assert np.nanmin(thin.arrays[key]) == np.nanmin(reference.arrays[key])
        assert np.nanmax(thin.arrays[key]) == np.nanmax(reference.arrays[key])
    assert thin.tracking_error.max() == reference.tracking_error.max()
    assert drawable(reference) is reference  # short enough to draw every row
