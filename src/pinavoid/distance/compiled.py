"""The tables of a :class:`~pinavoid.distance.Distances`' pairs for the compiled distances (:mod:`._pairs`), and the
Python side of them: placing a sensed obstacle, the moving obstacles' motion rows (or every obstacle's as a sensor
measures it, :meth:`CompiledPairs.sense`), and coal's distance of the pairs the kernel has no closed form for
(between two of its calls).

What they cover: spheres, capsules and half-spaces in closed form; two polytopes (hulls, boxes), or a sphere or
capsule against one, by the compiled GJK; the other coal shapes by coal between two calls; point clouds against
capsule and sphere links (a cloud is a :data:`~pinavoid.distance._pairs.CLOUD` row of the geometry table, its
clustered points in the shapes' cloud table, :func:`cloud_table`), static, moving or sensed as a rigid pose. Not
covered (:func:`unbounded`, :func:`unsensed` give the reason): a cloud against any other link shape, a cloud sensed
with noise, a robot geometry that is a half-space, a shape the loop cannot bound.

Used by the compiled controller step of one's own loop (:mod:`pinavoid.control.compiled`) and by the simulator's
compiled loop (:mod:`pinavoid.sim.fused`).
"""

from __future__ import annotations

import contextlib
import weakref
from typing import TYPE_CHECKING, Any

import coal
import numpy as np

from ..errors import ConfigError
from ..model.geometry import bounding_capsule
from . import _gjk, _pairs
from .proximity import Distances, _bounding_sphere, cluster_points

if TYPE_CHECKING:
    from .motion import ObstacleState
    from .sensor import Sensor

#: the geometries the compiled distances compute in closed form (others go to coal between two calls of the kernel)
SEGMENTS = (coal.Sphere, coal.Capsule)
#: more pairs than this that only coal measures send a run (and one's own loop's step) to the per-step loop: each
#: return of the compiled step to Python for coal's pairs costs dispatch and a Python call of coal per pair listed
#: (a kind's nearest pair first, then those its bound cannot exclude), where the per-step loop makes one batched
#: call. Measured side by side (1 s of each scene, the force strategy, the polytope pairs the compiled GJK's): the
#: compiled loop 1.5x the per-step loop's speed on xarm7-table-wall (14 pairs of a hull and a half-space), 1.8x on
#: panda-pole (16, a cylinder), 1.3-2.4x on panda-pose-ball (16, a ball); panda-fold's 44 pairs of two hulls, none
#: of them coal's, 4.2x; 44 coal pairs of convex hulls ran 2x slower before the GJK
COAL_PAIRS_LIMIT = 32


def needs_coal(shape: Any) -> bool:
    """Whether the kernel has no closed form for ``shape``: its pairs go to coal (a half-space's with a sphere or a
    capsule do not)."""
    return not isinstance(shape, (*SEGMENTS, coal.Halfspace))


def coal_pair_count(distances: Distances) -> int:
    """How many of the pairs only coal measures: neither a closed form (spheres, capsules, half-spaces) nor the
    compiled GJK (:func:`pinavoid.distance._gjk.takes`: two of boxes, cylinders, cones and hulls, or a sphere or
    capsule against a box or hull) takes them."""
    shapes = [go.geometry for go in distances.geometry_model.geometryObjects]
    kinds = support_shapes(shapes)[0][:, 0]

    def coal_only(g: int, other: int) -> bool:
        return needs_coal(shapes[g]) and not _gjk.takes(int(kinds[g]), int(kinds[other]))

    return sum(coal_only(p.first, p.second) or coal_only(p.second, p.first)
               for p in distances.geometry_model.collisionPairs)  # fmt: skip


#: why a scene with a point cloud against another shape than a capsule or a sphere takes the per-step loop
CLOUD_LINKS = "a point cloud against a link that is not a capsule or sphere"
#: why a point cloud sensed with noise takes the per-step loop (each sample perturbs every point and is clustered anew)
SENSED_CLOUD = "a sensed point cloud"


