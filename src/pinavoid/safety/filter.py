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
``benchmarks/safety_qp.py``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import daqp
import numpy as np

from ..errors import PinavoidError
from .barriers import BarrierRows, barrier_rows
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
    """A solution of the filter's QP ½xᵀPx + fᵀx s.t. lower ≤ C x ≤ upper, C = [I; A] (DAQP's form).

    Attributes:
        x: the primal solution, shape (nx,): q̈ [rad/s²], then the barrier slacks, then the joint slacks.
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

    @property
    def empty(self) -> bool:
        """Whether the filter has no row at all (no efforts, joint bounds or pairs): it then never acts."""
        return not self.effort_rows.size and not self.joint_rows.size and self.distances is None

    def barriers(self, state: RobotState, proximity: Proximity) -> BarrierRows:
        """The barrier rows of the pairs closer than :attr:`range` (``proximity.within_range`` when the distances
        have a safety range, else the strategy's own points)."""
        if self.distances is None:
            return self._no_rows
        wide = proximity.within_range if proximity.within_range is not None else proximity
        if wide.n_points == 0:
            return self._no_rows
        keep = np.flatnonzero(wide.point_distances < self.range)
        if not keep.size:
            return self._no_rows
        pairs = wide.pair_index[keep]
        masks, other_masks, relative = self.distances.pair_masks(pairs)
        k = keep.size
        v_other = np.zeros((k, 3)) if wide.other_velocities is None else wide.other_velocities[keep]
        a_other = np.zeros((k, 3)) if wide.other_accelerations is None else wide.other_accelerations[keep]
        data = state.data
        J = data.J if data.J.ndim == 2 else data.J.reshape(6, -1)
        dJ = data.dJ if data.dJ.ndim == 2 else data.dJ.reshape(6, -1)
        points = (pairs, wide.point_distances[keep], wide.p_robot[keep], wide.p_other[keep], wide.normals[keep],
                  wide.jacobians[keep], v_other, a_other, masks, other_masks, relative)  # fmt: skip
        return barrier_rows(J, dJ, state.dq, points, self.distance, self.gain)

    def filter(self, state: RobotState, tau: np.ndarray, tau_bias: np.ndarray, proximity: Proximity) -> SafetyOutput:
        """The filtered torque for the strategy's ``tau`` [N m] and the controller's bias ``tau_bias`` [N m] (h + g +
        B_v q̇) at the updated ``state``, with the step's ``proximity``."""
        H, nv = state.H, self.nv
        ddq_nom = state.H_inv @ (tau - tau_bias)
        rows = self.barriers(state, proximity)
        lo = hi = None
        if self.joint_rows.size:
            lo, hi = self.bounds.acceleration_bounds(state.q, state.dq)  # type: ignore[union-attr]
        e = self.effort_rows
        feasible = bool(np.all(np.abs(tau[e]) <= self.effort[e]))
        if feasible and lo is not None:
            j = self.joint_rows
            feasible = bool(np.all(ddq_nom[j] >= lo[j]) and np.all(ddq_nom[j] <= hi[j]))  # type: ignore[index]
        if feasible and rows.b.size:
            feasible = bool(np.all(rows.A @ ddq_nom >= rows.b))
        if feasible:
            return SafetyOutput(tau, self._zero, 0, 0.0, 0.0, ddq_nom, rows)
        solution = self.solve(H, tau_bias, ddq_nom, rows, lo, hi)
        ddq = solution.x[:nv]
        k = rows.b.size
        out = H @ ddq + tau_bias
        out[e] = np.clip(out[e], -self.effort[e], self.effort[e])  # the solver's tolerance (1e-6) off the hard rows
        s_b = float(solution.x[nv : nv + k].max(initial=0.0))
        s_j = float(solution.x[nv + k :].max(initial=0.0))
        active = int(np.count_nonzero(solution.multipliers[solution.x.size :]))
        return SafetyOutput(out, out - tau, max(active, 1), s_b if s_b > SLACK_TOLERANCE else 0.0,
                            s_j if s_j > SLACK_TOLERANCE else 0.0, ddq, rows)  # fmt: skip

    def apply(self, state: RobotState, out: ControlOutput, proximity: Proximity) -> SafetyOutput:
        """:meth:`filter` the controller's output ``out`` and write the commanded torque into ``out.tau`` (in place:
        a log row that holds it then holds what was commanded, ``out``'s four terms plus the correction)."""
        result = self.filter(state, out.tau, out.tau_bias, proximity)
        if result.active_rows:
            out.tau[:] = result.tau
            result = result._replace(tau=out.tau)
        return result

    def solve(self, H: np.ndarray, tau_bias: np.ndarray, ddq_nom: np.ndarray, rows: BarrierRows,
              lo: np.ndarray | None, hi: np.ndarray | None) -> QPSolution:  # fmt: skip
        """The QP of the module's notes, by DAQP.

        Raises:
            PinavoidError: DAQP did not find the optimum (it always exists: the problem is feasible and strictly
                convex).
        """
        P, f, A, lower, upper = self.problem(H, tau_bias, ddq_nom, rows, lo, hi)
        x, _, status, info = daqp.solve(P, f, A, upper, lower)
        if status < 1:
            raise PinavoidError(f"safety filter: DAQP did not solve the QP (exit flag {status})")
        return QPSolution(np.asarray(x), np.asarray(info["lam"]), P, f, A, lower, upper, int(status))

    def problem(self, H: np.ndarray, tau_bias: np.ndarray, ddq_nom: np.ndarray, rows: BarrierRows,
                lo: np.ndarray | None, hi: np.ndarray | None) -> tuple[np.ndarray, ...]:  # fmt: skip
        """(P, f, A, lower, upper) of the QP ½xᵀPx + fᵀx s.t. lower ≤ [I; A] x ≤ upper, x = (q̈, s_b, s_j)."""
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
