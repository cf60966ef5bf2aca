"""The run plots, for a planar arm and a Panda: every file written when it applies, one projection (x–y) for a planar
run and three for a 3-D one, the joint chain drawn where Pinocchio puts it, every obstacle shape outlined (a
half-space clipped to the view), and the joint-limit ratios."""

import io
import struct

import numpy as np
import pinocchio as pin
import pytest
from matplotlib.figure import Figure
from PIL import Image

from pinavoid import build_simulation, load_scenario, scenario_from_dict
from pinavoid.results.plots import (
    PLANES,
    configuration_figure,
    draw_configurations,
    joint_limit_ratios,
    plot_bounds,
    save_plots,
    thin,
)
from pinavoid.sim import Result

PANDA = {
    "name": "panda-plots",
    "robot": {"model": "panda", "task": "pose", "self_collision": True},
    "path": {"waypoints": [[0.45, 0.25, 0.45], [0.45, -0.25, 0.45]], "duration": 4.0},
    "obstacles": [{"name": "pole", "shape": "cylinder", "position": [0.45, 0.0, 0.3], "radius": 0.04,
                   "length": 0.6}],
    "control": {"Kp": 400.0, "Kv": 40.0, "Kn": 10.0, "K_posture": 1.0},
    "sim": {"duration": 1.0},
}  # fmt: skip

ALWAYS = {"configurations.png", "tracking_error.png", "clearance.png", "manipulability.png", "torques.png"}


@pytest.fixture(scope="module")
def planar():
    sim = build_simulation(load_scenario().with_overrides(sim={"duration": 1.0}))
    return sim, sim.run()


@pytest.fixture(scope="module")
def panda():
    sim = build_simulation(scenario_from_dict(PANDA))
    return sim, sim.run()


def tetrahedron_stl(path):
    """A binary STL: a 0.1 m tetrahedron."""
    v = [(0, 0, 0), (0.1, 0, 0), (0, 0.1, 0), (0, 0, 0.1)]
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    data = b"\0" * 80 + struct.pack("<I", len(faces))
    for f in faces:
        data += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *v[i]) for i in f) + b"\0\0"
    path.write_bytes(data)


@pytest.fixture(scope="module")
def every_shape(tmp_path_factory):
    """The Panda among one obstacle of every shape, a wall (the solid y ≥ 0.45) and a floor (z ≤ −0.02); 50 steps."""
    folder = tmp_path_factory.mktemp("shapes")
    tetrahedron_stl(folder / "tetra.stl")
    obstacles = [
        {"name": "ball", "shape": "sphere", "position": [0.3, 0.5, 0.3], "radius": 0.05},
        {"name": "crate", "shape": "box", "position": [-0.3, 0.4, 0.2], "size": [0.1, 0.12, 0.1], "rpy": [0, 0, 0.5]},
        {"name": "pipe", "shape": "cylinder", "position": [0.5, -0.4, 0.2], "radius": 0.04, "length": 0.3,
         "rpy": [0.3, 0, 0]},
        {"name": "pill", "shape": "capsule", "position": [-0.3, -0.4, 0.4], "radius": 0.04, "length": 0.2,
         "rpy": [0, 1.0, 0]},
        {"name": "rock", "shape": "mesh", "position": [0.0, 0.5, 0.1], "file": "tetra.stl"},
        {"name": "wall", "shape": "halfspace", "normal": [0, -1, 0], "offset": -0.45},
        {"name": "floor", "shape": "halfspace", "normal": [0, 0, 1], "offset": -0.02},
    ]  # fmt: skip
    scene = scenario_from_dict(dict(PANDA, obstacles=obstacles, sim={"duration": 0.05}), base_dir=folder)
    sim = build_simulation(scene)
    return sim, sim.run()


@pytest.fixture(scope="module")
def written(planar, panda, tmp_path_factory):
    out = {}
    for name, (sim, result) in (("planar", planar), ("panda", panda)):
        folder = tmp_path_factory.mktemp(name)
        out[name] = save_plots(result, folder, scene=sim)
    return out


def projection_axes(fig: Figure) -> list:
    """The axes of a configuration figure that hold configurations (not the colour bar)."""
    return [ax for ax in fig.axes if any((line.get_gid() or "").startswith("configuration:") for line in ax.lines)]


