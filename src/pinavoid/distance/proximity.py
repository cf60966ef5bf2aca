"""Minimal distances of the robot's collision pairs, and the critical points A_F they define.

Pairs are of two kinds: robot–obstacle (a link geometry and an obstacle) and robot–robot (two link geometries,
for self-collision). For every pair coal computes the signed distance d [m] (negative when penetrating), the
nearest points p₁ on the first body (always a link) and p₂ on the second (obstacle or link), world frame, and the
unit normal n from the first body to the second. A pair with d < K_prox (its kind's critical distance, owned here)
yields a critical point whose Jacobian J_F maps joint velocities to the velocity of p₁ relative to p₂:

    J_F = J(p₁)            robot–obstacle (the obstacle is fixed),
    J_F = J(p₁) − J(p₂)    robot–robot (each point fixed to its link),

so ḋ = −nᵀ J_F q̇ for either kind, and a force F on the critical point applied as J_Fᵀ F acts on both links of a
robot–robot pair, equal and opposite.

Under penetration coal's nearest points swap sides (p₂ − p₁ points into the link), but the normal stays from the
first body to the second, so every direction here is taken from the normal and stays defined at contact (d = 0)
and beyond.
"""

from __future__ import annotations

import bisect
import math
import warnings
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import coal
import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..model import Robot
from ._gjk import TOLERANCE as GJK_TOLERANCE
from ._kernels import (
    DISTANCE,
    KEY,
    KPROX,
    LOWER,
    STILL_KEY,
    STILL_WAKE,
    THRESHOLD,
    WAKE,
    cull_commit,
    cull_select,
    rigid_point_velocities,
    segments_cloud_points,
    warm_cloud_search,
)
from ._kernels import point_jacobians as _point_jacobians
from .motion import ObstacleState
from .shapes import Obstacle, Points

#: pair kinds: index in :attr:`Distances.kinds` -> name
PAIR_KINDS = ("obstacle", "self")
OBSTACLE, SELF = 0, 1


class CriticalPoint(NamedTuple):
    """A robot point close to an obstacle or to another link (the paper's A_F).

    Attributes:
        distance: signed distance of the pair [m], negative when penetrating.
        p_robot: nearest point on the (first) link, world frame [m], shape (3,).
        p_other: nearest point on the obstacle or on the second link, world frame [m], shape (3,).
        normal: unit vector from the first body towards the second, world frame, shape (3,).
        jacobian: J_F (relative for robot–robot pairs), shape (3, nv).
        link: name of the first link's collision geometry.
        other: name of the obstacle or of the second link's geometry.
        pair: index of the pair in :attr:`Distances.pairs`.
        kind: ``obstacle`` or ``self``.
    """

    distance: float
    p_robot: np.ndarray
    p_other: np.ndarray
    normal: np.ndarray
    jacobian: np.ndarray
    link: str
    other: str
    pair: int
    kind: str


class Proximity(NamedTuple):
    """The distances of one step: every pair's distance and the k critical points, stacked.

    Attributes:
        distances: signed distance of every pair [m], shape (n_pairs,): exact below its K_prox; a pair culled as far
            (:class:`Distances`) holds a lower bound instead, K_prox plus the culling's margin.
        clearance: the minimum over the robot–obstacle pairs [m] (``inf`` without obstacles), exact.
        self_clearance: the minimum over the robot–robot pairs [m] (``inf`` without self-collision pairs).
        pair_index: pair of each critical point (the pairs closer than their K_prox), shape (k,).
        point_distances: signed distance of each critical point [m], shape (k,).
        p_robot: nearest points on the first links, world frame [m], shape (k, 3).
        p_other: nearest points on the obstacles / second links, world frame [m], shape (k, 3).
        normals: unit normals from the first to the second body, world frame, shape (k, 3).
        jacobians: J_F of each critical point, shape (k, 3, nv).
        kprox: critical distance K_prox of each point's pair kind [m], shape (k,).
        kinds: kind of each point (0 robot–obstacle, 1 robot–robot), shape (k,).
        pairs: (first, second) names of every pair.
        pair_kinds: kind of every pair, shape (n_pairs,).
        n_obstacle_points: how many of the k points are robot–obstacle (they come first, in pair order).
        other_velocities: velocity of each point on the second body that its obstacle's motion gives [m/s], world
            frame, shape (k, 3) (zero for static obstacles and robot–robot points, whose motion is in J_F).
        t: the time the distances are for [s].
        pair_joints: the joints of every pair's first and second link (−1 for an obstacle), shape (n_pairs, 2).
        other_accelerations: acceleration of each point on the second body that its obstacle's motion gives
            [m/s²], world frame, shape (k, 3) (a + ω × (ω × r); zero where unknown, static, or robot–robot); only in
            :attr:`within_range`.
        within_range: with a safety range (:class:`Distances` ``safety_range``), the points of every pair closer
            than max(K_prox, range), the safety filter's (:mod:`pinavoid.safety`), with ``other_accelerations``;
            the strategies read the points closer than K_prox, these fields. None without a range.
    """

    distances: np.ndarray
    clearance: float
    self_clearance: float
    pair_index: np.ndarray
    point_distances: np.ndarray
    p_robot: np.ndarray
    p_other: np.ndarray
    normals: np.ndarray
    jacobians: np.ndarray
    kprox: np.ndarray
    kinds: np.ndarray
    pairs: tuple[tuple[str, str], ...] = ()
    pair_kinds: np.ndarray | None = None
    n_obstacle_points: int = -1
    other_velocities: np.ndarray | None = None
    t: float = 0.0
    pair_joints: np.ndarray | None = None
    other_accelerations: np.ndarray | None = None
    within_range: Proximity | None = None

    @property
    def n_points(self) -> int:
        """Number k of critical points."""
        return int(self.pair_index.size)

    @property
    def points(self) -> tuple[CriticalPoint, ...]:
        """The critical points as :class:`CriticalPoint` values, in pair order."""
        return tuple(
            CriticalPoint(
                float(self.distances[i]),
                self.p_robot[k],
                self.p_other[k],
                self.normals[k],
                self.jacobians[k],
                self.pairs[i][0],
                self.pairs[i][1],
                int(i),
                PAIR_KINDS[int(self.kinds[k])],
            )
            for k, i in enumerate(self.pair_index)
        )

    def select(self, kind: int) -> tuple[Proximity, np.ndarray]:
        """The critical points of one pair kind (``OBSTACLE`` or ``SELF``) and their indices among all, shape (k',)."""
        k = self.pair_index.size
        split = int(np.count_nonzero(self.kinds == OBSTACLE)) if self.n_obstacle_points < 0 else self.n_obstacle_points
        if (split == k and kind == OBSTACLE) or (split == 0 and kind == SELF):
            return self, np.arange(k)
        # the points are in pair order, robot–obstacle pairs first: each kind is a slice (views, no copies)
        index = slice(0, split) if kind == OBSTACLE else slice(split, k)
        return self._take(index, split if kind == OBSTACLE else 0), np.arange(k)[index]

    def closer_than_kprox(self, **fields: Any) -> Proximity:
        """The points closer than their K_prox (a :attr:`within_range` view without the range's extra points);
        ``fields`` set others of the result."""
        # plain floats and lists: at a few tens of points NumPy's comparisons and index searches cost more
        keep = [i for i, (d, kprox) in enumerate(zip(self.point_distances.tolist(), self.kprox.tolist(), strict=True))
                if d < kprox]  # fmt: skip
        if len(keep) == self.pair_index.size:
            return self._replace(**fields) if fields else self
        if self.n_obstacle_points < 0:
            kinds = self.kinds.tolist()
            n_obs = sum(1 for i in keep if kinds[i] == OBSTACLE)
        else:
            n_obs = bisect.bisect_left(keep, self.n_obstacle_points)
        return self._take(np.array(keep, dtype=np.int64), n_obs,
                          **{"other_accelerations": None, "within_range": None, **fields})  # fmt: skip

    def _take(self, index: slice | np.ndarray, n_obstacle_points: int, **fields: Any) -> Proximity:
        """The points ``index`` (a slice: views; or indices: copies, by ``take``, cheaper than fancy indexing at
        these sizes) of this set, ``n_obstacle_points`` of them robot–obstacle ones; ``fields`` set others."""

        def pick(a: np.ndarray) -> np.ndarray:
            return a[index] if isinstance(index, slice) else a.take(index, axis=0)

        velocities, accelerations = self.other_velocities, self.other_accelerations
        return self._replace(
            pair_index=pick(self.pair_index), point_distances=pick(self.point_distances),
            p_robot=pick(self.p_robot), p_other=pick(self.p_other), normals=pick(self.normals),
            jacobians=pick(self.jacobians), kprox=pick(self.kprox), kinds=pick(self.kinds),
            n_obstacle_points=n_obstacle_points, other_velocities=None if velocities is None else pick(velocities),
            **{"other_accelerations": None if accelerations is None else pick(accelerations), **fields},
        )  # fmt: skip