def unbounded(distances: Distances) -> str:
    """Why the compiled distances cannot take these pairs ("" when they can): a point cloud is taken where every
    link that has a pair with it is a capsule or a sphere (its nearest point by the compiled search, as
    :class:`Distances` finds it)."""
    tables = distances.pair_tables()
    if tables.clouds:
        shapes = [go.geometry for go in distances.geometry_model.geometryObjects]
        assert tables.pair_geometries is not None
        links = {int(a) for a, b in tables.pair_geometries.tolist() if b < 0}
        if any(not isinstance(shapes[g], SEGMENTS) for g in links):
            return CLOUD_LINKS
    for go in distances.geometry_model.geometryObjects:
        shape = go.geometry
        bounded = isinstance(shape, (*SEGMENTS, coal.Halfspace, coal.Box, coal.Cylinder, coal.Cone))
        if not bounded and not (hasattr(shape, "points") or hasattr(shape, "vertices")):
            return f"a geometry the compiled loop cannot bound ({type(shape).__name__})"
    geoms = distances.geometry_model.geometryObjects
    if any(isinstance(geoms[pair.first].geometry, coal.Halfspace) for pair in distances.geometry_model.collisionPairs):
        return "a robot geometry that is a half-space"
    return ""


def unsensed(distances: Distances, sensor: Sensor | None) -> str:
    """Why the compiled loop cannot sense these obstacles with ``sensor`` ("" when it can): a point cloud sensed with
    noise (:data:`SENSED_CLOUD`: every sample perturbs each point and is clustered anew, in Python); a cloud sensed
    at a rate or with a latency is a rigid pose, as any obstacle's."""
    if sensor is not None and sensor.noise > 0.0 and distances.pair_tables().clouds:
        return SENSED_CLOUD
    return ""


def cloud_table(geometries: int, rows: list[int], clusters: list[tuple[float, tuple[np.ndarray, ...]]]) -> tuple:
    """The point clouds' table of :func:`pinavoid.distance._pairs.cloud_distance` for a geometry table of
    ``geometries`` rows: the clouds at ``rows``, each (its points' radius [m], its clustered arrays:
    :func:`pinavoid.distance.proximity.cluster_points`), their arrays one after the other."""
    if not rows:
        return _pairs.no_clouds(geometries)
    index = np.full(geometries, -1, dtype=np.int64)
    ranges = np.zeros((len(rows), 6), dtype=np.int64)
    at = np.zeros(3, dtype=np.int64)  # the next point, cluster and group
    for c, (g, (_, clustered)) in enumerate(zip(rows, clusters, strict=True)):
        index[g] = c
        sizes = (len(clustered[0]), len(clustered[1]), len(clustered[5]))
        for k in range(3):
            ranges[c, 2 * k], ranges[c, 2 * k + 1] = at[k], at[k] + sizes[k]
            at[k] += sizes[k]
    radius = np.array([r for r, _ in clusters], dtype=float)

    def stacked(column: int, dtype: type) -> np.ndarray:
        return np.ascontiguousarray(np.concatenate([np.asarray(c[column], dtype=dtype) for _, c in clusters]))

    columns = [stacked(k, np.int64 if k in (1, 2, 5, 6) else float) for k in range(9)]
    return (index, ranges, radius, *columns)


def motion_row(row: np.ndarray, state: ObstacleState) -> None:
    """An obstacle's state into its row (18,) of the kernel's ``motion``: rotation row-major, position, velocity,
    angular velocity."""
    row[:9], row[9:12], row[12:15], row[15:] = (state.rotation.reshape(-1), state.position, state.velocity,
                                                state.angular_velocity)  # fmt: skip


#: each mesh's holding capsule, fitted once a shape (a run builds its loop's tables again, not the fits)
_HOLDING: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def holding_capsule(shape: coal.CollisionGeometry) -> tuple[float, float, np.ndarray, np.ndarray]:
    """A capsule holding ``shape`` (half-length, radius [m], centre and unit axis in the shape's frame): the distance
    between two such capsules bounds that of the shapes from below (a little larger than needed: ×(1 + 1e-9))."""
    try:
        fit = _HOLDING.get(shape)
    except TypeError:  # a shape that takes no weak reference: fitted each time
        fit = None
    if fit is None:
        fit = _fit_holding_capsule(shape)
        with contextlib.suppress(TypeError):
            _HOLDING[shape] = fit
    half, radius, centre, axis = fit
    return half, radius, centre.copy(), axis.copy()


