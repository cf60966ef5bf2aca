"""Obstacles: one class per shape, each owning its coal geometry, its world placement, its outline in a plot and
its parts in the browser viewer.

:data:`SHAPES` is the registry scenario files use (``shape = "sphere"``); the schema's choices and each shape's
fields come from it. Sizes are in [m]; positions and orientations in the world frame (``rpy`` [rad] with
R = Rz(y) Ry(p) Rx(r), as ``pin.rpy.rpyToMatrix``); cylinder and capsule axes are the local z axis.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import coal
import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from .motion import Motion, ObstacleState, make_motion


class ShapeField(NamedTuple):
    """A field of a shape in a scenario file: kind (``number`` | ``vector`` | ``scalar_or_vector`` | ``str``), unit,
    description and vector length."""

    kind: str
    unit: str
    doc: str
    length: int | None = None


_POSITION = ShapeField("vector", "m", "centre, world frame", 3)
_RPY = ShapeField("vector", "rad", "orientation, world frame (R = Rz(y) Ry(p) Rx(r))", 3)


def _ring(radius: float, z: float, n: int = 24) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.stack([radius * np.cos(a), radius * np.sin(a), np.full(n, z)], axis=1)


def convex_outline(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise) of 2-D points, shape (h, 2) (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.round(np.asarray(points, dtype=float), 12)))
    if len(pts) <= 2:
        return np.array(pts)

    def turn(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(seq: list) -> list:
        out: list = []
        for p in seq:
            while len(out) >= 2 and turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


@dataclass(frozen=True)
class Obstacle(ABC):
    """A static obstacle.

    Attributes:
        name: unique name.
        position: centre, world frame [m], shape (3,).
        rpy: orientation, world frame [rad], shape (3,).
    """

    name: str
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    motion: Motion | None = field(default=None, compare=False)

    #: name in scenario files
    shape: ClassVar[str] = ""
    #: the fields this shape takes in a scenario file (besides ``name`` and ``shape``)
    fields: ClassVar[dict[str, ShapeField]] = {"position": _POSITION, "rpy": _RPY}
    #: of those, the ones that must be given
    required: ClassVar[tuple[str, ...]] = ("position",)

    def _positive(self, key: str, value: Any) -> None:
        values = value if isinstance(value, (tuple, list, np.ndarray)) else (value,)
        if value is None or not all(v is not None and float(v) > 0.0 for v in values):
            raise ConfigError(f"obstacle {self.name}.{key}", f"shape {self.shape!r} needs {key} > 0 [m], got {value!r}")

    @abstractmethod
    def geometry(self) -> coal.CollisionGeometry:
        """The coal shape in its local frame."""

    def placement(self) -> pin.SE3:
        """Pose of the shape's local frame in the world frame (before it moves)."""
        return pin.SE3(pin.rpy.rpyToMatrix(*map(float, self.rpy)), np.asarray(self.position, dtype=float))

    def state(self, t: float, acceleration: bool = False) -> ObstacleState:
        """Pose and twist at time ``t`` [s] (:mod:`pinavoid.distance.motion`; at rest without a motion); with
        ``acceleration``, the centre's acceleration [m/s²] too (else None where it moves)."""
        p = self.placement()
        if self.motion is None:
            zero = np.zeros(3)
            return ObstacleState(p.translation, p.rotation, zero, zero, None, zero)
        return self.motion.state(t, p.translation, p.rotation, acceleration)

    def placement_at(self, t: float) -> pin.SE3:
        """Pose of the shape's local frame in the world frame at time ``t`` [s]."""
        state = self.state(t)
        return pin.SE3(state.rotation, state.position)

    def local_points(self) -> np.ndarray:
        """Points of the shape's surface in its local frame whose convex hull is the shape's (plots), (N, 3)."""
        raise NotImplementedError

    def outline(self, axes: tuple[int, int] = (0, 1), bounds: np.ndarray | None = None) -> np.ndarray | None:
        """Polygon of the shape projected on the world plane of ``axes`` [m], shape (h, 2); ``None`` if it covers the
        plane (``bounds``, (2, 2) = [[min_a, min_b], [max_a, max_b]], clips unbounded shapes)."""
        p = self.placement()
        world = self.local_points() @ p.rotation.T + p.translation
        return convex_outline(world[:, list(axes)])

    def viewer_parts(self) -> list[tuple[Any, np.ndarray]]:
        """meshcat geometries and their transforms in the shape's local frame."""
        raise NotImplementedError


