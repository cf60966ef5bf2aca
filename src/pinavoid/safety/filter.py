"""The safety filter: the torque closest to the strategy's that keeps the limits and the barriers.

Each control period, after Eq. 15 has given the strategy's torque τ_nom (τ_bias = h + g + B_v q̇ the bias the
controller uses, friction included, and q̈_nom = H⁻¹(τ_nom − τ_bias)), the filter solves

    min_{q̈, s_b, s_j}  ½ (q̈ − q̈_nom)ᵀ H (q̈ − q̈_nom) + h̄ (c_b 1ᵀs_b + ½ w_b ‖s_b‖² + c_j 1ᵀs_j + ½ w_j ‖s_j‖²)

    subject to  −τ_max ≤ H q̈ + τ_bias ≤ τ_max                          (effort limits: hard)
                q̈_min − s_j ≤ q̈ ≤ q̈_max + s_j                         (joint bounds, :mod:`.bounds`)
                A q̈ + s_b ≥ b                                          (distance barriers, :mod:`.barriers`)
                s_b ≥ 0, s_j ≥ 0

and commands τ = H q̈ + τ_bias. h̄ = tr(H)/nv puts the slacks' weights on the robot's scale. The linear weights make
the slacks exact penalties: a slack stays at zero (to the last bit: an active-set solver) as long as the hard
problem is feasible and its multiplier is below c_b (c_j), so the barriers relax only when the efforts leave no
choice, and the joint bounds only after them (c_j = 10⁴ c_b). The problem is always feasible (τ = 0 keeps the
efforts; the slacks take the rest), so a conflict is never an error: the step counts as relaxed.

Where q̈_nom already satisfies every row, the filter returns τ_nom itself, bit for bit, and solves nothing. Because
the QP's solution is continuous in its data, the torque does not jump where a row starts or stops binding; a
barrier row starts at d = range, which is continuous too as long as it is then satisfied
(ḋ > −λ(range − d_s)/2: 1.4 m/s at the defaults).

The QP is solved by DAQP (a dual active-set solver for small dense QPs, MIT licence): measured against ProxQP in
``benchmarks/safety_qp.py``. It is solved in two steps, with the same optimum: first without the slacks (nv
variables, the joint bounds as DAQP's box: ~1/6 of the time of the 30 variables of the Panda's with 16 barrier
rows); its solution is the QP's above, slacks at zero, whenever it exists and its multipliers are below the
penalties (the slacks' KKT conditions then hold at zero). Only where that problem is infeasible, or a multiplier is
above its penalty, is the QP with a slack per row solved (the step relaxes). DAQP's own soft rows were measured and
not taken: one quadratic weight (``rho_soft``) for every soft row, so no order between barriers and joint bounds in
one solve, and a binding soft row gives way by ρλ even where the hard problem is feasible (its hierarchy,
``break_points``, orders the levels but gives way likewise and returns the slacks in place of the multipliers).

Everything up to the solver is one compiled call (:mod:`._kernels`: the barrier rows, the joint bounds, q̈_nom and
its test against every row, the QP's assembly into the filter's workspace); the NumPy functions of
:mod:`.barriers`, :mod:`.bounds` and :meth:`SafetyFilter.problem` are its oracles.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import daqp
import numpy as np

from ..errors import PinavoidError
from . import _kernels as kernels
from .barriers import BarrierRows
from .bounds import JointBounds

if TYPE_CHECKING:
    from ..control import ControlOutput
    from ..distance import Distances, Proximity
    from ..state import RobotState

#: exact-penalty weight of a barrier's slack [per m/s², times h̄]
BARRIER_PENALTY = 1.0e6
#: quadratic weight of a barrier's slack [per (m/s²)², times h̄] (keeps the QP strictly convex)
BARRIER_WEIGHT = 1.0e2
#: exact-penalty weight of a joint bound's slack [per rad/s², times h̄]: far above the barriers'
JOINT_PENALTY = 1.0e10
#: quadratic weight of a joint bound's slack [per (rad/s²)², times h̄]
JOINT_WEIGHT = 1.0e6
#: a slack above this counts as relaxed [m/s², rad/s²]
SLACK_TOLERANCE = 1e-9


class SafetyOutput(NamedTuple):
    """What the filter did at one step.

    Attributes:
        tau: the torque commanded [N m], shape (nv,): τ_nom itself where no row is active.
        correction: τ − τ_nom [N m], shape (nv,) (zeros where no row is active).
        active_rows: how many constraint rows bind (0: the strategy's torque passed unchanged).
        barrier_slack: the largest barrier slack [m/s²] (0: every barrier held).
        joint_slack: the largest joint-bound slack [rad/s²] (0: every joint bound held).
        ddq: the joint accelerations the torque gives in the model [rad/s²], shape (nv,).
        barriers: the step's barrier rows (their distances and rates).

    The arrays of ``barriers``, and ``ddq`` where no row is active (q̈_nom), are views of the filter's workspace:
    its next step (or :meth:`SafetyFilter.barriers`) overwrites them (copy them to keep them); the rest is the
    step's own.
    """

    tau: np.ndarray
    correction: np.ndarray
    active_rows: int
    barrier_slack: float
    joint_slack: float
    ddq: np.ndarray
    barriers: BarrierRows

    @property
    def relaxed(self) -> bool:
        """Whether a barrier or a joint bound had to give way (the step is counted as infeasible)."""
        return self.barrier_slack > 0.0 or self.joint_slack > 0.0


class QPSolution(NamedTuple):
    """A solution of the filter's QP ½xᵀPx + fᵀx s.t. lower ≤ C x ≤ upper, C = [I; A] (DAQP's form): the one
    without slacks (x = q̈, the joint bounds its box, A = [H_e; A_b]) where it gives the optimum, else the one with a
    slack per row (:meth:`SafetyFilter.problem`).

    Attributes:
        x: the primal solution, shape (nx,): q̈ [rad/s²], then (with slacks) the barrier slacks, then the joint
            slacks.
        multipliers: λ of every row of C, shape (nx + rows,) (> 0 an upper bound binds, < 0 a lower one):
            P x + f + Cᵀλ = 0 at the optimum.
        P, f, A, lower, upper: the problem.
        status: DAQP's exit flag (1: optimal).
    """

    x: np.ndarray
    multipliers: np.ndarray
    P: np.ndarray
    f: np.ndarray
    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    status: int


class _Workspace:
    """The arrays a step of the filter writes, allocated once (and again, larger, when a step has more points than
    ever before): see :func:`._kernels.prepare`."""

    def __init__(self, nv: int, ne: int, capacity: int) -> None:
        self.capacity = capacity
        #: q̈_min, q̈_max, q̈_nom and the QP's f, shape (4, nv)
        self.vectors = np.zeros((4, nv))
        #: the QP's P (= H, a contiguous copy), shape (nv, nv)
        self.P = np.zeros((nv, nv))
        #: the QP's rows [H_e; A_b], shape (ne + capacity, nv)
        self.A = np.zeros((ne + capacity, nv))
        #: the QP's upper and lower bounds (the box, then the rows), shape (2, nv + ne + capacity)
        self.bounds = np.zeros((2, nv + ne + capacity))
        #: each barrier row's d and ḋ, shape (2, capacity)
        self.rates = np.zeros((2, capacity))
        self.pairs = np.zeros(capacity, dtype=np.int64)
        #: DAQP's row types: every one an inequality
        self.sense = np.zeros(nv + ne + capacity, dtype=np.intc)
        #: the other bodies' velocities or accelerations where a proximity has none, shape (capacity, 3)
        self.still = np.zeros((capacity, 3))
        #: the barrier rows as views of these arrays, by their number (:meth:`SafetyFilter._rows`)
        self.views: dict[int, BarrierRows] = {}


class SafetyFilter:
    """A stage after Eq. 15 that holds the effort limits, the joint bounds and the distance barriers.

    Args:
        nv: number of joints.
        dt: control period [s] (the torque is held over it).
        distance: safety distance d_s [m].
        gain: barrier rate λ [1/s].
        range: pairs closer than this [m] get a barrier row.
        bounds: the joints' viable acceleration bounds (None: no joint rows).
        effort: effort limits τ_max [N m], shape (nv,) (None: no effort rows; inf or ≤ 0 for a joint: none).
        distances: the scene's pairs (their joints' masks for J̇_F q̇); None: no barrier rows.

    Raises:
        PinavoidError: parameters out of range.
    """

    def __init__(self, nv: int, *, dt: float, distance: float = 0.01, gain: float = 20.0, range: float = 0.15,
                 bounds: JointBounds | None = None, effort: np.ndarray | None = None,
                 distances: Distances | None = None) -> None:  # fmt: skip
        if not (dt > 0.0 and math.isfinite(dt)):
            raise PinavoidError(f"safety filter: dt must be > 0 [s], got {dt!r}")
        if not (gain > 0.0 and math.isfinite(gain)) or not (distance >= 0.0) or not (range > distance):
            raise PinavoidError(f"safety filter: needs gain > 0 [1/s], distance >= 0 [m] and range > distance, got "
                                f"gain {gain!r}, distance {distance!r}, range {range!r}")  # fmt: skip
        self.nv = int(nv)
        self.dt = float(dt)
        self.distance = float(distance)
        self.gain = float(gain)
        self.range = float(range)
        self.bounds = bounds
        self.distances = distances
        if effort is not None:
            effort = np.asarray(effort, dtype=float)
            rows = np.isfinite(effort) & (effort > 0.0)
            self.effort_rows = np.flatnonzero(rows)
            self.effort = effort
        else:
            self.effort_rows = np.zeros(0, dtype=np.int64)
            self.effort = np.full(nv, np.inf)
        self.joint_rows = np.zeros(0, dtype=np.int64) if bounds is None else np.flatnonzero(bounds.active)
        self._no_rows = BarrierRows(np.zeros((0, nv)), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, np.int64))
        self._zero = np.zeros(nv)
        # the kernels' tables: each joint's limits (._kernels LOWER … EFFORT) and the parameters (RANGE … DT)
        free = np.full(nv, np.inf)
        self._limits = np.ascontiguousarray(np.vstack((
            -free if bounds is None else bounds.lower, free if bounds is None else bounds.upper,
            free if bounds is None else bounds.velocity, np.ones(nv) if bounds is None else bounds.braking,
            self.effort)), dtype=float)  # fmt: skip
        self._params = np.array([self.range, self.distance, self.gain, self.dt])
        self._weights = np.array([BARRIER_WEIGHT, BARRIER_PENALTY, JOINT_WEIGHT, JOINT_PENALTY])
        self._tables: tuple[object, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._jacobians: tuple[object, np.ndarray, np.ndarray] | None = None
        pairs = 0 if distances is None else distances.n_pairs  # room for a point of each (a point cloud's grow it)
        self._workspace = _Workspace(self.nv, self.effort_rows.size, max(1, pairs))
        none = np.zeros((0, 3))  # no points within the range: (d, p_robot, p_other, n, J_F, v_o, a_o, pairs)
        self._no_points = (np.zeros(0), none, none, none, np.zeros((0, 3, self.nv)), none, none,
                           np.zeros(0, dtype=np.int64))  # fmt: skip
        kernels.warm()  # loaded (or compiled) now, not in a timed loop

    def __copy__(self) -> SafetyFilter:
        """A shallow copy with its own workspace and pair tables (``AvoidanceController`` gives a copy its own
        distances)."""
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new._workspace = _Workspace(self.nv, self.effort_rows.size, self._workspace.capacity)
        new._tables = new._jacobians = None
        return new

    @property
    def empty(self) -> bool:
        """Whether the filter has no row at all (no efforts, joint bounds or pairs): it then never acts."""
        return not self.effort_rows.size and not self.joint_rows.size and self.distances is None

    def _pair_tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every pair's joint masks (first body, second body) and whether it is robot–robot, for the kernels (read
        once from :attr:`distances`, again if it is replaced)."""
        tables = self._tables
        if tables is None or tables[0] is not self.distances:
            distances = self.distances
            n = 0 if distances is None else distances.n_pairs
            if distances is None or n == 0:
                masks, others, relative = np.zeros((0, self.nv)), np.zeros((0, self.nv)), np.zeros(0, dtype=np.bool_)
            else:
                masks, others, relative = distances.pair_masks(np.arange(n))
            tables = (distances, np.ascontiguousarray(masks, dtype=float), np.ascontiguousarray(others, dtype=float),
                      np.ascontiguousarray(relative, dtype=np.bool_))  # fmt: skip
            self._tables = tables
        return tables[1], tables[2], tables[3]  # type: ignore[return-value]

    def _prepare(self, state: RobotState, tau: np.ndarray, tau_bias: np.ndarray,
                 proximity: Proximity | None) -> tuple[int, bool]:  # fmt: skip
        """:func:`._kernels.prepare` for this step: (its barrier rows, whether τ keeps every row)."""
        ws = self._workspace
        wide = None
        if self.distances is not None and proximity is not None:
            wide = proximity.within_range if proximity.within_range is not None else proximity
        points: tuple = self._no_points
        if wide is not None and wide.pair_index.size:
            n = wide.pair_index.size
            if n > ws.capacity:
                ws = self._workspace = _Workspace(self.nv, self.effort_rows.size, max(n, 2 * ws.capacity))
            still = ws.still[:n]  # (where a proximity has no velocities or accelerations of the other bodies)
            v_other = still if wide.other_velocities is None else wide.other_velocities
            a_other = still if wide.other_accelerations is None else wide.other_accelerations
            points = (wide.point_distances, wide.p_robot, wide.p_other, wide.normals, wide.jacobians, v_other,
                      a_other, wide.pair_index)  # fmt: skip
        data = state.data
        jacobians6 = self._jacobians
        if jacobians6 is None or jacobians6[0] is not data:
            # eigenpy's data.J and data.dJ share the memory of data's own (fixed) arrays, and each read of them makes
            # an array (~2 µs): read once for each data, they follow its updates
            J, dJ = data.J, data.dJ
            if J.ndim != 2:  # eigenpy gives a 1-joint robot's as (6,)
                J, dJ = J.reshape(6, -1), dJ.reshape(6, -1)
            jacobians6 = self._jacobians = (data, J, dJ)
        _, J, dJ = jacobians6
        return self._prepare_points((J, dJ, state.q, state.dq, state.H, state.H_inv), tau, tau_bias, points)

    def _prepare_points(self, terms: tuple, tau: np.ndarray, tau_bias: np.ndarray, points: tuple) -> tuple[int, bool]:
        """:func:`._kernels.prepare` of the state's ``terms`` (J, J̇ (6, nv), q, q̇, H, H⁻¹) and the ``points``
        within the range (d, p_robot, p_other, n, J_F, v_o, a_o, their pairs)."""
        ws = self._workspace
        masks, others, relative = self._pair_tables()
        J, dJ, q, dq, H, H_inv = terms
        d, p_robot, p_other, normals, jacobians, v_other, a_other, index = points
        return kernels.prepare(J, dJ, q, dq, H, H_inv, tau, tau_bias, d, p_robot, p_other, normals, jacobians,
                               v_other, a_other, index, masks, others, relative, self._limits, self.effort_rows,
                               self.joint_rows, self._params, ws.vectors, ws.P, ws.A, ws.bounds, ws.rates,
                               ws.pairs)  # fmt: skip

    def _rows(self, k: int) -> BarrierRows:
        """The workspace's k barrier rows (views, made once for each k: the kernels write into the same arrays)."""
        ws = self._workspace
        rows = ws.views.get(k)
        if rows is None:
            ne, nv = self.effort_rows.size, self.nv
            rows = ws.views[k] = BarrierRows(ws.A[ne : ne + k], ws.bounds[1, nv + ne : nv + ne + k], ws.rates[0, :k],
                                             ws.rates[1, :k], ws.pairs[:k])  # fmt: skip
        return rows

    def barriers(self, state: RobotState, proximity: Proximity) -> BarrierRows:
        """The barrier rows of the pairs closer than :attr:`range` (``proximity.within_range`` when the distances
        have a safety range, else the strategy's own points); arrays of their own."""
        if self.distances is None:
            return self._no_rows
        zero = np.zeros(self.nv)
        k, _ = self._prepare(state, zero, zero, proximity)
        rows = self._rows(k)
        return BarrierRows(*(a.copy() for a in rows))

    def filter(self, state: RobotState, tau: np.ndarray, tau_bias: np.ndarray, proximity: Proximity) -> SafetyOutput:
        """The filtered torque for the strategy's ``tau`` [N m] and the controller's bias ``tau_bias`` [N m] (h + g +
        B_v q̇) at the updated ``state``, with the step's ``proximity``."""
        return self._solved(self._prepare(state, tau, tau_bias, proximity), state.H, tau, tau_bias)

    def filter_points(self, terms: tuple, tau: np.ndarray, tau_bias: np.ndarray, points: tuple) -> SafetyOutput:
        """:meth:`filter` from arrays (a compiled control step's, :meth:`pinavoid.control.compiled.CompiledStep.
        range_points`): the state's ``terms`` (J, J̇ (6, nv; Fortran order, as Pinocchio's), q, q̇, H, H⁻¹) and
        the points of the pairs within the range (d, p_robot, p_other, n, J_F, v_o, a_o, their pair indices)."""
        if self.distances is None:  # (no barrier rows)
            points = self._no_points
        k = points[0].shape[0]
        if k > self._workspace.capacity:
            self._workspace = _Workspace(self.nv, self.effort_rows.size, max(k, 2 * self._workspace.capacity))
        return self._solved(self._prepare_points(terms, tau, tau_bias, points), terms[4], tau, tau_bias)

    def compiled_args(self, capacity: int) -> tuple[tuple, tuple] | None:
        """The filter's tables (each pair's joint masks, the other body's, whether it is robot–robot, the joints'
        limits, the effort rows, the joint rows, the parameters) and workspace (vectors, P, A, bounds, rates, pairs)
        as a compiled controller step takes them (:func:`pinavoid.control.step.control_filtered`), the workspace
        holding at least ``capacity`` points; None without barrier rows (no distances)."""
        if self.distances is None:
            return None
        if capacity > self._workspace.capacity:
            self._workspace = _Workspace(self.nv, self.effort_rows.size, max(capacity, 2 * self._workspace.capacity))
        ws = self._workspace
        masks, others, relative = self._pair_tables()
        return ((masks, others, relative, self._limits, self.effort_rows, self.joint_rows, self._params),
                (ws.vectors, ws.P, ws.A, ws.bounds, ws.rates, ws.pairs))  # fmt: skip

    def filter_prepared(self, H: np.ndarray, tau: np.ndarray, tau_bias: np.ndarray,
                        prepared: tuple[int, bool]) -> SafetyOutput:  # fmt: skip
        """:meth:`filter_points` after a compiled step prepared the workspace (:meth:`compiled_args`): ``prepared``
        its (barrier rows, whether ``tau`` keeps every row), ``H`` the state's inertia."""
        return self._solved(prepared, H, tau, tau_bias)

    def _solved(self, prepared: tuple[int, bool], H: np.ndarray, tau: np.ndarray,
                tau_bias: np.ndarray) -> SafetyOutput:  # fmt: skip
        """The step's output from its :meth:`_prepare`: the strategy's ``tau`` where it keeps every row, else the
        QP's."""
        k, feasible = prepared
        ws = self._workspace
        rows = self._rows(k)
        if feasible:
            return SafetyOutput(tau, self._zero, 0, 0.0, 0.0, ws.vectors[kernels.DDQ_NOM], rows)
        x, lam, first, slacks = self._solve_workspace(H, tau_bias, k, rows)
        out, correction = np.empty(self.nv), np.empty(self.nv)
        active, s_b, s_j = kernels.finish(H, tau_bias, tau, x, lam, first, slacks, self.effort, self.effort_rows, out,
                                          correction)  # fmt: skip
        return SafetyOutput(out, correction, max(active, 1), s_b if s_b > SLACK_TOLERANCE else 0.0,
                            s_j if s_j > SLACK_TOLERANCE else 0.0, x[: self.nv], rows)  # fmt: skip

    def apply(self, state: RobotState, out: ControlOutput, proximity: Proximity) -> SafetyOutput:
        """:meth:`filter` the controller's output ``out`` and write the commanded torque into ``out.tau`` (in place:
        a log row that holds it then holds what was commanded, ``out``'s four terms plus the correction)."""
        result = self.filter(state, out.tau, out.tau_bias, proximity)
        if result.active_rows:
            out.tau[:] = result.tau
            result = SafetyOutput(out.tau, *result[1:])
        return result

    def _solve_workspace(self, H: np.ndarray, tau_bias: np.ndarray, k: int, rows: BarrierRows,
                         keep: list | None = None) -> tuple[np.ndarray, np.ndarray, int, int]:  # fmt: skip
        """The QP of the workspace (:func:`._kernels.prepare` assembled it without slacks): that one, where it gives
        the optimum, else the one with a slack per row. Returns (x, the multipliers, the first one of a general row
        or of a box that is a joint bound, the barrier slacks in x); ``keep`` (a list) receives (P, f, A, lower,
        upper, status) of the problem solved.

        Raises:
            PinavoidError: DAQP did not find the optimum of the problem with slacks (it always exists: the problem
                is feasible and strictly convex).
        """
        ws, nv, ne = self._workspace, self.nv, self.effort_rows.size
        m = nv + ne + k
        upper, lower, A = ws.bounds[0, :m], ws.bounds[1, :m], ws.A[: ne + k]
        f = ws.vectors[kernels.F]
        x, _, status, info = daqp.solve(ws.P, f, A, upper, lower, ws.sense[:m])
        lam = info["lam"]
        if status == 1 and kernels.exact(H, lam, ne, self._weights):
            if keep is not None:
                keep.extend((ws.P.copy(), f.copy(), A.copy(), lower.copy(), upper.copy(), int(status)))
            return x, lam, 0, 0
        vectors = ws.vectors
        joints = self.joint_rows
        P, f, A, lower, upper = kernels.penalty_problem(H, tau_bias, vectors[kernels.DDQ_NOM], rows.A, rows.b,
                                                        vectors[kernels.LO], vectors[kernels.HI], self.effort,
                                                        self.effort_rows, joints, self._weights)  # fmt: skip
        x, _, status, info = daqp.solve(P, f, A, upper, lower)
        if status < 1:
            raise PinavoidError(f"safety filter: DAQP did not solve the QP (exit flag {status})")
        if keep is not None:
            keep.extend((P, f, A, lower, upper, int(status)))
        return x, info["lam"], f.size, k

    def solve(self, H: np.ndarray, tau_bias: np.ndarray, ddq_nom: np.ndarray, rows: BarrierRows,
              lo: np.ndarray | None, hi: np.ndarray | None) -> QPSolution:  # fmt: skip
        """The QP of the module's notes, by DAQP: without slacks where that gives its optimum, else with a slack per
        row (:meth:`problem`).

        Raises:
            PinavoidError: DAQP did not find the optimum (it always exists: the problem is feasible and strictly
                convex).
        """
        nv, ne, k = self.nv, self.effort_rows.size, rows.b.size
        ws = self._workspace
        if k > ws.capacity:
            ws = self._workspace = _Workspace(nv, ne, max(k, 2 * ws.capacity))
        ws.vectors[kernels.LO] = -np.inf if lo is None or not self.joint_rows.size else lo
        ws.vectors[kernels.HI] = np.inf if hi is None or not self.joint_rows.size else hi
        ws.vectors[kernels.DDQ_NOM] = ddq_nom
        ws.A[ne : ne + k] = rows.A
        ws.bounds[1, nv + ne : nv + ne + k] = rows.b
        H = np.ascontiguousarray(H, dtype=float)
        tau_bias = np.ascontiguousarray(tau_bias, dtype=float)
        kernels.hard_problem_into(H, tau_bias, self.effort, self.effort_rows, k, ws.vectors, ws.P, ws.A, ws.bounds)
        keep: list = []
        x, lam, _, _ = self._solve_workspace(H, tau_bias, k, self._rows(k), keep)
        P, f, A, lower, upper, status = keep
        return QPSolution(np.asarray(x), np.asarray(lam), P, f, A, lower, upper, status)

    def problem(self, H: np.ndarray, tau_bias: np.ndarray, ddq_nom: np.ndarray, rows: BarrierRows,
                lo: np.ndarray | None, hi: np.ndarray | None) -> tuple[np.ndarray, ...]:  # fmt: skip
        """(P, f, A, lower, upper) of the QP with a slack per row, ½xᵀPx + fᵀx s.t. lower ≤ [I; A] x ≤ upper, x =
        (q̈, s_b, s_j) (NumPy: the oracle of :func:`._kernels.penalty_problem`, which the filter uses)."""
        nv, k = self.nv, rows.b.size
        joints = self.joint_rows if lo is not None else np.zeros(0, dtype=np.int64)
        m = joints.size
        nx = nv + k + m
        scale = float(np.trace(H)) / nv
        P = np.zeros((nx, nx))
        P[:nv, :nv] = H
        f = np.zeros(nx)
        f[:nv] = -(H @ ddq_nom)
        idx = np.arange(nv, nv + k)
        P[idx, idx] = BARRIER_WEIGHT * scale
        f[nv : nv + k] = BARRIER_PENALTY * scale
        idx = np.arange(nv + k, nx)
        P[idx, idx] = JOINT_WEIGHT * scale
        f[nv + k :] = JOINT_PENALTY * scale
        e = self.effort_rows
        n_rows = e.size + 2 * m + k
        A = np.zeros((n_rows, nx))
        lower = np.full(nx + n_rows, -np.inf)
        upper = np.full(nx + n_rows, np.inf)
        lower[nv:nx] = 0.0  # the slacks
        r = nx  # the first general row in lower/upper
        A[: e.size, :nv] = H[e]
        lower[r : r + e.size] = -self.effort[e] - tau_bias[e]
        upper[r : r + e.size] = self.effort[e] - tau_bias[e]
        row = e.size
        for i, j in enumerate(joints.tolist()):  # q̈_j + s ≥ lo_j and q̈_j − s ≤ hi_j
            A[row, j], A[row, nv + k + i] = 1.0, 1.0
            lower[nx + row] = lo[j]  # type: ignore[index]
            A[row + 1, j], A[row + 1, nv + k + i] = 1.0, -1.0
            upper[nx + row + 1] = hi[j]  # type: ignore[index]
            row += 2
        A[row : row + k, :nv] = rows.A
        A[row : row + k, nv : nv + k] = np.eye(k)
        lower[nx + row : nx + row + k] = rows.b
        return P, f, A, lower, upper