class PairTables(NamedTuple):
    """What a compiled loop needs of :class:`Distances`' pairs (:meth:`Distances.pair_tables`).

    Attributes:
        kprox: each pair's critical distance K_prox [m], shape (n_pairs,).
        masks, other_masks: the joints that move each pair's first and second body, shape (n_pairs, nv) (zeros for
            an obstacle).
        relative: whether each pair is robot–robot (its J_F the relative Jacobian), shape (n_pairs,).
        pair_obstacle: each pair's obstacle (an index of :attr:`Distances.obstacles`; −1: robot–robot).
        obstacle_geometries: each obstacle's geometry in the geometry model (None: a point cloud).
        moving: the obstacles that move, as (index in :attr:`Distances.obstacles`, geometry).
        clouds: whether a point cloud is among the obstacles.
        pair_geometries: each pair's first geometry (a link's) and second (an obstacle's or a link's; −1: a point
            cloud) in the geometry model, shape (n_pairs, 2).
        cloud_clusters: each point cloud as (its index in :attr:`Distances.obstacles`, its points' radius [m], the
            cloud clustered in its own frame by :func:`cluster_points`), the arrays the per-step path searches.
    """

    kprox: np.ndarray
    masks: np.ndarray
    other_masks: np.ndarray
    relative: np.ndarray
    pair_obstacle: np.ndarray
    obstacle_geometries: tuple[int | None, ...]
    moving: tuple[tuple[int, int], ...]
    clouds: bool
    pair_geometries: np.ndarray | None = None
    cloud_clusters: tuple[tuple[int, float, tuple[np.ndarray, ...]], ...] = ()