@dataclass(frozen=True)
class Sphere(Obstacle):
    """A ball of ``radius`` [m]."""

    radius: float = 0.0
    shape: ClassVar[str] = "sphere"
    fields: ClassVar[dict[str, ShapeField]] = {**Obstacle.fields, "radius": ShapeField("number", "m", "radius")}
    required: ClassVar[tuple[str, ...]] = ("position", "radius")

    def __post_init__(self) -> None:
        self._positive("radius", self.radius)

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Sphere(float(self.radius))

    def local_points(self) -> np.ndarray:
        r = float(self.radius)
        rings = [_ring(r * np.cos(b), r * np.sin(b)) for b in np.linspace(-np.pi / 2, np.pi / 2, 13)]
        return np.vstack(rings)

    def outline(self, axes: tuple[int, int] = (0, 1), bounds: np.ndarray | None = None) -> np.ndarray:
        centre = np.asarray(self.position, dtype=float)[list(axes)]
        a = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
        return centre + float(self.radius) * np.stack([np.cos(a), np.sin(a)], axis=1)

    def viewer_parts(self) -> list[tuple[Any, np.ndarray]]:
        import meshcat.geometry as g

        return [(g.Sphere(float(self.radius)), np.eye(4))]


@dataclass(frozen=True)
class Box(Obstacle):
    """A box of edge lengths ``size`` [m] along its local x, y, z."""

    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    shape: ClassVar[str] = "box"
    fields: ClassVar[dict[str, ShapeField]] = {**Obstacle.fields, "size": ShapeField("vector", "m", "edge lengths", 3)}
    required: ClassVar[tuple[str, ...]] = ("position", "size")

    def __post_init__(self) -> None:
        self._positive("size", self.size)

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Box(*map(float, self.size))

    def local_points(self) -> np.ndarray:
        half = np.asarray(self.size, dtype=float) / 2.0
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half

    def viewer_parts(self) -> list[tuple[Any, np.ndarray]]:
        import meshcat.geometry as g

        return [(g.Box(list(map(float, self.size))), np.eye(4))]


_ALONG_Z = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])  # meshcat cylinders run along y


@dataclass(frozen=True)
class Cylinder(Obstacle):
    """A cylinder of ``radius`` and ``length`` [m] along its local z."""

    radius: float = 0.0
    length: float = 0.0
    shape: ClassVar[str] = "cylinder"
    fields: ClassVar[dict[str, ShapeField]] = {**Obstacle.fields, "radius": ShapeField("number", "m", "radius"),
                                               "length": ShapeField("number", "m", "length")}  # fmt: skip
    required: ClassVar[tuple[str, ...]] = ("position", "radius", "length")

    def __post_init__(self) -> None:
        self._positive("radius", self.radius)
        self._positive("length", self.length)

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Cylinder(float(self.radius), float(self.length))

    def local_points(self) -> np.ndarray:
        r, h = float(self.radius), float(self.length) / 2.0
        return np.vstack([_ring(r, h), _ring(r, -h)])

    def viewer_parts(self) -> list[tuple[Any, np.ndarray]]:
        import meshcat.geometry as g

        return [(g.Cylinder(float(self.length), float(self.radius)), _ALONG_Z)]