def _fit_holding_capsule(shape: coal.CollisionGeometry) -> tuple[float, float, np.ndarray, np.ndarray]:
    """:func:`holding_capsule`, computed."""
    grow = 1.0 + 1e-9
    z = np.array([0.0, 0.0, 1.0])
    if isinstance(shape, (coal.Cylinder, coal.Cone)):
        return float(shape.halfLength), float(shape.radius) * grow, np.zeros(3), z
    if isinstance(shape, coal.Box):
        half = np.asarray(shape.halfSide, dtype=float)
        k = int(np.argmax(half))
        return float(half[k]), float(np.hypot(*np.delete(half, k))) * grow, np.zeros(3), np.eye(3)[k]
    try:
        capsule, placement = bounding_capsule(shape)
        return (float(capsule.halfLength), float(capsule.radius) * grow, np.array(placement.translation),
                np.array(placement.rotation[:, 2]))  # fmt: skip
    except Exception:  # a shape without vertices: its bounding sphere
        centre, radius = _bounding_sphere(shape)
        return 0.0, float(radius) * grow, np.asarray(centre, dtype=float), z


def support_shapes(shapes: list[Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The geometries' shapes for the compiled GJK (:func:`pinavoid.distance._pairs.support_distance`): each one's
    kind (−1: none, coal's; a half-space is the geometry table's), first vertex and vertex count (g, 3), its
    parameters (g, 4: :mod:`._gjk`'s, the swept radius last) and every hull's vertices in its frame (V, 3). Cylinders
    and cones have none: the compiled GJK's distance of them differs from coal's by coal's tolerance (~1e-6 m), so
    they stay coal's, as in the per-step loop."""
    kinds = np.full((len(shapes), 3), -1, dtype=np.int64)
    params = np.zeros((len(shapes), 4))
    vertices: list[np.ndarray] = []
    start = 0
    for g, shape in enumerate(shapes):
        if isinstance(shape, coal.Sphere):
            kinds[g, 0], params[g, _gjk.SWEPT] = _gjk.POINT, shape.radius
        elif isinstance(shape, coal.Capsule):
            kinds[g, 0], params[g, 0], params[g, _gjk.SWEPT] = _gjk.SEGMENT, shape.halfLength, shape.radius
        elif isinstance(shape, coal.Box):
            kinds[g, 0], params[g, :3] = _gjk.BOX, np.asarray(shape.halfSide, dtype=float)
        elif isinstance(shape, coal.ConvexBase) and hasattr(shape, "points"):
            points = np.ascontiguousarray(np.asarray(shape.points(), dtype=float).reshape(-1, 3))
            if len(points):
                kinds[g] = _gjk.CONVEX, start, len(points)
                vertices.append(points)
                start += len(points)
    return kinds, params, np.ascontiguousarray(np.vstack(vertices)) if vertices else np.zeros((0, 3))


class CompiledPairs:
    """The tables of ``distances``' pairs for :func:`pinavoid.distance._pairs.critical_points` (a copy: build new
    ones after changing the distances), the obstacles where ``distances`` puts them at first.

    Attributes:
        geometry: (G, pairs, K_prox, masks, other masks, relative, robot–obstacle pairs, the shapes for the compiled
            GJK: :func:`support_shapes`), the kernel's.
        work: (ends, poses, values, nearest, need), the kernel's workspace.
        moving, planes, pair_moving: the moving obstacles' geometries, planes and each pair's index among them.
        cloud_rows: each point cloud's row of G (its obstacle index → row; its clustered points are the shapes'
            cloud table, :func:`cloud_table`).
    """

    def __init__(self, distances: Distances) -> None:
        gm = distances.geometry_model
        tables = distances.pair_tables()
        n_geometries, clusters = len(gm.geometryObjects), tables.cloud_clusters
        #: each point cloud's row of G (after the geometry model's), by its obstacle index
        self.cloud_rows = {j: n_geometries + c for c, (j, _, _) in enumerate(clusters)}
        self.G = G = np.zeros((n_geometries + len(clusters), 23))
        poses = np.zeros((len(G), 4, 3))  # each geometry's world pose (the kernel's; a half-space's, for coal)
        for g, go in enumerate(gm.geometryObjects):
            shape, placement, row = go.geometry, go.placement, G[g]
            row[_pairs.JOINT] = go.parentJoint
            if isinstance(shape, coal.Halfspace):  # fixed to the world: its normal and plane there
                row[_pairs.KIND] = _pairs.HALFSPACE
                row[_pairs.ROTATION : _pairs.ROTATION + 3] = placement.rotation @ shape.n
                row[_pairs.TRANSLATION : _pairs.TRANSLATION + 3] = placement.translation
                row[_pairs.HALF] = shape.d
                poses[g, :3], poses[g, 3] = placement.rotation, placement.translation  # (the kernel skips it)
                continue
            row[_pairs.KIND] = _pairs.COAL if needs_coal(shape) else _pairs.SEGMENT
            row[_pairs.ROTATION : _pairs.ROTATION + 9] = placement.rotation.reshape(-1)
            row[_pairs.TRANSLATION : _pairs.TRANSLATION + 3] = placement.translation
            if isinstance(shape, SEGMENTS):
                row[_pairs.HALF] = shape.halfLength if isinstance(shape, coal.Capsule) else 0.0
                row[_pairs.RADIUS] = shape.radius
                row[_pairs.BOUND] = row[_pairs.HALF] + row[_pairs.RADIUS]
            else:
                half, radius, centre, axis = holding_capsule(shape)
                row[_pairs.HALF], row[_pairs.RADIUS] = half, radius
                row[_pairs.CENTRE : _pairs.CENTRE + 3], row[_pairs.AXIS : _pairs.AXIS + 3] = centre, axis
        for j, g in self.cloud_rows.items():  # a cloud: fixed to the world at its pose, placed as any obstacle
            placement = distances.obstacles[j].placement()
            G[g, _pairs.KIND] = _pairs.CLOUD
            G[g, _pairs.ROTATION : _pairs.ROTATION + 9] = placement.rotation.reshape(-1)
            G[g, _pairs.TRANSLATION : _pairs.TRANSLATION + 3] = placement.translation
        #: each cloud's points' radius [m] and its clustered points (the scenario's, or the last sensed ones), and
        #: the last sensed array of each (:meth:`place_points`)
        self._clusters = [(r, clustered) for _, r, clustered in clusters]
        self._scenario_clusters = list(self._clusters)
        self._sensed_points: dict[int, np.ndarray] = {}
        kinds = G[:, _pairs.KIND]
        # each pair's geometries (Distances' order: coal's robot–obstacle pairs, the clouds', the robot–robot ones) and
        # how it is computed (in closed form, coal's: a COAL geometry in it, or a cloud's)
        assert tables.pair_geometries is not None
        rows = []
        for i, (first, second) in enumerate(tables.pair_geometries.tolist()):
            if second < 0:
                rows.append((first, self.cloud_rows[int(tables.pair_obstacle[i])], _pairs.CLOUD))
            else:
                coal_kind = _pairs.COAL in (kinds[first], kinds[second])
                rows.append((first, second, _pairs.COAL if coal_kind else _pairs.SEGMENT))
        self.pairs = np.array(rows, dtype=np.int64).reshape(-1, 3)
        #: the coal pairs' shapes, requests (the distances' own: the same GJK start) and results, by pair (None: a
        #: cloud's, which coal does not compute)
        self._shapes = [g.geometry for g in gm.geometryObjects] + [None] * len(clusters)
        coal_requests = iter(distances.geometry_data.distanceRequests)  # (the collision pairs: all but the clouds')
        self._requests = [None if kind == _pairs.CLOUD else next(coal_requests) for kind in self.pairs[:, 2].tolist()]
        self._results = [coal.DistanceResult() for _ in self._requests]
        #: each obstacle's geometry (a point cloud's: its row) and a half-space's normal and offset in its own frame
        self.obstacle_geometry = [self.cloud_rows.get(j, g) for j, g in enumerate(tables.obstacle_geometries)]
        planes = [g for g in self.obstacle_geometry if g is not None and isinstance(self._shapes[g], coal.Halfspace)]
        self._planes = {g: (np.array(self._shapes[g].n, dtype=float), float(self._shapes[g].d)) for g in planes}
        #: the obstacles that move (their index, their geometry), placed by the kernel from `motion` at each step
        self.movers_of_run = sorted([*tables.moving, *((j, g) for j, g in self.cloud_rows.items()
                                                       if distances.obstacles[j].motion is not None)])  # fmt: skip
        self._obstacles = distances.obstacles
        #: the sensor whose measurements place the obstacles (:meth:`sense`; None: their true motion)
        self._sensor: Sensor | None = None
        self._pair_obstacle = tables.pair_obstacle
        #: their geometries, planes, motion rows (grown to the buffer's rows) and each pair's index among them (−1: a
        #: static obstacle or a robot–robot pair)
        self.moving, self.planes, self.motion, self.pair_moving = self.mover_tables(
            tuple(j for j, _ in self.movers_of_run)
        )
        self._no_pair_moving = np.full(len(self.pair_moving), -1, dtype=np.int64)
        #: no motion: the obstacles stay where last placed (a control step's are placed by the caller)
        self.still = (np.zeros(0, dtype=np.int64), self.planes, self.motion, self._no_pair_moving)
        #: a control step's obstacles with a twist (their indices) → their tables (:meth:`movers`)
        self.step_movers: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        self.geometry = (G, self.pairs, np.ascontiguousarray(tables.kprox, dtype=float),
                         np.ascontiguousarray(tables.masks, dtype=float),
                         np.ascontiguousarray(tables.other_masks, dtype=float),
                         np.ascontiguousarray(tables.relative, dtype=np.bool_), distances.n_obstacle_pairs,
                         (*support_shapes(self._shapes), self._cloud_table()))  # fmt: skip
        count = len(self.pairs)
        self.work = (np.zeros((len(G), 2, 3)), poses, np.full(count, np.nan), np.zeros((count, 3, 3)),
                     np.zeros(count + 1, dtype=np.int64))  # fmt: skip

    def _cloud_table(self) -> tuple:
        """The clouds' table of the kernel (:func:`cloud_table`) from their clusters as they are now."""
        return cloud_table(len(self.G), list(self.cloud_rows.values()), self._clusters)

    def place_state(self, index: int, state: ObstacleState) -> None:
        """Put obstacle ``index`` where ``state`` has it: a point cloud given as its sensed points
        (``state.points``, world frame: :meth:`place_points`), any other at its pose (:meth:`place_obstacle`)."""
        if state.points is not None:
            self.place_points(index, state.points)
        else:
            self.place_obstacle(index, state.rotation, state.position)

    def place_points(self, index: int, points: np.ndarray) -> None:
        """Put point cloud ``index`` (of the distances' obstacles) as sensed: its points ``points`` (N, 3) [m], world
        frame, clustered anew when a new array arrives (kept while the same array object comes again, as
        :class:`Distances` does), its pose the identity, for the next calls.

        Raises:
            ConfigError: ``index`` is no point cloud, or ``points`` is not a finite N×3 array (N ≥ 1).
        """
        row = self.cloud_rows.get(index)
        if row is None:
            raise ConfigError("obstacles", f"obstacle {index} is not a point cloud: it has no sensed points")
        if self._sensed_points.get(index) is not points:
            array = np.asarray(points, dtype=float)
            if array.ndim != 2 or array.shape[1] != 3 or len(array) == 0 or not np.all(np.isfinite(array)):
                raise ConfigError("obstacles", f"sensed points must be a finite N×3 array (N ≥ 1), got shape "
                                  f"{array.shape}")  # fmt: skip
            c = list(self.cloud_rows).index(index)
            self._clusters[c] = (self._clusters[c][0], cluster_points(array))
            self._sensed_points[index] = points
            self.geometry = (*self.geometry[:7], (*self.geometry[7][:3], self._cloud_table()))
        self._place(index, np.eye(3), np.zeros(3))

    @property
    def poses(self) -> np.ndarray:
        """Each geometry's world pose (g, 4, 3: rotation, then translation), as the kernel placed it."""
        return self.work[1]

    def run_movers(self, times: np.ndarray, start: int, stop: int, rows: int) -> tuple[np.ndarray, ...]:
        """The moving obstacles' tables for rows ``start`` .. ``stop − 1`` of a buffer of ``rows`` rows at ``times``
        [s] (their motion evaluated in Python, as :class:`Distances` places them)."""
        if self.moving.size:
            if self.motion.shape[0] < rows:
                self.motion = np.zeros((rows, len(self.movers_of_run), 18))
            if self._sensor is not None:  # the obstacles as sensed (:meth:`sense`)
                self._sensed_rows(self._sensor, times, start, stop)
                return self.moving, self.planes, self.motion, self.pair_moving
            for j in range(start, stop):
                for i, (index, _) in enumerate(self.movers_of_run):
                    motion_row(self.motion[j, i], self._obstacles[index].state(float(times[j])))
        return self.moving, self.planes, self.motion, self.pair_moving

    def sense(self, sensor: Sensor) -> None:
        """Place the obstacles as ``sensor`` measures them from now on: every obstacle with a geometry is one of the
        moving ones (a static one sensed with noise jumps at each sample), and :meth:`run_movers` fills the motion
        rows from :meth:`Sensor.measure` (the same draws as the per-step loop's: a sample's noise depends only on
        its time and the sensor's seed) instead of the obstacles' true motion."""
        self._sensor = sensor
        self.movers_of_run = [(j, g) for j, g in enumerate(self.obstacle_geometry) if g is not None]
        self.moving, self.planes, self.motion, self.pair_moving = self.mover_tables(
            tuple(j for j, _ in self.movers_of_run)
        )

    def _sensed_rows(self, sensor: Sensor, times: np.ndarray, start: int, stop: int) -> None:
        """Motion rows ``start`` .. ``stop − 1`` as ``sensor`` measures the obstacles at ``times`` [s] (a row whose
        sample is the last row's, the same list from the sensor's cache, is copied)."""
        last = None
        for j in range(start, stop):
            states = sensor.measure(float(times[j]))
            if states is last:
                self.motion[j] = self.motion[j - 1]
                continue
            for i, (index, _) in enumerate(self.movers_of_run):
                motion_row(self.motion[j, i], states[index])
            last = states

    def place_obstacle(self, index: int, rotation: np.ndarray, position: np.ndarray) -> None:
        """Put obstacle ``index`` (of the distances' obstacles) at (``rotation``, ``position``), world frame, for the
        next calls (as ``Distances`` places a sensed or moving obstacle; a cloud last placed as sensed points,
        :meth:`place_points`, gets back its own)."""
        if self._sensed_points.pop(index, None) is not None:
            c = list(self.cloud_rows).index(index)
            self._clusters[c] = self._scenario_clusters[c]
            self.geometry = (*self.geometry[:7], (*self.geometry[7][:3], self._cloud_table()))
        self._place(index, rotation, position)

    def _place(self, index: int, rotation: np.ndarray, position: np.ndarray) -> None:
        """:meth:`place_obstacle`'s pose."""
        g = self.obstacle_geometry[index]
        if g is None:
            return
        row = self.G[g]
        plane = self._planes.get(g)
        if plane is not None:
            row[_pairs.ROTATION : _pairs.ROTATION + 3] = rotation @ plane[0]
            self.poses[g, :3], self.poses[g, 3] = rotation, position  # its pose, for coal's pairs with it
        else:
            row[_pairs.ROTATION : _pairs.ROTATION + 9] = np.asarray(rotation, dtype=float).reshape(-1)
        row[_pairs.TRANSLATION : _pairs.TRANSLATION + 3] = position

    def sensed_movers(self, states: dict[int, ObstacleState]) -> tuple[np.ndarray, ...]:
        """The tables of a control step whose obstacles in ``states`` (by index) have the states' twists (those at
        rest: none), one motion row filled from them."""
        turning = tuple(j for j, state in states.items() if self.obstacle_geometry[j] is not None
                        and (state.velocity.any() or state.angular_velocity.any()))  # fmt: skip
        if not turning:
            return self.still
        movers = self.step_movers.get(turning)
        if movers is None:
            if len(self.step_movers) >= 64:  # (a sensor whose moving set keeps changing: no unbounded growth)
                self.step_movers.clear()
            movers = self.step_movers[turning] = self.mover_tables(turning, rows=1)
        for i, j in enumerate(turning):
            motion_row(movers[2][0, i], states[j])
        return movers

    def mover_tables(self, obstacles: tuple[int, ...],
                     rows: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """The kernel's tables of the moving ``obstacles`` (indices; each with a geometry): their geometries, their
        planes (a half-space's normal in its own frame and 1; 0 for other shapes), ``rows`` rows of motion (zeros)
        and each pair's index among them (−1: none)."""
        geometries = [self.obstacle_geometry[j] for j in obstacles]
        planes = np.zeros((len(obstacles), 4))
        for i, g in enumerate(geometries):
            if g in self._planes:
                planes[i, :3], planes[i, 3] = self._planes[g][0], 1.0
        index = {j: i for i, j in enumerate(obstacles)}
        pair_moving = np.array([index.get(int(j), -1) for j in self._pair_obstacle], dtype=np.int64)
        return np.array(geometries, dtype=np.int64), planes, np.zeros((rows, len(obstacles), 18)), pair_moving

    def coal(self) -> None:
        """coal's distance, nearest points and normal of the pairs the kernel listed (``need``), at its poses."""
        _, poses, values, nearest, need = self.work
        shapes, pairs = self._shapes, self.pairs
        for i in need[: need[-1]].tolist():
            f, s = pairs[i, 0], pairs[i, 1]
            result = self._results[i]
            result.clear()
            coal.distance(shapes[f], coal.Transform3s(poses[f, :3], poses[f, 3]), shapes[s],
                          coal.Transform3s(poses[s, :3], poses[s, 3]), self._requests[i], result)  # fmt: skip
            values[i] = result.min_distance
            nearest[i, 0], nearest[i, 1], nearest[i, 2] = (result.getNearestPoint1(), result.getNearestPoint2(),
                                                           result.normal)  # fmt: skip