def test_every_plot_is_written_when_it_applies(written):
    assert {p.name for p in written["planar"]} == ALWAYS | {"joint_limits.png"}
    assert {p.name for p in written["panda"]} == ALWAYS | {"joint_limits.png", "orientation_error.png",
                                                           "self_clearance.png"}  # fmt: skip
    for path in written["planar"] + written["panda"]:
        image = np.asarray(Image.open(io.BytesIO(path.read_bytes())).convert("L"))
        assert image.shape[0] > 300 and image.std() > 5  # a picture, not a blank


def test_configuration_plot_is_planar_or_three_projections(planar, panda):
    (ax,) = projection_axes(configuration_figure(*reversed(planar)))
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x [m]", "y [m]")
    axes = projection_axes(configuration_figure(*reversed(panda)))
    assert [(ax.get_xlabel(), ax.get_ylabel()) for ax in axes] == [("x [m]", "y [m]"), ("x [m]", "z [m]"),
                                                                   ("y [m]", "z [m]")]  # fmt: skip
    assert all(ax.get_aspect() == 1.0 for ax in axes)


@pytest.mark.parametrize("which", ["planar", "panda"])
def test_final_joint_chain_is_pinocchios(which, request):
    sim, result = request.getfixturevalue(which)
    model = sim.state.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, result.q[-1])
    tip = data.oMf[sim.task.frame_id].translation
    chain = np.array([*(data.oMi[j].translation for j in range(model.njoints)), tip])
    axes = projection_axes(configuration_figure(result, sim))
    planes = [PLANES[0]] if which == "planar" else PLANES
    for ax, (a, b) in zip(axes, planes, strict=True):
        (line,) = [line for line in ax.lines if line.get_gid() == f"configuration:{result.steps - 1}"]
        np.testing.assert_allclose(np.column_stack(line.get_data()), chain[:, [a, b]], atol=1e-12)
    if which == "planar":
        assert np.allclose(chain[:, 2], 0.0)


def test_compare_draws_a_planar_run_on_one_axes(planar):
    sim, result = planar
    fig = Figure()
    ax = fig.subplots()
    draw_configurations(ax, result, sim, instants=10, colorbar=False)  # as experiments/compare.py calls it
    assert len([line for line in ax.lines if (line.get_gid() or "").startswith("configuration:")]) == 10
    assert sorted(p.get_gid() for p in ax.patches if p.get_gid().startswith("obstacle:")) == [
        "obstacle:o1", "obstacle:o2", "obstacle:o3"]  # fmt: skip


def polygon_area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def test_every_obstacle_shape_is_outlined(every_shape):
    sim, result = every_shape
    obstacles = {o.name: o for o in sim.distances.obstacles}
    axes = projection_axes(configuration_figure(result, sim))
    assert len(axes) == 3
    drawn = {}
    for ax, plane in zip(axes, PLANES, strict=True):
        patches = {p.get_gid().split(":", 1)[1]: p for p in ax.patches if p.get_gid().startswith("obstacle:")}
        bands = {p.get_gid().split(":", 1)[1] for p in ax.patches if p.get_gid().startswith("kprox:")}
        assert set(bands) == set(patches)  # each outline with its K_prox band
        bounds = plot_bounds(result, sim, plane)
        np.testing.assert_allclose([ax.get_xlim(), ax.get_ylim()], bounds.T)
        for name in ("ball", "crate", "pipe", "pill", "rock"):  # bounded: drawn in every projection
            xy = patches[name].get_xy()[:-1]  # matplotlib closes the polygon
            np.testing.assert_allclose(xy, obstacles[name].outline(plane), atol=1e-12)
        drawn[plane] = patches
    a, b = 0, 1
    ball = drawn[(a, b)]["ball"].get_xy()[:-1]
    np.testing.assert_allclose(np.linalg.norm(ball - [0.3, 0.5], axis=1), 0.05)
    assert polygon_area(drawn[(a, b)]["crate"].get_xy()) == pytest.approx(0.1 * 0.12)  # turned about z only
    rock = drawn[(a, b)]["rock"].get_xy()[:-1]
    np.testing.assert_allclose(sorted(map(tuple, rock)), [(0.0, 0.5), (0.0, 0.6), (0.1, 0.5)], atol=1e-6)
    # the wall (solid y ≥ 0.45) is seen edge-on in x–y and y–z, clipped to the view; it covers the x–z view
    assert "wall" not in drawn[(0, 2)] and "floor" not in drawn[(0, 1)]
    for plane, column in (((0, 1), 1), ((1, 2), 0)):
        bounds = plot_bounds(result, sim, plane)
        xy = drawn[plane]["wall"].get_xy()
        assert xy[:, column].min() == pytest.approx(0.45) and xy[:, column].max() == pytest.approx(bounds[1][column])
        other = 1 - column
        width = bounds[1][other] - bounds[0][other]
        assert polygon_area(xy) == pytest.approx(width * (bounds[1][column] - 0.45))
    for plane in ((0, 2), (1, 2)):  # the floor (z ≤ −0.02): a band from the bottom of the view up to −0.02
        bounds = plot_bounds(result, sim, plane)
        xy = drawn[plane]["floor"].get_xy()
        assert xy[:, 1].max() == pytest.approx(-0.02) and xy[:, 1].min() == pytest.approx(bounds[0][1])
        assert polygon_area(xy) == pytest.approx((bounds[1][0] - bounds[0][0]) * (-0.02 - bounds[0][1]))
    # each K_prox band: the outline grown by K_prox (every vertex K_prox from the outline, the area of the Minkowski
    # sum with a disc, area + perimeter K_prox + π K_prox², to the polygon's chords)
    kprox = sim.distances.Kprox
    for name in ("ball", "crate", "rock"):
        outline = drawn[(a, b)][name].get_xy()[:-1]
        band = next(p for p in axes[0].patches if p.get_gid() == f"kprox:{name}").get_xy()[:-1]
        np.testing.assert_allclose([distance_to_polygon(v, outline) for v in band], kprox, rtol=1e-9)
        perimeter = float(np.sum(np.linalg.norm(np.roll(outline, -1, axis=0) - outline, axis=1)))
        grown = polygon_area(outline) + perimeter * kprox + np.pi * kprox**2
        assert polygon_area(band) == pytest.approx(grown, rel=3e-3)