@dataclass(frozen=True)
class Capsule(Cylinder):
    """A capsule: the points within ``radius`` [m] of a segment of ``length`` [m] (full, between the centres of
    its caps) along its local z."""

    shape: ClassVar[str] = "capsule"

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Capsule(float(self.radius), float(self.length))  # coal takes the full length

    def local_points(self) -> np.ndarray:
        r, h = float(self.radius), float(self.length) / 2.0
        caps = [_ring(r * np.cos(b), h + r * np.sin(b)) for b in np.linspace(0, np.pi / 2, 7)]
        caps += [_ring(r * np.cos(b), -h - r * np.sin(b)) for b in np.linspace(0, np.pi / 2, 7)]
        return np.vstack(caps)

    def viewer_parts(self) -> list[tuple[Any, np.ndarray]]:
        import meshcat.geometry as g

        r, h = float(self.radius), float(self.length) / 2.0
        ends = [
            (g.Sphere(r), np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, z], [0, 0, 0, 1.0]])) for z in (h, -h)
        ]
        return [*super().viewer_parts(), *ends]


@dataclass(frozen=True)
class Halfspace(Obstacle):
    """The solid half-space {x : n·x ≤ offset}: a floor, a table top, a wall. ``normal`` (world frame, any length,
    normalised here) points out of the solid; ``offset`` [m] is the boundary's signed distance from the origin."""

    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    offset: float = 0.0
    shape: ClassVar[str] = "halfspace"
    fields: ClassVar[dict[str, ShapeField]] = {
        "normal": ShapeField("vector", "-", "outward normal of the solid, world frame", 3),
        "offset": ShapeField("number", "m", "the boundary plane is n·x = offset (n normalised)"),
    }
    required: ClassVar[tuple[str, ...]] = ("normal", "offset")

    def __post_init__(self) -> None:
        norm = float(np.linalg.norm(np.asarray(self.normal, dtype=float)))
        if not norm > 1e-9:
            raise ConfigError(f"obstacle {self.name}.normal", f"must be a non-zero vector, got {self.normal!r}")

    @property
    def unit_normal(self) -> np.ndarray:
        n = np.asarray(self.normal, dtype=float)
        return n / np.linalg.norm(n)

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Halfspace(self.unit_normal, float(self.offset))

    def placement(self) -> pin.SE3:
        return pin.SE3.Identity()

    def outline(self, axes: tuple[int, int] = (0, 1), bounds: np.ndarray | None = None) -> np.ndarray | None:
        n = self.unit_normal
        other = 3 - axes[0] - axes[1]
        if bounds is None or abs(n[other]) > 1e-9:
            return None  # the plane's projection covers the whole view: not drawn
        lo, hi = np.asarray(bounds, dtype=float)
        corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
        n2 = n[list(axes)]
        inside = corners @ n2 <= self.offset
        points = list(corners[inside])
        for i in range(4):  # where the boundary line crosses the bounds' edges
            a, b = corners[i], corners[(i + 1) % 4]
            da, db = a @ n2 - self.offset, b @ n2 - self.offset
            if da * db < 0:
                points.append(a + (b - a) * da / (da - db))
        return convex_outline(np.array(points)) if len(points) >= 3 else None

    def viewer_parts(self) -> list[tuple[Any, np.ndarray]]:
        import meshcat.geometry as g

        n = self.unit_normal
        # a 4 m square slab just inside the solid, centred on the boundary point nearest the origin
        z = n
        x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
        x /= np.linalg.norm(x)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
        T[:3, 3] = n * (float(self.offset) - 0.005)
        return [(g.Box([4.0, 4.0, 0.01]), T)]


