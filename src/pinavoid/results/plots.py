"""Plots of a run: the configurations at successive instants (the paper's Fig. 2 view), tracking error,
clearance, manipulability and joint torques. Matplotlib figures written to files without pyplot, so importing this
module never changes the backend a notebook or script uses."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pinocchio as pin
from matplotlib import patches
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from ..distance import Obstacle
from ..sim import Result


def _obstacle_patch(obstacle: Obstacle, **style: Any) -> patches.Patch:
    """Outline of an obstacle projected on the world x-y plane."""
    x, y = obstacle.position[0], obstacle.position[1]
    if obstacle.shape == "sphere":
        return patches.Circle((x, y), float(obstacle.radius or 0.0), **style)
    R = pin.rpy.rpyToMatrix(*obstacle.rpy)
    if obstacle.shape == "box":
        half = np.asarray(obstacle.size) / 2.0
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    else:  # cylinder / capsule: sample the outline of the solid
        r, h = float(obstacle.radius or 0.0), float(obstacle.length or 0.0) / 2.0
        a = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], axis=1)
        corners = np.vstack([ring + np.array([0.0, 0.0, h]), ring - np.array([0.0, 0.0, h])])
        if obstacle.shape == "capsule":
            corners = np.vstack([corners, [[0, 0, h + r]], [[0, 0, -h - r]]])
    pts = (corners @ R.T)[:, :2] + [x, y]
    hull = _convex_hull(pts)
    return patches.Polygon(hull, closed=True, **style)


def _turn(o: tuple, a: tuple, b: tuple) -> float:
    """z of (a − o) × (b − o): > 0 for a left turn."""
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _convex_hull(points: np.ndarray) -> np.ndarray:
    pts = sorted(map(tuple, np.round(points, 12)))
    if len(pts) <= 2:
        return np.array(pts)

    def half(seq: list) -> list:
        out: list = []
        for p in seq:
            while len(out) >= 2 and _turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def _joint_positions(model: pin.Model, q: np.ndarray, tip_frame: int) -> np.ndarray:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    pts = [data.oMi[j].translation for j in range(1, model.njoints)]
    pts.append(data.oMf[tip_frame].translation)
    return np.array(pts)


def draw_configurations(ax: Any, result: Result, scene: Any, instants: int = 12, colorbar: bool = True) -> None:
    """Draw the arm at ``instants`` evenly spaced times with the obstacles and the path (Fig. 2 view) on ``ax``."""
    state = scene.state
    model = state.model
    kprox = scene.distances.Kprox
    for obstacle in scene.distances.obstacles:
        ax.add_patch(_obstacle_patch(obstacle, facecolor="#c0392b", alpha=0.6, edgecolor="#7b241c"))
        if obstacle.shape == "sphere":
            band = patches.Circle(obstacle.position[:2], float(obstacle.radius or 0.0) + kprox, fill=False,
                                  edgecolor="#c0392b", linestyle=":", linewidth=0.8)  # fmt: skip
            ax.add_patch(band)
    t = result.arrays["t"]
    if t.size:
        path_t = np.linspace(0.0, scene.path.duration, 400)
        xd = scene.path.sample(path_t)
        if xd.shape[1] >= 2:
            ax.plot(xd[:, 0], xd[:, 1], "k--", linewidth=1.2, label="desired path")
            ax.plot(result.x[:, 0], result.x[:, 1], color="#2e86c1", linewidth=1.0, label="task frame")
        index = np.unique(np.linspace(0, t.size - 1, instants).astype(int))
        cmap = matplotlib.colormaps["viridis"]
        for n, k in enumerate(index):
            pts = _joint_positions(model, result.q[k], state.frame_id)
            color = cmap(n / max(len(index) - 1, 1))
            ax.plot(pts[:, 0], pts[:, 1], "-o", color=color, markersize=2.5, linewidth=1.4, alpha=0.85)
        if colorbar:
            sm = ScalarMappable(cmap=cmap, norm=Normalize(t[index[0]], t[index[-1]]))
            ax.figure.colorbar(sm, ax=ax, label="time [s]")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)


def plot_configurations(result: Result, scene: Any, path: Path, instants: int = 12) -> None:
    """The Fig. 2 view of one run, written to ``path``."""
    fig = Figure(figsize=(7, 6))
    ax = fig.subplots()
    draw_configurations(ax, result, scene, instants)
    ax.set_title(f"{result.meta.get('scenario')} — strategy {result.meta.get('strategy')}")
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def plot_series(path: Path, curves: list[tuple[np.ndarray, np.ndarray, str]], ylabel: str, title: str,
                hlines: tuple[tuple[float, str], ...] = ()) -> None:  # fmt: skip
    """Curves ``(t [s], y, label)`` against time with optional horizontal reference lines, written to ``path``."""
    fig = Figure(figsize=(7.5, 3.8))
    ax = fig.subplots()
    for t, y, label in curves:
        ax.plot(t, y, linewidth=1.0, label=label)
    for value, label in hlines:
        ax.axhline(value, color="k", linestyle="--", linewidth=0.8, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if len(curves) + len(hlines) > 1:
        ax.legend(fontsize=7, ncol=min(5, len(curves) + len(hlines)))
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def save_plots(result: Result, folder: str | Path, scene: Any = None) -> list[Path]:
    """Write the PNG plots of ``result`` into ``folder``; the configuration plot needs ``scene``."""
    folder = Path(folder)
    a, t = result.arrays, result.arrays["t"]
    written = []
    if scene is not None:
        plot_configurations(result, scene, folder / "configurations.png")
        written.append(folder / "configurations.png")
    name = f"{result.meta.get('scenario')} / {result.meta.get('strategy')}"
    plot_series(folder / "tracking_error.png", [(t, result.tracking_error * 1e3, "‖x_d − x‖")],
                "tracking error [mm]", f"Tracking error — {name}")  # fmt: skip
    kprox = result.meta.get("Kprox_m")
    references = ((kprox, "K_prox"), (0.0, "contact")) if kprox else ((0.0, "contact"),)
    plot_series(folder / "clearance.png", [(t, a["clearance"], "min link–obstacle distance")], "clearance [m]",
                f"Clearance — {name}", references)  # fmt: skip
    plot_series(folder / "manipulability.png", [(t, a["manipulability"], "√det(J Jᵀ)")], "manipulability [-]",
                f"Manipulability — {name}")  # fmt: skip
    plot_series(folder / "torques.png", [(t, a["tau"][:, i], f"τ{i + 1}") for i in range(a["tau"].shape[1])],
                "joint torque [N m]", f"Joint torques — {name}")  # fmt: skip
    written += [folder / f for f in ("tracking_error.png", "clearance.png", "manipulability.png", "torques.png")]
    return written