def distance_to_polygon(point: np.ndarray, polygon: np.ndarray) -> float:
    """The distance from ``point`` to the boundary of ``polygon`` (its vertices in order)."""
    best = np.inf
    for start, end in zip(polygon, np.roll(polygon, -1, axis=0), strict=True):
        edge = end - start
        s = np.clip(np.dot(point - start, edge) / max(np.dot(edge, edge), 1e-300), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(point - start - s * edge)))
    return best


def test_a_thinned_series_keeps_every_runs_extremes_in_order_and_its_gaps():
    """`thin` (what a time-series plot draws): of each run of samples its smallest and largest, in time order; a run
    of NaN stays a gap; a short series unchanged."""
    rng = np.random.default_rng(4)
    t = np.linspace(0.0, 9.0, 9001)
    y = np.sin(3.0 * t) + rng.normal(scale=0.1, size=t.size)
    y[2000:2600] = np.nan
    tt, yy = thin(t, y, columns=500)
    assert tt.size <= 2 * 500 + 18 and np.all(np.diff(tt) >= 0.0)
    k = -(-t.size // 500)
    for start in range(0, t.size // k * k, k):
        run = y[start : start + k]
        inside = (tt >= t[start]) & (tt <= t[start + k - 1])
        if np.all(np.isnan(run)):
            assert np.all(np.isnan(yy[inside]))
        else:
            assert np.nanmax(yy[inside]) == np.nanmax(run) and np.nanmin(yy[inside]) == np.nanmin(run)
    assert np.nanmax(yy) == np.nanmax(y) and np.nanmin(yy) == np.nanmin(y)
    short_t, short_y = thin(t[:1000], y[:1000], columns=500)
    np.testing.assert_array_equal(short_t, t[:1000])
    np.testing.assert_array_equal(short_y, y[:1000])


def test_joint_limit_ratios():
    q = np.array([[0.0, 0.5, -1.0], [0.75, 1.0, 2.0]])
    tau = np.array([[10.0, -5.0, 0.0], [-20.0, 0.0, 1.0]])
    meta = {"lower": [-1.0, 0.0, -np.inf], "upper": [1.0, 1.0, np.inf], "effort_limit": [20.0, 10.0, 0.0]}
    margin, effort = joint_limit_ratios(Result({"q": q, "tau": tau, "t": np.array([0.0, 1.0])}, meta))
    np.testing.assert_allclose(margin[:, :2], [[0.5, 0.5], [0.125, 0.0]])  # middle, then a quarter and at a limit
    assert np.all(np.isnan(margin[:, 2]))  # no finite range
    np.testing.assert_allclose(effort[:, :2], [[0.5, 0.5], [1.0, 0.0]])
    assert np.all(np.isnan(effort[:, 2]))  # no effort limit
    assert joint_limit_ratios(Result({"q": q, "tau": tau, "t": np.zeros(2)}, {})) == (None, None)