@dataclass(frozen=True)
class Mesh(Obstacle):
    """A mesh file (STL, OBJ, DAE, ... as coal's loader reads them) scaled by ``scale``, as its convex hull.

    ``file`` is resolved against the scenario file's folder by the loader."""

    file: str = ""
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    shape: ClassVar[str] = "mesh"
    fields: ClassVar[dict[str, ShapeField]] = {
        **Obstacle.fields,
        "file": ShapeField("str", "", "mesh file, relative to the scenario file"),
        "scale": ShapeField("scalar_or_vector", "-", "scale along the mesh's x, y, z", 3),
    }
    required: ClassVar[tuple[str, ...]] = ("position", "file")
    _hull: list = field(default_factory=list, compare=False, repr=False)

    def __post_init__(self) -> None:
        from ..model.geometry import load_convex_mesh

        self._positive("scale", self.scale)
        # loaded now, so a missing, unreadable or flat file is an error of the scenario, not of the first step
        self._hull.append(load_convex_mesh(self.file, np.asarray(self.scale, dtype=float),
                                           field=f"obstacle {self.name}.file"))  # fmt: skip

    def geometry(self) -> coal.CollisionGeometry:
        return self._hull[0]

    def local_points(self) -> np.ndarray:
        return np.asarray(self.geometry().points(), dtype=float)  # type: ignore[attr-defined]

    def viewer_parts(self) -> list[tuple[Any, np.ndarray]]:
        import meshcat.geometry as g

        suffix = Path(self.file).suffix.lower()
        loader = {".stl": g.StlMeshGeometry, ".obj": g.ObjMeshGeometry, ".dae": g.DaeMeshGeometry}.get(suffix)
        scale = np.diag([*np.asarray(self.scale, dtype=float), 1.0])
        if loader is None:  # draw the convex hull's points' box instead
            pts = self.local_points()
            centre = (pts.max(axis=0) + pts.min(axis=0)) / 2
            T = np.eye(4)
            T[:3, 3] = centre
            return [(g.Box(list(pts.max(axis=0) - pts.min(axis=0))), T)]
        return [(loader.from_file(self.file), scale)]


def load_points(path: str | Path, field: str) -> np.ndarray:
    """A point cloud file as an (N, 3) array [m]: ``.npy`` (an N×3 array), ``.xyz`` (text, x y z per line; more
    columns are ignored) or ``.ply`` (ASCII, its vertices' x y z). Raises ConfigError naming ``field`` when the file
    is missing, unreadable, empty, not N×3 or not finite."""
    file = Path(path)
    if not file.is_file():
        raise ConfigError(field, f"point file {str(file)!r} not found")
    try:
        if file.suffix.lower() == ".npy":
            points = np.load(file, allow_pickle=False)
        elif file.suffix.lower() == ".ply":
            lines = file.read_text().splitlines()
            if not lines or lines[0].strip() != "ply" or "format ascii" not in "\n".join(lines[:3]):
                raise ValueError("not an ASCII PLY file")
            start = next(i for i, line in enumerate(lines) if line.strip() == "end_header") + 1
            header = [line.split() for line in lines[: start - 1]]
            first = next(i for i, words in enumerate(header) if words[:2] == ["element", "vertex"])
            if any(words[0] == "element" for words in header[:first]):
                raise ValueError("the vertices must be the first element")
            count = int(header[first][2])
            names = []
            for words in header[first + 1 :]:
                if words[0] != "property":
                    break
                names.append(words[-1])
            if names[:3] != ["x", "y", "z"]:
                raise ValueError(f"the vertex properties must begin with x y z, got {' '.join(names) or 'none'}")
            rows = [line.split() for line in lines[start : start + count]]
            if len(rows) != count or any(len(row) < 3 for row in rows):
                raise ValueError(f"the header announces {count} vertices of x y z, the file holds {len(rows)} lines")
            points = np.array([[float(v) for v in row[:3]] for row in rows]).reshape(-1, 3)
        elif file.suffix.lower() in (".xyz", ".txt"):
            points = np.loadtxt(file, ndmin=2)[:, :3] if file.read_text().strip() else np.zeros((0, 3))
        else:
            raise ValueError(f"unknown format {file.suffix!r} (.npy, .xyz or .ply)")
    except (ValueError, IndexError, StopIteration, OSError) as exc:
        raise ConfigError(field, f"cannot read point file {str(file)!r}: {exc}") from None
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ConfigError(field, f"point file {str(file)!r} must hold an N×3 array, got shape {points.shape}")
    if points.shape[0] == 0:
        raise ConfigError(field, f"point file {str(file)!r} holds no point")
    if not np.all(np.isfinite(points)):
        raise ConfigError(field, f"point file {str(file)!r} holds NaN or infinite coordinates")
    return points


