"""Plots of a run: the configurations at successive instants (the paper's Fig. 2 view for a planar scene, three
projections for a 3-D one), tracking and orientation errors, clearance and self-clearance, manipulability, joint
torques and the joints' distance to their limits. Matplotlib figures written to files without pyplot, so importing
this module never changes the backend a notebook or script uses."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pinocchio as pin
from matplotlib import patches
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from ..sim import Result

#: the projections of a 3-D configuration plot: world axes (horizontal, vertical) of x–y, x–z and y–z
PLANES: tuple[tuple[int, int], ...] = ((0, 1), (0, 2), (1, 2))
_AXIS = "xyz"
#: the columns a time series is thinned to before it is drawn (:func:`thin`): more than a plot's width in pixels
COLUMNS = 1000
OBSTACLE_FACE, OBSTACLE_EDGE = "#c0392b", "#7b241c"


def joint_chain(model: pin.Model, data: pin.Data, q: np.ndarray, frame_id: int) -> np.ndarray:
    """World positions [m] of the kinematic chain that carries frame ``frame_id`` at ``q``, shape (k, 3): the
    root (world origin of the universe joint), every joint from the root to the frame's parent joint, then the
    frame itself (``data`` is overwritten)."""
    pin.framesForwardKinematics(model, data, q)
    joints = list(model.supports[model.frames[frame_id].parentJoint])
    return np.array([*(data.oMi[j].translation for j in joints), data.oMf[frame_id].translation])


def _chains(result: Result, scene: Any, steps: np.ndarray) -> np.ndarray:
    """Joint chains at the rows ``steps`` of ``result``, shape (len(steps), k, 3) [m]."""
    model = scene.state.model
    data = model.createData()
    frame = scene.task.frame_id
    return np.array([joint_chain(model, data, result.q[k], frame) for k in steps])


def _frame_trajectory(result: Result, scene: Any, samples: int = 400) -> np.ndarray:
    """World positions of the task frame over the run [m], at most ``samples`` rows, shape (n, 3)."""
    model = scene.state.model
    data = model.createData()
    frame = scene.task.frame_id
    steps = np.unique(np.linspace(0, result.steps - 1, min(samples, result.steps)).astype(int))
    out = np.empty((steps.size, 3))
    for i, k in enumerate(steps):
        pin.framesForwardKinematics(model, data, result.q[k])
        out[i] = data.oMf[frame].translation
    return out


def _instants(result: Result, instants: int) -> np.ndarray:
    return np.unique(np.linspace(0, result.steps - 1, instants).astype(int)) if result.steps else np.zeros(0, int)


def is_planar(result: Result, scene: Any) -> bool:
    """Whether the run stays in the world x-y plane: the task has no z row and the robot's joint chain is at z = 0
    at q0 and at every recorded step sampled (the paper's planar arms)."""
    if 2 in scene.task.position_rows:
        return False
    model = scene.state.model
    data = model.createData()
    steps = _instants(result, 25)
    chains = [joint_chain(model, data, scene.q0, scene.task.frame_id)]
    if steps.size:
        chains += list(_chains(result, scene, steps))
    return bool(np.max(np.abs(np.vstack(chains)[:, 2])) < 1e-6)


def configuration_planes(result: Result, scene: Any) -> tuple[tuple[int, int], ...]:
    """The projections a configuration plot of ``result`` shows: x–y for a planar run (:func:`is_planar`), else
    x–y, x–z and y–z (:data:`PLANES`)."""
    return (PLANES[0],) if is_planar(result, scene) else PLANES


def _bounded_outlines(scene: Any, plane: tuple[int, int]) -> list[np.ndarray]:
    """Outlines of the obstacles that are bounded (whose outline needs no bounds) [m]."""
    outlines = []
    for obstacle in scene.distances.obstacles:
        outline = obstacle.outline(plane, None)
        if outline is not None:
            outlines.append(np.asarray(outline, dtype=float))
    return outlines


def plot_bounds(result: Result, scene: Any, plane: tuple[int, int] = (0, 1), margin: float = 0.08,
                reach: float = 0.25, max_ratio: float = 2.5) -> np.ndarray:  # fmt: skip
    """The region a configuration plot shows in ``plane`` [m], [[min_a, min_b], [max_a, max_b]].

    The joint chains, the task frame's trajectory, the desired path and the bounded obstacles, padded by ``margin``
    of the region's size on every side; grown to show the edge and a ``margin`` band of an unbounded obstacle (a
    half-space, clipped to the region) that is out of the region by less than ``reach`` of its size; and widened
    so neither side is more than ``max_ratio`` times the other.
    """
    a, b = plane
    points = [_frame_trajectory(result, scene)[:, [a, b]]] if result.steps else []
    steps = _instants(result, 12)
    if steps.size:
        points.append(_chains(result, scene, steps).reshape(-1, 3)[:, [a, b]])
    model = scene.state.model
    points.append(joint_chain(model, model.createData(), scene.q0, scene.task.frame_id)[:, [a, b]])
    path = _path_in(scene, plane)
    if path is not None:
        points.append(path)
    points += _bounded_outlines(scene, plane)
    cloud = np.vstack(points)
    lo, hi = cloud.min(axis=0), cloud.max(axis=0)
    size = max(float(np.max(hi - lo)), 0.1)
    lo, hi = lo - margin * size, hi + margin * size
    near = np.array([lo - reach * size, hi + reach * size])
    for obstacle in scene.distances.obstacles:
        if obstacle.outline(plane, None) is not None or obstacle.outline(plane, np.array([lo, hi])) is not None:
            continue  # bounded, or unbounded and already in view
        outline = obstacle.outline(plane, near)  # a half-space just outside: show its edge and a band of it
        if outline is not None:
            below, above = np.max(outline, axis=0) < lo, np.min(outline, axis=0) > hi
            lo = np.where(below, np.max(outline, axis=0) - margin * size, lo)
            hi = np.where(above, np.min(outline, axis=0) + margin * size, hi)
    extent = hi - lo
    wide = extent.max() / max_ratio
    grow = np.maximum(wide - extent, 0.0) / 2.0
    return np.array([lo - grow, hi + grow])


def _path_in(scene: Any, plane: tuple[int, int], samples: int = 400) -> np.ndarray | None:
    """The desired path projected on ``plane`` [m], (samples, 2); None unless the task controls both axes."""
    rows = [int(r) for r in scene.task.position_rows]
    if plane[0] not in rows or plane[1] not in rows:
        return None
    xd = scene.path.sample(np.linspace(0.0, scene.path.duration, samples))
    return xd[:, [rows.index(plane[0]), rows.index(plane[1])]]


def _band(outline: np.ndarray, distance: float, directions: int = 64) -> np.ndarray:
    """The outline grown by ``distance`` [m] (its Minkowski sum with a disc: the K_prox band of a convex shape), as
    the polygon of its support points in ``directions`` evenly spaced directions, counter-clockwise: each on the band's
    boundary (the outline's support point plus ``distance`` along the direction)."""
    a = np.linspace(0.0, 2.0 * np.pi, directions, endpoint=False)
    u = np.stack([np.cos(a), np.sin(a)], axis=1)
    return outline[np.argmax(outline @ u.T, axis=0)] + distance * u


def draw_configurations(
    ax: Any, result: Result, scene: Any, instants: int = 12, colorbar: bool = True, plane: tuple[int, int] = (0, 1)
) -> None:
    """Draw the robot's joint chain at ``instants`` evenly spaced times (colour = time), the obstacles' outlines with
    their K_prox bands, the desired path and the task frame's trajectory, projected on ``plane`` (world axes;
    ``(0, 1)``: x–y, the paper's Fig. 2 view) on ``ax``, with equal aspect.

    Each obstacle's patch has the gid ``obstacle:<name>``, each configuration line ``configuration:<step>``.
    """
    a, b = plane
    bounds = plot_bounds(result, scene, plane)
    kprox = scene.distances.Kprox
    for obstacle in scene.distances.obstacles:
        outline = obstacle.outline(plane, bounds)
        if outline is None:
            continue
        outline = np.asarray(outline, dtype=float)
        patch = patches.Polygon(outline, closed=True, facecolor=OBSTACLE_FACE, alpha=0.6, edgecolor=OBSTACLE_EDGE)
        patch.set_gid(f"obstacle:{obstacle.name}")
        ax.add_patch(patch)
        band = patches.Polygon(_band(outline, kprox), closed=True, fill=False, edgecolor=OBSTACLE_FACE,
                               linestyle=":", linewidth=0.8)  # fmt: skip
        band.set_gid(f"kprox:{obstacle.name}")
        ax.add_patch(band)
    t = result.arrays["t"]
    if t.size:
        path = _path_in(scene, plane)
        if path is not None:
            ax.plot(path[:, 0], path[:, 1], "k--", linewidth=1.2, label="desired path")
        frame = _frame_trajectory(result, scene)
        ax.plot(frame[:, a], frame[:, b], color="#2e86c1", linewidth=1.0, label="task frame")
        index = _instants(result, instants)
        cmap = matplotlib.colormaps["viridis"]
        for n, (k, chain) in enumerate(zip(index, _chains(result, scene, index), strict=True)):
            color = cmap(n / max(len(index) - 1, 1))
            (line,) = ax.plot(chain[:, a], chain[:, b], "-o", color=color, markersize=2.5, linewidth=1.4, alpha=0.85)
            line.set_gid(f"configuration:{int(k)}")
        if colorbar:
            sm = ScalarMappable(cmap=cmap, norm=Normalize(t[index[0]], t[index[-1]]))
            ax.figure.colorbar(sm, ax=ax, label="time [s]")
    ax.set_xlim(bounds[0][0], bounds[1][0])
    ax.set_ylim(bounds[0][1], bounds[1][1])
    ax.set_aspect("equal")
    ax.set_xlabel(f"{_AXIS[a]} [m]")
    ax.set_ylabel(f"{_AXIS[b]} [m]")
    ax.grid(True, alpha=0.3)


def draw_projections(
    axes: Sequence[Any], result: Result, scene: Any, instants: int = 12, colorbar: bool = True,
    planes: Sequence[tuple[int, int]] = PLANES,
) -> None:  # fmt: skip
    """:func:`draw_configurations` in each of ``planes`` (default x–y, x–z, y–z), one per axes of ``axes``, with
    one colour bar (time [s]) for all of them."""
    for ax, plane in zip(axes, planes, strict=True):
        draw_configurations(ax, result, scene, instants, colorbar=False, plane=plane)
    t = result.arrays["t"]
    if colorbar and t.size:
        index = _instants(result, instants)
        sm = ScalarMappable(cmap=matplotlib.colormaps["viridis"], norm=Normalize(t[index[0]], t[index[-1]]))
        axes[0].figure.colorbar(sm, ax=list(axes), label="time [s]", shrink=0.8)


def configuration_figure(result: Result, scene: Any, instants: int = 12) -> Figure:
    """The configurations of one run (:func:`draw_configurations`): the Fig. 2 view (x–y) for a planar run, the
    x–y, x–z and y–z projections side by side otherwise (:func:`configuration_planes`)."""
    title = f"{result.meta.get('scenario')} — strategy {result.meta.get('strategy')}"
    planes = configuration_planes(result, scene)
    if len(planes) == 1:
        fig = Figure(figsize=(7, 6))
        ax = fig.subplots()
        draw_configurations(ax, result, scene, instants, plane=planes[0])
        ax.set_title(title)
        ax.legend(loc="lower left", fontsize=8)
        fig.tight_layout()
    else:
        fig = Figure(figsize=(16, 5.6), layout="constrained")
        axes = fig.subplots(1, len(planes))
        draw_projections(axes, result, scene, instants, planes=planes)
        for ax, (a, b) in zip(axes, planes, strict=True):
            ax.set_title(f"{_AXIS[a]}–{_AXIS[b]}")
        axes[0].legend(loc="lower left", fontsize=8)
        fig.suptitle(title)
    return fig


def plot_configurations(result: Result, scene: Any, path: Path, instants: int = 12) -> None:
    """:func:`configuration_figure` written to ``path``."""
    configuration_figure(result, scene, instants).savefig(path, dpi=110)


#: a time-series figure's margins [in]: left (tick labels and the y label), right, bottom (the time axis), top (the
#: title) and between two panels; fixed, as matplotlib's tight layout draws the figure once more (~40 % of its time)
SERIES_MARGINS = (1.0, 0.2, 0.55, 0.35, 0.3)


def _series_figure(height: float, rows: int = 1) -> tuple[Figure, Any]:
    """A 7.5 in wide figure of ``rows`` time-series panels, one above the other sharing the time axis, laid out by
    :data:`SERIES_MARGINS`; the figure and its axes (one, or an array of ``rows``)."""
    width = 7.5
    fig = Figure(figsize=(width, height))
    left, right, bottom, top, gap = SERIES_MARGINS
    panel = (height - bottom - top - gap * (rows - 1)) / rows
    fig.subplots_adjust(left=left / width, right=1.0 - right / width, bottom=bottom / height, top=1.0 - top / height,
                        hspace=gap / panel)  # fmt: skip
    return fig, (fig.subplots() if rows == 1 else fig.subplots(rows, 1, sharex=True))


def plot_series(path: Path, curves: list[tuple[np.ndarray, np.ndarray, str]], ylabel: str, title: str,
                hlines: tuple[tuple[float, str], ...] = ()) -> None:  # fmt: skip
    """Curves ``(t [s], y, label)`` against time with optional horizontal reference lines, written to ``path``."""
    fig, ax = _series_figure(3.8)
    _draw_series(ax, curves, ylabel, hlines)
    ax.set_title(title)
    fig.savefig(path, dpi=110)


def thin(t: np.ndarray, y: np.ndarray, columns: int = COLUMNS) -> tuple[np.ndarray, np.ndarray]:
    """A long time series as it draws at ``columns`` pixel columns: of each of ``columns`` runs of consecutive
    samples its smallest and largest, in their order (an envelope: every peak stays), NaN samples left out (a run of
    NaN only stays NaN, so a gap stays a gap); the series unchanged when it has at most 4 × ``columns`` samples.
    Drawing and placing a legend cost in the samples drawn: a 9,000-step run's 10 torques draw ~2× faster."""
    n = t.size
    if n <= 4 * columns:
        return t, y
    k = -(-n // columns)  # samples a run
    whole = n // k * k
    Y = y[:whole].reshape(-1, k)
    nan = np.isnan(Y)
    low = np.argmin(np.where(nan, np.inf, Y), axis=1)
    high = np.argmax(np.where(nan, -np.inf, Y), axis=1)
    base = np.arange(0, whole, k)
    index = np.stack([base + np.minimum(low, high), base + np.maximum(low, high)], axis=1).reshape(-1)
    index = np.concatenate([index, np.arange(whole, n)])
    return t[index], y[index]


def _draw_series(ax: Any, curves: list[tuple[np.ndarray, np.ndarray, str]], ylabel: str,
                 hlines: tuple[tuple[float, str], ...] = (), linewidth: float = 1.0) -> None:  # fmt: skip
    for t, y, label in curves:
        ax.plot(*thin(t, y), linewidth=linewidth, label=label)
    for (value, label), style in zip(hlines, ("--", ":", "-."), strict=False):
        ax.axhline(value, color="k", linestyle=style, linewidth=0.8, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if len(curves) + len(hlines) > 1:
        ax.legend(fontsize=7, ncol=min(5, len(curves) + len(hlines)))


def plot_orientation_error(result: Result, path: Path) -> None:
    """The orientation error e_o = log₃(R_d Rᵀ) of a pose task [deg]: its norm and its world x, y, z components."""
    t, e = result.arrays["t"], np.degrees(result.arrays["orientation_error"])
    curves = [(t, np.linalg.norm(e, axis=1), "‖e_o‖")]
    curves += [(t, e[:, i], f"e_o,{_AXIS[i]}") for i in range(e.shape[1])]
    plot_series(path, curves, "orientation error [deg]", f"Orientation error — {_name(result)}")


def plot_self_clearance(result: Result, path: Path, kprox_self: float | None = None, pairs: int = 6) -> None:
    """The smallest robot–robot distance [m] over time, and the ``pairs`` robot–robot pairs that come closest among
    those that were critical (the log holds each step's critical points: a pair's curve is drawn while it is within
    K_prox,self), with K_prox,self and contact as reference lines."""
    a, meta = result.arrays, result.meta
    t = a["t"]
    kinds = list(meta.get("pair_kinds", ()))
    names = list(meta.get("pairs", ()))
    curves = [(t, a["self_clearance"], "min link–link distance")]
    logged, distances = a.get("critical_pairs"), a.get("critical_distances")
    if logged is not None and distances is not None and t.size:
        self_pairs = sorted({int(i) for i in np.unique(logged) if i >= 0 and kinds[int(i)] == "self"})
        series = {}
        for i in self_pairs:  # each pair's distance at the steps it was critical (once a step at most), NaN elsewhere
            steps, columns = np.nonzero(logged == i)
            series[i] = np.full(t.size, np.nan)
            series[i][steps] = distances[steps, columns]
        for i in sorted(series, key=lambda i: np.nanmin(series[i]))[:pairs]:
            first, second = names[i]
            curves.append((t, series[i], f"{first} – {second}"))
    references = ((kprox_self, "K_prox,self"), (0.0, "contact")) if kprox_self else ((0.0, "contact"),)
    fig, ax = _series_figure(3.8)
    _draw_series(ax, curves[:1], "self-clearance [m]", references, linewidth=1.6)
    for t_, y, label in curves[1:]:
        ax.plot(*thin(t_, y), linewidth=0.7, alpha=0.8, label=label)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(f"Self-clearance — {_name(result)}")
    fig.savefig(path, dpi=110)


def joint_limit_ratios(result: Result) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(margin, effort) per step and joint, each (n, nv) or None when the limits are unknown: the margin to the
    nearest position limit over the joint's range, min(q − q_min, q_max − q) / (q_max − q_min) [-] (0.5 at the
    middle, 0 at a limit, negative beyond; NaN for a joint without a finite range), and |τ| / τ_max [-] (NaN for a
    joint without an effort limit)."""
    a, meta = result.arrays, result.meta
    margin = effort = None
    if meta.get("lower") is not None and meta.get("upper") is not None:
        lower, upper = np.asarray(meta["lower"], dtype=float), np.asarray(meta["upper"], dtype=float)
        span = upper - lower
        ok = np.isfinite(span) & (span > 0)
        with np.errstate(invalid="ignore"):
            margin = np.minimum(a["q"] - lower, upper - a["q"]) / np.where(ok, span, np.nan)
    if meta.get("effort_limit") is not None:
        tmax = np.asarray(meta["effort_limit"], dtype=float)
        ok = np.isfinite(tmax) & (tmax > 0)
        effort = np.abs(a["tau"]) / np.where(ok, tmax, np.nan)
    return margin, effort


def plot_joint_limits(result: Result, path: Path) -> None:
    """Each joint's margin to its nearest position limit over its range and its effort ratio |τ|/τ_max, against
    time (:func:`joint_limit_ratios`), in two panels."""
    t = result.arrays["t"]
    margin, effort = joint_limit_ratios(result)
    names = list(result.meta.get("joint_names") or [f"q{i + 1}" for i in range(result.arrays["q"].shape[1])])
    fig, (top, bottom) = _series_figure(6.4, rows=2)
    for ax, values, label, hlines in ((top, margin, "margin to limit / range [-]", ((0.0, "limit"),)),
                                      (bottom, effort, "|τ| / τ_max [-]", ((1.0, "effort limit"),))):  # fmt: skip
        if values is None:
            ax.text(0.5, 0.5, "limits unknown", transform=ax.transAxes, ha="center")
            continue
        _draw_series(ax, [(t, values[:, i], names[i]) for i in range(values.shape[1])], label, hlines)
    top.set_xlabel("")
    top.set_title(f"Joint limits — {_name(result)}")
    fig.savefig(path, dpi=110)


def _name(result: Result) -> str:
    return f"{result.meta.get('scenario')} / {result.meta.get('strategy')}"


def save_plots(result: Result, folder: str | Path, scene: Any = None) -> list[Path]:
    """Write the PNG plots of ``result`` into ``folder`` and return their paths.

    Always: ``tracking_error.png``, ``clearance.png``, ``manipulability.png``, ``torques.png``; with ``scene`` (the
    :class:`~pinavoid.sim.Simulation`): ``configurations.png``; for a pose task: ``orientation_error.png``; with
    robot–robot pairs: ``self_clearance.png``; with known joint limits: ``joint_limits.png``; with contact in the
    plant: ``contact.png``.
    """
    folder = Path(folder)
    a, t, meta = result.arrays, result.arrays["t"], result.meta
    written = []

    def out(name: str) -> Path:
        written.append(folder / name)
        return folder / name

    if scene is not None:
        plot_configurations(result, scene, out("configurations.png"))
    name = _name(result)
    plot_series(out("tracking_error.png"), [(t, result.tracking_error * 1e3, "‖x_d − x‖")],
                "tracking error [mm]", f"Tracking error — {name}")  # fmt: skip
    kprox = meta.get("Kprox_m")
    references = ((kprox, "K_prox"), (0.0, "contact")) if kprox else ((0.0, "contact"),)
    plot_series(out("clearance.png"), [(t, a["clearance"], "min link–obstacle distance")], "clearance [m]",
                f"Clearance — {name}", references)  # fmt: skip
    plot_series(out("manipulability.png"), [(t, a["manipulability"], "√det(J Jᵀ)")], "manipulability [-]",
                f"Manipulability — {name}")  # fmt: skip
    plot_series(out("torques.png"), [(t, a["tau"][:, i], f"τ{i + 1}") for i in range(a["tau"].shape[1])],
                "joint torque [N m]", f"Joint torques — {name}")  # fmt: skip
    if a["orientation_error"].ndim == 2 and a["orientation_error"].shape[1] == 3:
        plot_orientation_error(result, out("orientation_error.png"))
    if "self" in meta.get("pair_kinds", ()):
        kprox_self = meta.get("Kprox_self_m")
        if kprox_self is None and scene is not None:
            kprox_self = scene.distances.Kprox_self
        plot_self_clearance(result, out("self_clearance.png"), kprox_self)
    if meta.get("lower") is not None or meta.get("effort_limit") is not None:
        plot_joint_limits(result, out("joint_limits.png"))
    if a.get("contact_force") is not None and a["contact_force"].ndim == 2 and a["contact_force"].shape[1]:
        plot_contact(result, out("contact.png"))
    return written


def plot_contact(result: Result, path: Path) -> None:
    """The plant's contact: the total normal force [N] and the deepest penetration [mm] against time."""
    a, t = result.arrays, result.arrays["t"]
    fig, (top, bottom) = _series_figure(5.2, rows=2)
    _draw_series(top, [(t, a["contact_force"].sum(axis=1), "Σ f_n")], "normal force [N]")
    _draw_series(bottom, [(t, a["penetration"] * 1e3, "deepest penetration")], "penetration [mm]")
    bottom.set_xlabel("time [s]")
    top.set_title(f"Contact in the plant — {_name(result)}")
    fig.savefig(path, dpi=110)