class Distances:
    """The collision pairs of a robot in a static scene, evaluated with one batched coal call per update.

    The obstacles are added to a copy of the robot's collision model as geometries fixed to the world. Pairs:
    every (link geometry, obstacle) but those of geometries fixed to the world (the base, which no joint moves,
    may stand on a table), then the given robot–robot ``self_pairs``.

    **Culling** (``cull``, when :meth:`compute` is given q): a pair far from its K_prox is not asked of coal. No
    point of a link moves by more than Σ_j ρ_j |q_j − q'_j| between two configurations, ρ_j a bound of the
    distance from joint j's axis to the link's geometry fixed by the model (:func:`reach_matrix`), so a pair
    computed as d' at q' is at least d' − Σ_j ρ_j |q_j − q'_j| (both links' sums for a robot–robot pair) at q,
    less how far the obstacle moved meanwhile (a moving or sensed obstacle: ‖Δp‖ + ‖ΔR‖_F ρ_o, ρ_o its radius;
    these bounds add up over the calls, :func:`~pinavoid.distance._kernels.cull_select`). Pairs whose bound is
    below K_prox + ``cull_margin`` and each kind's nearest pair of the last call are computed, and then the culled
    pairs whose bound is below the smallest distance of their kind, until that minimum is exact. The critical
    points and both clearances are therefore those of every pair computed (exact as long as coal's own error is
    below ``cull_margin``); a culled pair's entry in :attr:`Proximity.distances` is a lower bound, K_prox + the
    margin. Every query starts GJK from the same guess
    (no warm start from a pair's previous query), so a pair's distance does not depend on when it was last
    computed. Robots with joints other than 1-dof revolute and prismatic ones (or unbounded prismatic joints)
    compute every pair, and so does a call whose prismatic joints are beyond their limits (the reach assumes them
    within; the bounds resume at the next configuration within them).

    Args:
        robot: the robot.
        obstacles: the obstacles.
        Kprox: critical distance K_prox of robot–obstacle pairs [m].
        self_pairs: robot–robot pairs as indices (a, b) into ``robot.collision_model.geometryObjects``.
        Kprox_self: critical distance of robot–robot pairs [m] (default ``Kprox``).
        cull: cull the pairs far from their K_prox (the result is the same; False computes every pair).
        cull_margin: pairs whose lower bound is below K_prox + this [m] are computed.
        safety_range: the safety filter's range [m] (``safety.range``; 0: none): every pair closer than it is
            computed whatever K_prox, and :attr:`Proximity.within_range` holds its points; the strategies' points
            (those closer than K_prox) are the same as without it.
    """

    def __init__(self, robot: Robot, obstacles: Sequence[Obstacle], Kprox: float,
                 self_pairs: Sequence[tuple[int, int]] = (), Kprox_self: float | None = None, *, cull: bool = True,
                 cull_margin: float = 1e-4, safety_range: float = 0.0) -> None:  # fmt: skip
        self.robot = robot
        if not (math.isfinite(safety_range) and safety_range >= 0.0):
            raise ConfigError("safety.range", f"must be a finite number >= 0 [m], got {safety_range!r}")
        self.safety_range = float(safety_range)
        self.obstacles = tuple(obstacles)
        self.Kprox = float(Kprox)
        self.Kprox_self = float(Kprox if Kprox_self is None else Kprox_self)
        #: the robot–robot pairs, as given
        unique: dict[frozenset[int], tuple[int, int]] = {}
        for a, b in self_pairs:  # a pair given twice, in either order, is one pair (coal keeps one)
            unique.setdefault(frozenset((int(a), int(b))), (int(a), int(b)))
        self_pairs = list(unique.values())
        self.self_pairs: tuple[tuple[int, int], ...] = tuple(self_pairs)
        gm = pin.GeometryModel()
        link_ids = [gm.addGeometryObject(pin.GeometryObject(geom)) for geom in robot.collision_model.geometryObjects]
        obstacle_ids: list[int | None] = []
        for obstacle in self.obstacles:
            if isinstance(obstacle, Points):  # point clouds: their own distances (_CloudPairs), not coal pairs
                obstacle_ids.append(None)
                continue
            go = pin.GeometryObject(obstacle.name, 0, 0, obstacle.placement(), obstacle.geometry())
            obstacle_ids.append(gm.addGeometryObject(go))
        pairs, bodies = [], []
        names = [g.name for g in gm.geometryObjects]
        pair_obstacles = []
        movable = [li for li in link_ids if gm.geometryObjects[li].parentJoint != 0]  # the base can avoid nothing
        for li in movable:
            for j, (oi, obstacle) in enumerate(zip(obstacle_ids, self.obstacles, strict=True)):
                if oi is None:
                    continue
                gm.addCollisionPair(pin.CollisionPair(li, oi))
                pairs.append((names[li], obstacle.name))
                bodies.append((li, None))
                pair_obstacles.append(j)
        self._n_coal = len(pairs)
        clouds = [(j, o) for j, o in enumerate(self.obstacles) if isinstance(o, Points)]
        self._clouds = _CloudPairs(gm, movable, clouds, max(self.Kprox, self.safety_range)) if clouds else None
        for j, obstacle in clouds:  # after the coal obstacle pairs: links × clouds
            for li in movable:
                pairs.append((names[li], obstacle.name))
                bodies.append((li, None))
                pair_obstacles.append(j)
        self._obstacle_ids = obstacle_ids
        self._displaced = False
        #: obstacles that move: (index in :attr:`obstacles`, geometry id)
        self._moving = [(j, oi) for j, (oi, o) in enumerate(zip(obstacle_ids, self.obstacles, strict=True))
                        if o.motion is not None and oi is not None]  # fmt: skip
        #: the obstacles whose state a query at t takes from their motion: those in _moving and the moving clouds
        self._movers = [j for j, o in enumerate(self.obstacles) if o.motion is not None
                        and (obstacle_ids[j] is not None or isinstance(o, Points))]  # fmt: skip
        self.n_obstacle_pairs = len(pairs)
        for a, b in self_pairs:
            gm.addCollisionPair(pin.CollisionPair(link_ids[a], link_ids[b]))
            pairs.append((names[link_ids[a]], names[link_ids[b]]))
            bodies.append((link_ids[a], link_ids[b]))
        self.geometry_model = gm
        #: (first, second) names of every pair, in evaluation order: robot–obstacle pairs, then robot–robot
        self.pairs: tuple[tuple[str, str], ...] = tuple(pairs)
        #: kind of every pair (0 robot–obstacle, 1 robot–robot), shape (n_pairs,)
        self.kinds = np.array([OBSTACLE] * self.n_obstacle_pairs + [SELF] * len(self_pairs), dtype=np.int64)
        nv = robot.nv
        zero = np.zeros(nv)
        # per pair: which joints move the first and the second body, shape (n_pairs, nv)
        self._masks = np.array([robot.support_mask(gm.geometryObjects[a].parentJoint) for a, _ in bodies],
                               dtype=float).reshape(len(pairs), nv)  # fmt: skip
        self._other_masks = np.array([zero if b is None else robot.support_mask(gm.geometryObjects[b].parentJoint)
                                      for _, b in bodies], dtype=float).reshape(len(pairs), nv)  # fmt: skip
        self._relative = self.kinds == SELF
        joint_of = [int(go.parentJoint) for go in gm.geometryObjects]
        self._pair_joints = np.array([(joint_of[a], -1 if b is None else joint_of[b]) for a, b in bodies],
                                     dtype=np.int64).reshape(len(pairs), 2)  # fmt: skip
        cloud_pairs = range(self._n_coal, self.n_obstacle_pairs)  # (their second geometry: −1, not the obstacle's)
        self._pair_geometries = np.array([(a, -1 if i in cloud_pairs else (obstacle_ids[pair_obstacles[i]]
                                           if b is None else b)) for i, (a, b) in enumerate(bodies)],
                                         dtype=np.int64).reshape(len(pairs), 2)  # fmt: skip
        self._pair_obstacle = np.array(pair_obstacles + [-1] * len(self_pairs), dtype=np.int64)
        self._obstacle_of = self._pair_obstacle.tolist()
        self._kprox = np.array([self.Kprox] * self.n_obstacle_pairs + [self.Kprox_self] * len(self_pairs))
        #: the distance below which a pair gives a point [m]: K_prox, or the safety range where it is larger
        self._near = np.maximum(self._kprox, self.safety_range)
        # the coal pairs (geometry_model.collisionPairs: robot–obstacle, then robot–robot) for the culling
        coal_pairs = list(gm.collisionPairs)
        self._kprox_coal = np.concatenate([self._near[: self._n_coal], self._near[self.n_obstacle_pairs :]])
        self._threshold = self._kprox_coal + float(cull_margin)
        # the robot–obstacle coal pairs are link-major: a row of obstacles per link geometry
        n_coal_obstacles = sum(1 for oi in obstacle_ids if oi is not None)
        self._n_rows = len(movable) if n_coal_obstacles else 0
        self._links = np.array(movable, dtype=np.int64)
        # first and second geometry of every coal pair; row 2 starts with (obstacles per row, robot–obstacle pairs)
        self._pairs = np.zeros((3, max(len(coal_pairs), 2)), dtype=np.int64)
        self._pairs[0, : len(coal_pairs)] = [cp.first for cp in coal_pairs]
        self._pairs[1, : len(coal_pairs)] = [cp.second for cp in coal_pairs]
        self._pairs[2, :2] = max(n_coal_obstacles, 1), self._n_coal
        # each obstacle geometry's radius about its origin [m] (inf: unbounded) and last placement (_place)
        self._radius: dict[int, float] = {}
        for oi in obstacle_ids:
            if oi is not None:
                try:
                    centre, radius = _bounding_sphere(gm.geometryObjects[oi].geometry)
                    self._radius[oi] = float(np.linalg.norm(centre)) + radius
                except AttributeError:
                    self._radius[oi] = np.inf
        self._placed: dict[int, tuple[list, list]] = {}
        for oi, obstacle in zip(obstacle_ids, self.obstacles, strict=True):
            if oi is not None:
                placement = obstacle.placement()
                self._placed[oi] = (placement.translation.tolist(), placement.rotation.ravel().tolist())
        #: ρ per geometry and joint [m] (None: every pair is computed)
        self.reach = reach_matrix(robot, gm) if cull else None
        # the prismatic joints' coordinates and limits: a configuration beyond them is not bounded (every pair)
        model = robot.model
        self._prismatic = np.array([model.joints[j].idx_q for j in range(1, model.njoints) if _is_prismatic(model, j)],
                                   dtype=np.int64)  # fmt: skip
        self._slide_lower = model.lowerPositionLimit[self._prismatic]
        self._slide_upper = model.upperPositionLimit[self._prismatic]
        self.cull_margin = float(cull_margin)
        self.reset()
        self._no_velocity = np.zeros((0, 3))
        self._empty = (np.zeros(0, dtype=int), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                       np.zeros((0, 3, nv)), np.zeros(0), np.zeros(0, dtype=np.int64))  # fmt: skip

    def reset(self) -> None:
        """Fresh coal data and no culling bound carried over: a run that must not depend on what was computed
        before (:meth:`pinavoid.sim.Simulation.run`) starts from here."""
        self.geometry_data = pin.GeometryData(self.geometry_model)
        # coal deprecates enable_cached_gjk_guess but still starts from the cached guess while it is set
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            for request in self.geometry_data.distanceRequests:  # every query from the same guess: no history
                request.gjk_initial_guess = coal.GJKInitialGuess.DefaultGuess
                request.enable_cached_gjk_guess = False
                # GJK to the compiled one's tolerance: a sphere or capsule against a hull is then the same distance
                # to round-off on both loops (coal's default, 1e-6 relative, leaves ~1e-9 m against the Panda's)
                request.gjk_tolerance = GJK_TOLERANCE
        self._results = list(self.geometry_data.distanceResults)
        count, nv = len(self.geometry_model.collisionPairs), self.robot.nv
        # the culling's state (_kernels.cull_select): per pair KEY (−inf: never computed), THRESHOLD, LOWER, KPROX,
        # DISTANCE; per row of robot–obstacle pairs WAKE, ROW_KEY, STILL_WAKE and STILL_KEY; each geometry's travel
        self._table = np.zeros((5, count))
        self._table[KEY] = -np.inf
        self._table[THRESHOLD] = self._threshold
        self._table[KPROX] = self._kprox_coal
        self._rows = np.full((4, self._n_rows), -np.inf)
        self._travel = np.zeros(len(self.geometry_model.geometryObjects))
        self._shift = 0.0  # the sum of the obstacle geometries' travels
        self._q_last: np.ndarray | None = None
        self._need = np.ones(count, dtype=np.bool_)
        self._sticky = np.zeros(0, dtype=np.int64)
        self._zero_q = np.zeros(nv)
        self._reach = np.zeros((len(self.geometry_model.geometryObjects), nv)) if self.reach is None else self.reach
        self._all = np.arange(count, dtype=np.int64)
        #: coal pairs computed by the last :meth:`compute` (the rest were culled)
        self.computed_pairs = count

    def _place(self, oi: int, rotation: np.ndarray, position: np.ndarray) -> None:
        """Place the obstacle geometry ``oi`` (world frame); its travel grows by a bound of how far any of its points
        moved, ‖Δp‖ + ‖ΔR‖_F ρ (ρ its radius about its origin), or, for an unbounded shape that turned, its pairs'
        bounds are forgotten."""
        p, R = position.tolist(), rotation.ravel().tolist()  # plain floats: cheaper than NumPy at this size
        last = self._placed.get(oi)
        if last is not None and last[0] == p and last[1] == R:
            return
        self.geometry_model.geometryObjects[oi].placement = pin.SE3(rotation, position)
        self._placed[oi] = (p, R)
        if last is None:
            return
        step = math.dist(p, last[0])
        if last[1] != R:
            step += math.dist(R, last[1]) * self._radius[oi]  # ‖ΔR‖_F ρ
        if not math.isfinite(step):  # a half-space that turned, or a non-finite pose: no bound
            self._table[KEY, self._column_of(oi)] = -np.inf
            self._rows[WAKE] = -np.inf
            return
        if step > 0.0 and self._travel[oi] == 0.0:  # its first motion: its terms leave the rows' STILL entries
            self._rows[STILL_WAKE] = -np.inf
            self._rows[STILL_KEY] = -np.inf
        self._travel[oi] += step
        # rounded up: the sum grows by at least what each obstacle's own travel did, even where its spacing is coarse
        self._shift = math.nextafter(self._shift + step, math.inf)

    def _column_of(self, oi: int) -> np.ndarray:
        """The robot–obstacle coal pairs of obstacle geometry ``oi``."""
        return np.flatnonzero(self._pairs[1, : self._n_coal] == oi)

    def _coal_pairs(self, q: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(every coal pair's distance [m] (``geometry_model.collisionPairs`` order), exact where computed, K_prox +
        the margin (a lower bound) where culled; the critical pairs; the smallest robot–obstacle and robot–robot
        distances [m], exact): see the class notes. The geometry placements are up to date."""
        gm, gd, need, table = self.geometry_model, self.geometry_data, self._need, self._table
        bounded = q is not None and self.reach is not None
        if q is not None and bounded and self._prismatic.size:  # the reach holds within the prismatic limits only
            slide = q[self._prismatic]
            bounded = bool(np.all(slide >= self._slide_lower) and np.all(slide <= self._slide_upper))
        if bounded and self._q_last is None:
            self._q_last = np.array(q, dtype=float)  # the first configuration: every pair is computed at it
        index = cull_select(self._zero_q if q is None else q, self._zero_q if self._q_last is None else self._q_last,
                            self._reach, self._travel, self._links, self._pairs, table, self._rows, self._shift,
                            self._sticky, bounded, need)  # fmt: skip
        if 4 * index.size > need.size:  # most pairs: all of them in one call (coal's loop costs ~3 ns a pair)
            pin.computeDistances(gm, gd)
            index = self._all
            values = np.array([res.min_distance for res in self._results])
        else:  # a few: one call each (~0.3 µs)
            values = np.array([pin.computeDistance(gm, gd, i).min_distance for i in index.tolist()])
        commit = (values, index, bounded, self._travel, self._pairs, table, self._rows, self._shift, need)
        candidates, near, self._sticky, clearance, self_clearance = cull_commit(*commit)
        if candidates.size:  # each kind's minimum exact: the culled pairs whose bound is below the smallest distance
            extra_pairs, extra_values = nearer_candidates(
                candidates,
                index,
                values,
                table[LOWER],
                self._n_coal,
                lambda i: pin.computeDistance(gm, gd, i).min_distance,
            )
            index = np.concatenate((index, extra_pairs))
            values = np.concatenate((values, extra_values))
            candidates, near, self._sticky, clearance, self_clearance = cull_commit(values, index, *commit[2:])
        self.computed_pairs = index.size
        return table[DISTANCE].copy(), near, clearance, self_clearance

    @property
    def n_pairs(self) -> int:
        return len(self.pairs)

    @property
    def n_self_pairs(self) -> int:
        return self.n_pairs - self.n_obstacle_pairs

    @property
    def moving(self) -> bool:
        """Whether an obstacle moves (then :meth:`compute` needs the time)."""
        return bool(self._moving)

    def pair_tables(self) -> PairTables:
        """The pairs as a compiled loop reads them (copies: :class:`PairTables`)."""
        clouds = self._clouds
        clusters: tuple[tuple[int, float, tuple[np.ndarray, ...]], ...] = ()
        if clouds is not None:
            each = zip(clouds.clouds, clouds.radii, clouds.clustered, strict=True)
            clusters = tuple((j, r, clustered) for (j, _), r, clustered in each)
        return PairTables(self._kprox.copy(), self._masks.copy(), self._other_masks.copy(), self._relative.copy(),
                          self._pair_obstacle.copy(), tuple(self._obstacle_ids), tuple(self._moving),
                          clouds is not None, self._pair_geometries.copy(), clusters)  # fmt: skip

    def obstacle_states(self, t: float) -> list[ObstacleState]:
        """Pose and twist of every obstacle at time ``t`` [s], in :attr:`obstacles` order."""
        return [obstacle.state(t) for obstacle in self.obstacles]

    def compute(self, data: pin.Data, t: float = 0.0, sensed: Sequence[ObstacleState] | None = None,
                q: np.ndarray | None = None) -> Proximity:  # fmt: skip
        """Distances and critical points at the configuration whose kinematics ``data`` holds, at time ``t`` [s]
        (the moving obstacles' poses and twists then), or among the obstacles as ``sensed`` (one state per obstacle,
        in :attr:`obstacles` order: what a sensor measured).

        ``data`` must hold the joint placements and the joint Jacobians in the WORLD convention (``data.J`` from
        ``computeJointJacobians`` or ``computeJointJacobiansTimeVariation``); ``q`` [rad] is that configuration
        (given, the pairs far from their K_prox are culled: the same result, see the class notes).
        """
        model = self.robot.model
        states = self.query_states(t, sensed, every=self._displaced)  # (those placed as sensed go back)
        ids = self._obstacle_ids
        for j, state in states.items():
            oi = ids[j]
            if oi is not None:
                self._place(oi, state.rotation, state.position)
        self._displaced = sensed is not None
        pin.updateGeometryPlacements(model, data, self.geometry_model, self.geometry_data)
        d, near, clearance, self_clearance = self._coal_pairs(q)
        if self._clouds is not None:
            return self._compute_with_clouds(self._clouds, data, t, states, d, clearance, self_clearance)
        results = self._results
        n_obs = self.n_obstacle_pairs
        near_list = near.tolist()
        if not near_list:
            return self._with_range(Proximity(d, clearance, self_clearance, *self._empty, self.pairs, self.kinds, 0,
                                              self._no_velocity, t, self._pair_joints), states, [])  # fmt: skip
        n_first = sum(1 for i in near_list if i < n_obs)
        picked = [results[i] for i in near_list]
        # one concatenation, laid out (3, k, 3) so each of the three blocks is contiguous
        flat = [res.getNearestPoint1() for res in picked]
        flat += [res.getNearestPoint2() for res in picked]
        flat += [res.normal for res in picked]
        p_robot, p_other, normal = np.concatenate(flat).reshape(3, -1, 3)
        J_world = data.J if data.J.ndim == 2 else data.J.reshape(6, -1)  # eigenpy gives a 1-joint robot's as (6,)
        jacobians = _point_jacobians(J_world, p_robot, p_other, self._masks, self._other_masks, self._relative, near)
        velocities = self._point_velocities(states, near_list, p_other) if states else np.zeros((len(near_list), 3))
        proximity = Proximity(d, clearance, self_clearance, near, d[near], p_robot, p_other, normal, jacobians,
                              self._kprox[near], self.kinds[near], self.pairs, self.kinds, n_first, velocities,
                              t, self._pair_joints)  # fmt: skip
        return self._with_range(proximity, states, near_list)

    def _with_range(self, proximity: Proximity, states: dict[int, ObstacleState], near: list[int]) -> Proximity:
        """Without a safety range, ``proximity`` as it is; with one, the strategies' points (closer than K_prox)
        with every point within the range as :attr:`Proximity.within_range` (and the obstacles' accelerations)."""
        if self.safety_range <= 0.0:
            return proximity
        accelerations = np.zeros((len(near), 3))
        obstacle_of = self._obstacle_of
        groups: dict[int, list[int]] = {}  # the points of each obstacle with a state, in one pass
        for k, i in enumerate(near if states else ()):
            j = obstacle_of[i]
            if j in states:
                groups.setdefault(j, []).append(k)
        for j, rows in groups.items():  # one call an obstacle: a + ω × (ω × r), just a without a spin
            state = states[j]
            if state.angular_velocity.any():
                accelerations[rows] = state.point_acceleration(proximity.p_other[rows])
            elif state.acceleration is not None:
                accelerations[rows] = state.acceleration
        wide = proximity._replace(other_accelerations=accelerations)
        return wide.closer_than_kprox(within_range=wide)

    def pair_masks(self, pair_index: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For pairs ``pair_index``: which joints move the first body (k, nv), the second (k, nv) (0/1), and
        whether the pair is robot–robot (k,)."""
        return self._masks[pair_index], self._other_masks[pair_index], self._relative[pair_index]

    def query_states(self, t: float = 0.0, sensed: Sequence[ObstacleState] | None = None, *,
                     every: bool = False) -> dict[int, ObstacleState]:  # fmt: skip
        """Where the obstacles are for a query at time ``t`` [s], by their index in :attr:`obstacles`: each one as
        ``sensed`` (given: one state per obstacle), else each moving one (a moving point cloud too) by its motion
        at ``t`` (with ``every``, each
        obstacle: the others where the scenario puts them, e.g. to put back obstacles last placed as sensed).

        Raises:
            ConfigError: ``sensed`` is not one state per obstacle.
        """
        if sensed is not None:
            if len(sensed) != len(self.obstacles):
                raise ConfigError("obstacles", f"expected {len(self.obstacles)} obstacle states, got {len(sensed)}")
            return dict(enumerate(sensed))
        wide = self.safety_range > 0.0  # the safety filter's barriers feed the obstacles' accelerations forward
        if every:
            return {j: obstacle.state(t, wide) for j, obstacle in enumerate(self.obstacles)}
        return {j: self.obstacles[j].state(t, wide) for j in self._movers}

    def _point_velocities(self, states: dict[int, ObstacleState], near: list[int], p_other: np.ndarray) -> np.ndarray:
        """The velocity v + ω × (p − c) of each critical point on an obstacle that moves (its state's twist is not
        zero) [m/s], shape (k, 3); zero elsewhere. One compiled call per moving obstacle with critical points."""
        velocities = np.zeros((len(near), 3))
        obstacle_of = self._obstacle_of
        groups: dict[int, list[int]] = {}  # the critical points of each obstacle with a state, in one pass
        for k, i in enumerate(near):
            j = obstacle_of[i]
            if j in states:
                groups.setdefault(j, []).append(k)
        for j, rows in groups.items():
            state = states[j]
            if state.velocity.any() or state.angular_velocity.any():
                rigid_point_velocities(state.velocity, state.angular_velocity, state.position, p_other,
                                       np.array(rows, dtype=np.int64), velocities)  # fmt: skip
        return velocities

    def _compute_with_clouds(self, clouds: _CloudPairs, data: pin.Data, t: float, states: dict[int, ObstacleState],
                             coal_distances: np.ndarray, coal_clearance: float, self_clearance: float
                             ) -> Proximity:  # fmt: skip
        """:meth:`compute` for a scene with point clouds: the coal pairs, then each link × cloud pair's nearest
        point (:class:`_CloudPairs`), then the robot–robot pairs."""
        results, n_coal = self._results, self._n_coal
        coal_values = coal_distances.tolist()
        poses = {j: states[j] if j in states else self.obstacles[j].state(t) for j, _ in clouds.clouds}
        cloud_values, cloud_points = clouds.compute(self.geometry_data, poses)
        values = coal_values[:n_coal] + cloud_values + coal_values[n_coal:]
        d = np.array(values)
        n_obs = self.n_obstacle_pairs
        clearance = min([coal_clearance, *cloud_values])
        near_list = [i for i, v in enumerate(values) if v < self._near[i]]
        n_first = sum(1 for i in near_list if i < n_obs)
        if not near_list:
            return self._with_range(Proximity(d, clearance, self_clearance, *self._empty, self.pairs, self.kinds, 0,
                                              self._no_velocity, t, self._pair_joints), states, [])  # fmt: skip
        near = np.array(near_list)
        p_robot, p_other, normal = (
            np.empty((len(near_list), 3)),
            np.empty((len(near_list), 3)),
            np.empty((len(near_list), 3)),
        )
        for k, i in enumerate(near_list):
            if n_coal <= i < n_obs:
                p_robot[k], p_other[k], normal[k] = cloud_points[i - n_coal]
            else:
                res = results[i if i < n_coal else i - (n_obs - n_coal)]
                p_robot[k], p_other[k], normal[k] = res.getNearestPoint1(), res.getNearestPoint2(), res.normal
        J_world = data.J if data.J.ndim == 2 else data.J.reshape(6, -1)
        jacobians = _point_jacobians(J_world, p_robot, p_other, self._masks, self._other_masks, self._relative, near)
        moving = {j: pose for j, pose in poses.items() if self.obstacles[j].motion is not None}
        velocities = self._point_velocities({**moving, **states}, near_list, p_other)
        proximity = Proximity(d, clearance, self_clearance, near, d[near], p_robot, p_other, normal, jacobians,
                              self._kprox[near], self.kinds[near], self.pairs, self.kinds, n_first, velocities,
                              t, self._pair_joints)  # fmt: skip
        return self._with_range(proximity, {**moving, **states}, near_list)


def cluster_points(points: np.ndarray, size: int = 32, group: int = 16) -> tuple[np.ndarray, ...]:
    """A cloud split into clusters of at most ``size`` points by median cuts along the widest axis, and the clusters
    into groups of ``group`` consecutive ones (a subtree of the cuts): (the points reordered so each cluster is
    contiguous (N, 3), starts (C,), ends (C,), centres (C, 3), radii (C,) [m], first and last-plus-one cluster of
    each group (G,), the groups' centres (G, 3) and radii (G,) [m]). Every point of a cluster (a group) is within
    its radius of its centre: the layout :func:`~pinavoid.distance._kernels.segments_cloud_nearest` searches."""
    if size < 1 or group < 1 or len(points) == 0:
        raise ValueError(f"cluster_points needs points and sizes >= 1, got {len(points)} points, {size}, {group}")
    order = np.arange(len(points))
    pending, leaves = [(0, len(points))], []
    while pending:
        lo, hi = pending.pop()
        if hi - lo <= size:
            leaves.append((lo, hi))
            continue
        chunk = points[order[lo:hi]]
        axis = int(np.argmax(np.ptp(chunk, axis=0)))
        half = (hi - lo) // 2
        order[lo:hi] = order[lo:hi][np.argpartition(chunk[:, axis], half)]
        pending += [(lo + half, hi), (lo, lo + half)]
    leaves.sort()
    ordered = np.ascontiguousarray(points[order], dtype=float)

    def bound(lo: int, hi: int) -> tuple[np.ndarray, float]:
        centre = ordered[lo:hi].mean(axis=0)
        return centre, float(np.linalg.norm(ordered[lo:hi] - centre, axis=1).max()) * (1.0 + 1e-12) + 1e-15

    starts = np.array([lo for lo, _ in leaves], dtype=np.int64)
    ends = np.array([hi for _, hi in leaves], dtype=np.int64)
    spheres = [bound(lo, hi) for lo, hi in leaves]
    first = np.arange(0, len(leaves), group, dtype=np.int64)
    last = np.minimum(first + group, len(leaves))
    groups = [bound(int(starts[f]), int(ends[e - 1])) for f, e in zip(first, last, strict=True)]
    return (ordered, starts, ends, np.array([c for c, _ in spheres]), np.array([r for _, r in spheres]), first, last,
            np.array([c for c, _ in groups]), np.array([r for _, r in groups]))  # fmt: skip


def nearer_candidates(candidates: np.ndarray, index: np.ndarray, values: np.ndarray, lower: np.ndarray, split: int,
                      distance: Callable[[int], float]) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The culled pairs to compute so that each kind's minimum is exact, and their distances [m].

    ``candidates`` (from :func:`~pinavoid.distance._kernels.cull_commit`) may be nearer than the smallest distance of
    their kind among the pairs ``index`` computed as ``values`` (robot–obstacle pairs below ``split``, robot–robot
    from it); ``lower`` holds their lower bounds. Nearest bound first, each is computed (``distance(i)``) while its
    bound is below its kind's minimum so far. Returns (their indices, their distances)."""
    best = [values[index < split].min(initial=np.inf), values[index >= split].min(initial=np.inf)]
    pairs, found = [], []
    for i in sorted(candidates.tolist(), key=lambda i: (i >= split, lower[i])):
        kind = int(i >= split)
        if lower[i] < best[kind]:
            value = distance(i)
            best[kind] = min(best[kind], value)
            pairs.append(i)
            found.append(value)
    return np.array(pairs, dtype=np.int64), np.array(found, dtype=float)


def _is_prismatic(model: pin.Model, joint: int) -> bool:
    """Whether ``joint`` is a 1-dof prismatic joint (along an axis or unaligned; not a planar joint)."""
    name = model.joints[joint].shortname()
    return name.startswith("JointModelP") and "Planar" not in name and model.joints[joint].nq == 1


def reach_matrix(robot: Robot, geometry_model: pin.GeometryModel) -> np.ndarray | None:
    """ρ[g, j] (in [m] per unit of q_j): no point of geometry g moves by more than Σ_j ρ[g, j] |q_j − q'_j| between two
    configurations q and q' (zero rows for geometries fixed to the world); None when the model has a joint other
    than a 1-dof revolute or prismatic one, or a prismatic joint without finite limits.

    Moving the joints one at a time from q' to q, a revolute joint j turns the point about its axis by
    |q_j − q'_j|, a chord no longer than that arc times the point's distance to the axis, itself at most the sum of
    the joint placements' offsets from joint j to the geometry's joint (each prismatic joint among them adding its
    largest extension), the geometry's offset and its radius about its frame's origin; a prismatic joint j moves the
    point by |q_j − q'_j|.
    """
    model = robot.model
    if model.nq != model.nv:
        return None
    prismatic = set()
    for j in range(1, model.njoints):
        name, joint = model.joints[j].shortname(), model.joints[j]
        if joint.nq != 1 or joint.nv != 1:
            return None
        if _is_prismatic(model, j):
            prismatic.add(j)
        elif not (name.startswith("JointModelR") and "Unbounded" not in name and "RUB" not in name):
            return None  # neither revolute nor prismatic
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    extension = {}
    for j in prismatic:
        k = model.joints[j].idx_q
        extension[j] = max(abs(float(lower[k])), abs(float(upper[k])))
        if not np.isfinite(extension[j]):
            return None
    reach = np.zeros((len(geometry_model.geometryObjects), model.nv))
    for g, go in enumerate(geometry_model.geometryObjects):
        joint = int(go.parentJoint)
        if joint == 0:
            continue
        try:
            centre, radius = _bounding_sphere(go.geometry)
        except AttributeError:  # a shape without a known bound: every pair is computed
            return None
        tail = float(np.linalg.norm(go.placement.act(centre))) + radius  # the farthest point from the joint's origin
        path = []  # the joints from the geometry's up to the root
        while joint != 0:
            path.append(joint)
            joint = int(model.parents[joint])
        offset = tail
        for k in path:  # from the geometry's joint towards the root: offset = farthest reach from joint k's origin
            v = model.joints[k].idx_v
            reach[g, v] = 1.0 if k in prismatic else offset
            offset += float(np.linalg.norm(model.jointPlacements[k].translation)) + extension.get(k, 0.0)
    return reach


def _bounding_sphere(shape: coal.CollisionGeometry) -> tuple[np.ndarray, float]:
    """Centre (in the shape's frame) [m] and radius [m] of a sphere holding ``shape``."""
    if isinstance(shape, coal.Capsule):
        return np.zeros(3), float(shape.radius + shape.halfLength)
    if isinstance(shape, coal.Sphere):
        return np.zeros(3), float(shape.radius)
    if isinstance(shape, coal.Box):
        return np.zeros(3), float(np.linalg.norm(shape.halfSide))
    if isinstance(shape, coal.Cylinder):
        return np.zeros(3), float(np.hypot(shape.radius, shape.halfLength))
    vertices = np.asarray(shape.points() if hasattr(shape, "points") else shape.vertices(), dtype=float)
    centre = 0.5 * (vertices.max(axis=0) + vertices.min(axis=0))
    return centre, float(np.linalg.norm(vertices - centre, axis=1).max())


class _CloudPairs:
    """The link × point-cloud pairs: each link geometry's distance to its nearest point of each cloud.

    A capsule's or a sphere's distance is exact at any distance: the point nearest its axis segment in the cloud
    clustered twice by :func:`cluster_points`, by a compiled search that bounds the groups and clusters from below
    and visits only those that may hold a nearer point. Another shape is culled: a k-d tree of each cloud (in its
    own frame) gives, in one batched query, the point p nearest its bounding-sphere centre c, so |c − p| − R_g − r
    (R_g the bounding radius, r the points' radius) bounds its distance from below; when that bound is not below
    K_prox it is logged as the distance (no critical point; the clearance of such a link is a lower bound beyond
    K_prox), otherwise coal (a sphere of radius r against the geometry) on the points within R_g + K_prox + r of c
    gives it exactly when it is below K_prox (and K_prox, a lower bound, is logged when it is not).
    """

    def __init__(self, gm: pin.GeometryModel, links: list[int], clouds: Sequence[tuple[int, Points]],
                 Kprox: float) -> None:  # fmt: skip
        from scipy.spatial import cKDTree

        warm_cloud_search()
        self.links = links
        self.clouds = clouds
        self.Kprox = Kprox
        self.trees = [cKDTree(obstacle.points) for _, obstacle in clouds]
        #: each cloud clustered for the capsule and sphere links' exact nearest point (:func:`cluster_points`)
        self.clustered = [cluster_points(obstacle.points) for _, obstacle in clouds]
        self.radii = [float(obstacle.radius) for _, obstacle in clouds]
        self.shapes = [gm.geometryObjects[li].geometry for li in links]
        spheres = [_bounding_sphere(shape) for shape in self.shapes]  # in each geometry's frame
        self.centres = np.array([centre for centre, _ in spheres])
        self.bounds = np.array([bound for _, bound in spheres])
        self._ball = [coal.Sphere(r) for r in self.radii]
        self._far = (np.zeros(3), np.zeros(3), np.zeros(3))
        #: per cloud (obstacle index): the last sensed points, their k-d tree and clusters
        self._sensed_last: dict[int, tuple[np.ndarray, Any, tuple[np.ndarray, ...]]] = {}
        #: the capsule and sphere links (their nearest point is found in the clustered cloud): their axis segments'
        #: ends in the geometry's frame and their radii
        self._axial_links = [g for g, shape in enumerate(self.shapes) if isinstance(shape, (coal.Capsule, coal.Sphere))]
        self._other_links = sorted(set(range(len(links))) - set(self._axial_links))
        self._other_bounds = self.bounds[self._other_links]
        half = [float(getattr(self.shapes[g], "halfLength", 0.0)) for g in self._axial_links]
        self._axis_a = [np.array([0.0, 0.0, -h]) for h in half]
        self._axis_b = [np.array([0.0, 0.0, h]) for h in half]
        self._axis_radius = np.array([float(self.shapes[g].radius) for g in self._axial_links])

    def compute(self, geometry_data: pin.GeometryData, poses: dict[int, ObstacleState]
                ) -> tuple[list[float], list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:  # fmt: skip
        """Distances [m] of every (cloud, link) pair, cloud-major, and their (p_link, p_point, n)."""
        placements = [geometry_data.oMg[li] for li in self.links]
        axial, others = self._axial_links, self._other_links
        centres = np.array([placements[g].act(self.centres[g]) for g in others]).reshape(-1, 3)
        # the capsule and sphere links' axis segments a–b, world frame (L, 3)
        ends_a = np.array([placements[g].act(end) for g, end in zip(axial, self._axis_a, strict=True)]).reshape(-1, 3)
        ends_b = np.array([placements[g].act(end) for g, end in zip(axial, self._axis_b, strict=True)]).reshape(-1, 3)
        values: list[float] = []
        points: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for (j, _), tree, r, clustered in zip(self.clouds, self.trees, self.radii, self.clustered, strict=True):
            pose = poses[j]
            if pose.points is not None:  # the points as sensed: their own clusters and tree
                tree, clustered = self._sensed(j, pose.points)
            R, p = pose.rotation, pose.position
            found: dict[int, tuple[float, tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
            if axial:  # exact at any distance, all in one compiled call (the compiled loop's kernel)
                nearest = np.empty((len(axial), 3, 3))
                gaps = segments_cloud_points(ends_a, ends_b, np.ascontiguousarray(R, dtype=float),
                                             np.ascontiguousarray(p, dtype=float), self._axis_radius, float(r),
                                             tuple(clustered), nearest)  # fmt: skip
                for i, (g, value) in enumerate(zip(axial, gaps.tolist(), strict=True)):
                    found[g] = (value, (nearest[i, 0], nearest[i, 1], nearest[i, 2]))
            if others:  # one batched query: the point nearest each other link's centre, in the cloud's frame
                near, _ = tree.query((centres - p) @ R)
                for g, bound in zip(others, (near - self._other_bounds - r).tolist(), strict=True):
                    if bound >= self.Kprox:  # beyond K_prox: the lower bound is logged (it is no critical point)
                        found[g] = (bound, self._far)
                    else:
                        candidates = self._candidates(g, placements[g], tree, pose, r)
                        value, point = self._nearest(g, placements[g], tree.data[candidates] @ R.T + p, r, j)
                        # a point outside the candidates' ball is farther than K_prox: beyond it, K_prox is the bound
                        found[g] = (value, point) if value < self.Kprox else (self.Kprox, self._far)
            for g in range(len(self.links)):
                values.append(found[g][0])
                points.append(found[g][1])
        return values, points

    def _sensed(self, cloud: int, points: np.ndarray) -> tuple[Any, tuple[np.ndarray, ...]]:
        """The k-d tree and the clusters of obstacle ``cloud`` sensed as ``points``, built when a new sample (a new
        array) arrives (~15 ms for 10,000 points) and kept while the same array comes again."""
        from scipy.spatial import cKDTree

        last = self._sensed_last.get(cloud)
        if last is None or last[0] is not points:
            if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0 or not np.all(np.isfinite(points)):
                raise ConfigError("obstacles", f"sensed points must be a finite N×3 array (N ≥ 1), got shape "
                                  f"{points.shape}")  # fmt: skip
            last = self._sensed_last[cloud] = (points, cKDTree(points), cluster_points(points))
        return last[1], last[2]

    def _candidates(self, g: int, placement: pin.SE3, tree: Any, pose: ObstacleState, r: float) -> list[int]:
        """Indices of the points that may be the nearest to link ``g`` (not a capsule or a sphere): those within
        R_g + K_prox + r of its bounding sphere's centre."""
        centre = (placement.act(self.centres[g]) - pose.position) @ pose.rotation
        return list(tree.query_ball_point(centre, self.bounds[g] + self.Kprox + r))

    def _nearest(self, g: int, placement: pin.SE3, world: np.ndarray, r: float,
                 cloud: int) -> tuple[float, tuple[np.ndarray, np.ndarray, np.ndarray]]:  # fmt: skip
        """Link ``g``'s (not a capsule or a sphere) distance to the nearest of the ``world`` points, by coal."""
        best: tuple[float, Any] = (np.inf, None)
        request, result = coal.DistanceRequest(), coal.DistanceResult()
        link = coal.Transform3s(placement.rotation, placement.translation)
        ball = self._ball[[j for j, _ in self.clouds].index(cloud)]
        for p in world:
            result.clear()
            d = coal.distance(self.shapes[g], link, ball, coal.Transform3s(np.eye(3), p), request, result)
            if d < best[0]:
                best = (d, (result.getNearestPoint1().copy(), result.getNearestPoint2().copy(), result.normal.copy()))
        return float(best[0]), best[1]


# skew(p).ravel() = p @ _SKEW: the cross-product matrix of each point in one product
_SKEW = np.zeros((3, 9))
_SKEW[2, 1], _SKEW[1, 2], _SKEW[2, 3], _SKEW[0, 5], _SKEW[1, 6], _SKEW[0, 7] = -1, 1, 1, -1, -1, 1


def point_jacobians(J_world: np.ndarray, points: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """(NumPy reference of the compiled :func:`pinavoid.distance._kernels.point_jacobians` used in the loop.)

    Linear Jacobians of world points fixed to bodies, from the WORLD-convention joint Jacobians.

    A column of ``J_world`` is the spatial velocity (v at the world origin, ω) that a unit velocity of that joint
    gives; the point p moves with ``v + ω × p``. Columns that do not support the point's body are masked out.
    A robot–robot pair's J_F is the difference of two such Jacobians.

    Args:
        J_world: ``data.J``, shape (6, nv).
        points: world positions [m], shape (k, 3).
        masks: which columns move each point's body, shape (k, nv), 0/1.

    Returns:
        Jacobians of shape (k, 3, nv).
    """
    skew = (points @ _SKEW).reshape(-1, 3, 3)  # skew(p) w = p × w
    return (J_world[:3] - skew @ J_world[3:]) * masks[:, None, :]