@dataclass(frozen=True)
class Points(Obstacle):
    """A sensed point cloud (a depth camera's): the points of ``file`` in the cloud's frame (placed by ``position``,
    ``rpy`` and ``motion``), each a ball of ``radius`` [m]. Its distance to a link is that of the nearest point
    (see :class:`~pinavoid.distance.Distances`)."""

    file: str = ""
    radius: float = 0.01
    shape: ClassVar[str] = "points"
    fields: ClassVar[dict[str, ShapeField]] = {
        **Obstacle.fields,
        "file": ShapeField("str", "", "point file (.npy N×3, .xyz or ASCII .ply), relative to the scenario file"),
        "radius": ShapeField("number", "m", "radius of each point"),
    }
    required: ClassVar[tuple[str, ...]] = ("file",)
    _cloud: list = field(default_factory=list, compare=False, repr=False)

    def __post_init__(self) -> None:
        self._positive("radius", self.radius)
        self._cloud.append(load_points(self.file, f"obstacle {self.name}.file"))

    @property
    def points(self) -> np.ndarray:
        """The cloud in its own frame [m], shape (N, 3)."""
        return self._cloud[0]

    def geometry(self) -> coal.CollisionGeometry:
        return coal.Sphere(float(self.radius))  # one point's ball (the cloud is handled point by point)

    def local_points(self) -> np.ndarray:
        return self.points

    def viewer_parts(self) -> list[tuple[Any, np.ndarray]]:
        import meshcat.geometry as g

        cloud = g.PointCloud(self.points.T.astype(np.float32), np.full((3, len(self.points)), 0.75, np.float32),
                             size=max(2.0 * float(self.radius), 0.005))  # fmt: skip
        return [(cloud, np.eye(4))]


#: obstacle shapes by scenario name
SHAPES: dict[str, type[Obstacle]] = {
    cls.shape: cls for cls in (Sphere, Box, Cylinder, Capsule, Halfspace, Mesh, Points)
}


def make_obstacle(values: dict[str, Any], base_dir: Path | None = None, where: str = "obstacles") -> Obstacle:
    """An obstacle from a validated ``[[obstacles]]`` table (``shape`` selects the class; unset fields are None).

    Raises ConfigError naming the field when the shape needs a field that is missing or gets one it does not take.
    """
    shape = values.get("shape")
    if shape not in SHAPES:
        raise ConfigError(f"{where}.shape", f"unknown shape {shape!r}; allowed: {', '.join(SHAPES)}")
    cls = SHAPES[shape]
    missing = [key for key in cls.required if values.get(key) is None]
    if missing:
        raise ConfigError(f"{where}.{missing[0]}", f"required for shape {shape!r} (needs {', '.join(cls.required)})")
    kwargs: dict[str, Any] = {"name": values["name"]}
    for key, value in values.items():
        if key in ("name", "shape") or value is None or (key == "motion" and not value):
            continue
        if key == "motion":
            if cls is Halfspace:
                raise ConfigError(f"{where}.motion", "a half-space does not move")
            origin = np.asarray(values.get("position") or (0.0, 0.0, 0.0), dtype=float)
            kwargs["motion"] = make_motion(value, origin, f"{where}.motion")
            continue
        if key not in cls.fields:
            raise ConfigError(f"{where}.{key}", f"not used by shape {shape!r} (it takes {', '.join(cls.fields)})")
        spec = cls.fields[key]
        if spec.kind == "vector" or (spec.kind == "scalar_or_vector" and isinstance(value, list)):
            value = tuple(float(v) for v in value)
        elif spec.kind == "scalar_or_vector":
            value = (float(value),) * (spec.length or 1)
        if key == "file" and base_dir is not None and not Path(value).is_absolute():
            value = str(Path(base_dir) / value)
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except ConfigError as exc:  # re-anchor the message on the scenario's field
        raise ConfigError(f"{where}.{exc.field.split('.')[-1]}", str(exc).split(": ", 1)[1]) from None
