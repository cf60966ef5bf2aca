"""The compiled controller step: Eq. 12's task, the controller's terms from a *term table*, and Eq. 15, in one
compiled call (:func:`controller_step`), the same arithmetic as :meth:`PriorityController.compute` through the same
kernels.

**The term table.** Each built-in term packs its own parameters (:meth:`pinavoid.terms.Term.pack`, a
:class:`~pinavoid.terms.PackedTerm`: a code, ints, reals, per-joint vectors) into one row of four arrays
(:func:`term_table`): ``codes`` (T,), ``ints`` (T, 8), ``reals`` (T, 8) and ``vectors`` (T, 8, nv), the null-space
terms first, then the torque terms, each in the controller's order; a fifth entry, ``memories``, holds the memory
of each term that remembers over time (the tactile skin's touches, :data:`pinavoid.terms.MEMORIES` of them at most:
the very arrays the terms own, updated in place, so the memory is carried across the compiled loop's blocks and the
steps of :class:`~pinavoid.control.AvoidanceController`), the row's index into it in the last column of ``ints``.
:func:`null_space_term` and :func:`torque_term` dispatch a row on its code to its kernel
(:data:`pinavoid.terms.MANIPULABILITY` …), so a new built-in term is its kernel, its ``pack`` and one line of
dispatch. A term without ``pack`` (a user's own) makes the table None: the controller then runs term by term in
Python (the per-step loop), and ``loop_reason`` says so.

:func:`frame_jacobians` gives the task frame's placement, LOCAL_WORLD_ALIGNED Jacobian and its rate from the
kinematics of ``dynamics._kernels._state_terms`` (Pinocchio's to 1e-12, tests/test_fused.py).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit

from .._jit import warms_up
from ..distance import _pairs
from ..distance._pairs import JOINT, critical_points, place_all
from ..dynamics._kernels import _state_terms
from ..limits._kernels import joint_limit_torques
from ..safety._kernels import prepare, range_points
from ..strategies._kernels import (
    force_damping,
    force_torques,
    tactile_memory,
    tactile_null_velocities,
    velocity_null_velocities,
)
from ..tasks._kernels import (
    joint_range_rates,
    log3,
    manipulability_measure,
    manipulability_terms,
    posture_rates,
    task_acceleration,
)
from ..terms import (
    FORCES,
    JOINT_LIMITS,
    JOINT_RANGE,
    LAST_T,
    MANIPULABILITY,
    MEMORIES,
    MEMORY_WIDTH,
    NEXT_T,
    POSTURE,
    TABLE_WIDTH,
    TACTILE,
    VELOCITY,
    PackedTerm,
    Term,
)
from ._kernels import priority_torques

if TYPE_CHECKING:
    from .controller import PriorityController

#: the null-space terms' codes (the others are torque terms)
NULL_SPACE = (MANIPULABILITY, POSTURE, JOINT_RANGE, VELOCITY, TACTILE)
#: controller_step's statuses: done; JH⁻¹Jᵀ singular (no joint moves the task frame); done with the task-space
#: inertia damped (the controller's DAMPED)
SINGULAR, DONE, DAMPED = 0, 1, 2
#: the statuses of a row (:func:`control_row`, :func:`control_once`) and of the compiled loop's steps: done; the
#: kinetic energy above its bound; no joint moves the task frame; a non-finite torque; a non-finite state after the
#: plant's step; more critical points than the log's columns; pairs for coal (``need``): the step stopped after its
#: kinematics, to be resumed once their results are in
OK, ENERGY, SINGULAR_TASK, TORQUE, STATE, WIDEN, COAL_PAIRS = 0, 1, 2, 3, 4, _pairs.WIDEN, _pairs.COAL_PAIRS
#: :func:`control_filtered`'s status when the step is done but the filter's points need coal's pairs (listed as
#: :func:`pinavoid.safety._kernels.range_points` lists them): the caller computes them and filters in Python
RANGE_COAL = 100
#: the per-step scalars of the log, one row of a (steps, 11) block each step (the simulator's arrays of these names
#: are its columns), and their columns
SCALARS = ("clearance", "self_clearance", "n_critical", "n_self_critical", "manipulability", "max_force",
           "max_avoid_speed", "min_singular_value", "task_damped", "kinetic_energy", "sensed_clearance")  # fmt: skip
(CLEARANCE, SELF_CLEARANCE, N_CRITICAL, N_SELF_CRITICAL, MANIPULABILITY_COLUMN, MAX_FORCE, MAX_AVOID_SPEED,
 MIN_SINGULAR, TASK_DAMPED, KINETIC_ENERGY, SENSED_CLEARANCE) = range(len(SCALARS))  # fmt: skip


class TermTable(NamedTuple):
    """The controller's terms as the compiled step reads them (see the module's notes).

    Attributes:
        codes: each term's kernel, shape (T,).
        ints, reals: its integer and scalar parameters, shape (T, 8); ``ints[:, -1]``: the row's index in
            ``memories``.
        vectors: its per-joint parameters, shape (T, 8, nv).
        names: each row's log, ``phi_dot_<name>`` or ``tau_o_<name>``.
        terms: the term objects, in the table's order.
        memories: the memories of the terms that remember over time (:attr:`pinavoid.terms.PackedTerm.memory`, the
            terms' own arrays), :data:`pinavoid.terms.MEMORIES` entries (an unused one: an empty memory).
        written: what each row holds now beside its vectors: (code, ints, reals, how many vectors), as packed (what
            :meth:`read` compares a term's new pack with).
    """

    codes: np.ndarray
    ints: np.ndarray
    reals: np.ndarray
    vectors: np.ndarray
    names: tuple[str, ...]
    terms: tuple[Term, ...]
    memories: list[np.ndarray]
    written: list[tuple]

    def arrays(self) -> tuple:
        """(codes, ints, reals, vectors, memories): what the kernels take."""
        return self.codes, self.ints, self.reals, self.vectors, tuple(self.memories)

    def read(self) -> None:
        """Pack the terms again, in place: a step uses their parameters as they are now (a user who retunes a gain
        between two steps of :class:`~pinavoid.control.AvoidanceController`); a memory stays as it is (the terms'
        own arrays: reading the table again keeps what they remember). A row whose code, ints and reals are as
        written gets only its vectors again (a step of one's own 1 kHz loop reads every term: a whole row costs
        ~10 µs)."""
        for t, term in enumerate(self.terms):
            row = term.pack()
            assert row is not None  # (a table holds packable terms only)
            if (row.code, row.ints, row.reals, len(row.vectors)) != self.written[t]:
                _fill(self, t, row)
                continue
            for i, vector in enumerate(row.vectors):
                self.vectors[t, i] = vector
            if row.memory is not None:
                self.memories[int(self.ints[t, TABLE_WIDTH - 1])] = row.memory


def _defines(cls: type, name: str) -> type | None:
    """The class of ``cls``'s MRO that defines ``name``."""
    return next((c for c in cls.__mro__ if name in vars(c)), None)


def packable(term: Term) -> bool:
    """Whether ``term`` has a kernel: it packs itself, and neither a subclass nor the instance replaced its
    ``compute`` after the class that packs it."""
    cls = type(term)
    return ("compute" not in vars(term) and "pack" not in vars(term) and _defines(cls, "pack") is not Term
            and _defines(cls, "compute") is _defines(cls, "pack"))  # fmt: skip


def term_table(controller: PriorityController) -> TermTable | None:
    """The controller's term table, or None when a term has no kernel (:func:`packable`), or the manipulability
    criterion is another frame's or other rows' than the task's (the table computes it from the task's Jacobian)."""
    task, nv = controller.task, controller.task.model.nv
    terms = (*controller.null_terms, *controller.torque_terms)
    packed = []
    for i, term in enumerate(terms):
        row = term.pack() if packable(term) else None
        if row is None or (row.code in NULL_SPACE) != (i < len(controller.null_terms)):
            return None
        if row.memory is not None and not (row.memory.dtype == np.float64 and row.memory.ndim == 2
                                           and row.memory.shape[1] == MEMORY_WIDTH
                                           and row.memory.flags.c_contiguous):  # fmt: skip
            return None
        rows = getattr(term, "rows", None)
        if row.code == MANIPULABILITY and (getattr(term, "frame_id", None) != task.frame_id or rows is None
                                           or not np.array_equal(rows, task.rows)):  # fmt: skip
            return None
        packed.append(row)
    if sum(row.memory is not None for row in packed) > MEMORIES:
        return None
    T = len(terms)
    table = TermTable(np.zeros(T, dtype=np.int64), np.zeros((T, TABLE_WIDTH), dtype=np.int64),
                      np.zeros((T, TABLE_WIDTH)), np.zeros((T, TABLE_WIDTH, nv)),
                      tuple(f"{'phi_dot' if i < len(controller.null_terms) else 'tau_o'}_{term.name}"
                            for i, term in enumerate(terms)), terms,
                      [np.zeros((1, MEMORY_WIDTH)) for _ in range(MEMORIES)], [()] * T)  # fmt: skip
    memories = [t for t, row in enumerate(packed) if row.memory is not None]
    table.ints[memories, TABLE_WIDTH - 1] = np.arange(len(memories))
    for t, row in enumerate(packed):
        _fill(table, t, row)
    return table


def _fill(table: TermTable, t: int, row: PackedTerm) -> None:
    """Row ``t`` of the table from a packed term; its memory (the term's own array) goes to its entry of
    ``memories``, the index :func:`term_table` wrote in the row's last int."""
    code, ints, reals, vectors = row.code, row.ints, row.reals, row.vectors
    index = int(table.ints[t, TABLE_WIDTH - 1])
    table.codes[t] = code
    table.ints[t], table.reals[t], table.vectors[t] = 0, 0.0, 0.0
    table.ints[t, : len(ints)] = ints
    table.ints[t, TABLE_WIDTH - 1] = index
    table.reals[t, : len(reals)] = reals
    for i, vector in enumerate(vectors):
        table.vectors[t, i] = vector
    if row.memory is not None:
        table.memories[index] = row.memory
    table.written[t] = (code, ints, reals, len(vectors))


@njit(cache=True, error_model="numpy")
def frame_jacobians(P: np.ndarray, joint: int, frame: np.ndarray, op: np.ndarray, oR: np.ndarray, S: np.ndarray,
                    v: np.ndarray, Sd: np.ndarray, x: np.ndarray, R: np.ndarray, J6: np.ndarray,
                    dJ6: np.ndarray) -> None:  # fmt: skip
    """The world placement (``x``, ``R``) of a frame fixed to ``joint`` at ``frame`` (4, 3: its rotation, then its
    translation in the joint frame), its LOCAL_WORLD_ALIGNED Jacobian J6 (6, n) and J̇6 (Pinocchio's
    ``getFrameJacobian`` and ``getFrameJacobianTimeVariation``): columns S_v + S_ω × x and Ṡ_v + Ṡ_ω × x + S_ω × ẋ of
    the joints supporting it."""
    for a in range(3):
        x[a] = (
            op[joint, a] + oR[joint, a, 0] * frame[3, 0] + oR[joint, a, 1] * frame[3, 1] + oR[joint, a, 2] * frame[3, 2]
        )
        for b in range(3):
            R[a, b] = oR[joint, a, 0] * frame[0, b] + oR[joint, a, 1] * frame[1, b] + oR[joint, a, 2] * frame[2, b]
    px, py, pz = x[0], x[1], x[2]
    w0, w1, w2 = v[joint, 3], v[joint, 4], v[joint, 5]
    vx = v[joint, 0] + w1 * pz - w2 * py  # ẋ = v + ω × x
    vy = v[joint, 1] + w2 * px - w0 * pz
    vz = v[joint, 2] + w0 * py - w1 * px
    for r in range(6):
        for c in range(J6.shape[1]):
            J6[r, c] = 0.0
            dJ6[r, c] = 0.0
    i = joint
    while i > 0:
        c = i - 1
        o0, o1, o2 = S[i, 3], S[i, 4], S[i, 5]
        J6[0, c] = S[i, 0] + o1 * pz - o2 * py
        J6[1, c] = S[i, 1] + o2 * px - o0 * pz
        J6[2, c] = S[i, 2] + o0 * py - o1 * px
        d0, d1, d2 = Sd[i, 3], Sd[i, 4], Sd[i, 5]
        dJ6[0, c] = Sd[i, 0] + d1 * pz - d2 * py + o1 * vz - o2 * vy
        dJ6[1, c] = Sd[i, 1] + d2 * px - d0 * pz + o2 * vx - o0 * vz
        dJ6[2, c] = Sd[i, 2] + d0 * py - d1 * px + o0 * vy - o1 * vx
        for a in range(3):
            J6[3 + a, c] = S[i, 3 + a]
            dJ6[3 + a, c] = Sd[i, 3 + a]
        i = P[i, 0]


@njit(cache=True, error_model="numpy")
def _span(ints: np.ndarray, t: int, n_obs: int, k: int) -> tuple[int, int]:
    """The critical points (a range) of row ``t``'s pair kind: robot–obstacle ones first, then robot–robot."""
    return (0, n_obs) if ints[t, 0] == 0 else (n_obs, k)


@njit(cache=True, error_model="numpy")
def tactile_row(table: tuple, t: int, kinematics: tuple, points: tuple, value: np.ndarray) -> tuple[bool, float]:
    """Row ``t``'s tactile φ̇ into ``value`` (:func:`pinavoid.strategies._kernels.tactile_null_velocities`, its
    memory updated in place) at the time the caller wrote in its memory's header (:data:`pinavoid.terms.NEXT_T`),
    else one control period (``reals[t, 6]``) after its last step (0 after a reset): its kind's critical points with
    their pairs, nearest points and links, and the joints' placements, WORLD Jacobians and support masks from the
    kinematics. Returns (whether J W Jᵀ was invertible, max ‖ẋ_o‖)."""
    ints, reals, memories = table[1], table[2], table[4]
    q, before, J, H_inv, xe_dot = kinematics[0], kinematics[5], kinematics[6], kinematics[7], kinematics[8]
    oR, op, S = kinematics[9], kinematics[10], kinematics[11]
    k, n_obs, distances, normals = points[0], points[1], points[2], points[3]
    critical, nearest, G, pairs, relative = points[7]
    lo, hi = _span(ints, t, n_obs, k)
    memory = memories[ints[t, TABLE_WIDTH - 1]]
    last, now = memory[0, LAST_T], memory[0, NEXT_T]  # (NaN: none since the reset; not told)
    if now != now:
        now = last + reals[t, 6] if last == last else 0.0
    n, m = q.shape[0], hi - lo
    p_robot, p_other, joints = np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 2), dtype=np.int64)
    for c in range(m):
        i = critical[lo + c]
        joints[c, 0] = int(G[pairs[i, 0], JOINT])
        joints[c, 1] = int(G[pairs[i, 1], JOINT]) if relative[i] else -1
        for r in range(3):
            p_robot[c, r] = nearest[i, 0, r]
            p_other[c, r] = nearest[i, 1, r]
    J_world, support = np.empty((6, n)), np.zeros((n + 1, n))
    for c in range(n):
        for r in range(6):
            J_world[r, c] = S[c + 1, r]
        for a in range(n):
            support[c + 1, a] = 1.0 if before[a, c] else 0.0  # (joint c + 1 is moved by velocity a)
    law = (reals[t, 0], reals[t, 1], reals[t, 2], reals[t, 3], reals[t, 4], reals[t, 5], ints[t, 1] != 0)
    kind = (distances[lo:hi], normals[lo:hi], critical[lo:hi], p_robot, p_other, joints)
    return tactile_null_velocities(now, law, memory, kind, (oR, op, J_world, support), J, H_inv, xe_dot, value)


@njit(cache=True, error_model="numpy")
def null_space_term(table: tuple, t: int, kinematics: tuple, points: tuple, value: np.ndarray,
                    rate: np.ndarray) -> tuple[bool, float, float, float]:  # fmt: skip
    """Row ``t``'s φ̇ and φ̈ [rad/s, rad/s²] into ``value`` and ``rate``; returns (whether J W Jᵀ was invertible, the
    criterion's manipulability (NaN: not this term's), max ‖ẋ_o‖ [m/s], σ_min (NaN: none)).

    ``kinematics``: (q, q̇, J6, J̇6 of the task frame, the task's rows, each joint's ancestry, the task's J, H⁻¹,
    ẋ_d, the joints' oR, op, S); ``points``: (their count k, the robot–obstacle ones among them, d, n, J_F, K_prox,
    v₂, (their pairs (k,), every pair's nearest points and normal, the geometry table G, the pairs' geometries,
    whether each is robot–robot))."""
    codes, ints, reals, vectors = table[0], table[1], table[2], table[3]
    q, dq, J6, dJ6, rows, before, J, H_inv, xe_dot = kinematics[:9]
    k, n_obs, distances, normals, jacobians, kprox, others = points[:7]
    code = codes[t]
    manipulability, speed, sigma = np.nan, 0.0, np.nan
    if code == MANIPULABILITY:
        Km = reals[t, 0]
        pm, grad, grad_rate = manipulability_terms(J6, dJ6, rows, before, dq, Km, reals[t, 1])
        manipulability = pm / Km if Km > 0.0 else 0.0
        value[:] = grad
        rate[:] = grad_rate
    elif code == POSTURE:
        posture_rates(q, dq, vectors[t, 1], vectors[t, 0], value, rate)
    elif code == JOINT_RANGE:
        joint_range_rates(q, dq, vectors[t, 0], vectors[t, 1], reals[t, 0], value, rate)
    elif code == VELOCITY:
        lo, hi = _span(ints, t, n_obs, k)
        v2 = others[lo:hi] if ints[t, 3] else np.zeros((hi - lo, 3))
        ok, speed, sigma = velocity_null_velocities(ints[t, 1], ints[t, 2] != 0, J, H_inv, xe_dot,
                                                    distances[lo:hi], normals[lo:hi], jacobians[lo:hi], kprox[lo:hi],
                                                    v2, reals[t, 0], reals[t, 1], value)  # fmt: skip
        rate[:] = 0.0
        if not ok:
            return False, manipulability, speed, sigma
    elif code == TACTILE:
        ok, speed = tactile_row(table, t, kinematics, points, value)
        rate[:] = 0.0
        if not ok:
            return False, manipulability, speed, sigma
    else:  # (no such code: term_table packs none)
        value[:] = 0.0
        rate[:] = 0.0
    return True, manipulability, speed, sigma


@njit(cache=True, error_model="numpy")
def torque_term(table: tuple, t: int, kinematics: tuple, points: tuple, tau: np.ndarray) -> float:
    """Row ``t``'s τ_o [N m] into ``tau``; returns its largest artificial force ‖F‖ [N] (0 for joint limits).
    ``kinematics`` and ``points`` as :func:`null_space_term`'s."""
    codes, ints, reals, vectors = table[0], table[1], table[2], table[3]
    q, dq = kinematics[0], kinematics[1]
    k, n_obs, distances, normals, jacobians, kprox, others = points[:7]
    code = codes[t]
    largest = 0.0
    if code == JOINT_LIMITS:
        tau[:] = joint_limit_torques(q, vectors[t, 0], vectors[t, 1], reals[t, 0], reals[t, 1])
    elif code == FORCES:
        lo, hi = _span(ints, t, n_obs, k)
        if hi > lo:
            values, forces, largest = force_torques(distances[lo:hi], normals[lo:hi], jacobians[lo:hi], reals[t, 0],
                                                    kprox[lo:hi], reals[t, 1])  # fmt: skip
            if reals[t, 2] > 0.0:  # the damping K_d
                largest = force_damping(distances[lo:hi], normals[lo:hi], jacobians[lo:hi], kprox[lo:hi], dq,
                                        others[lo:hi], reals[t, 2], forces, values)  # fmt: skip
            tau[:] = values
        else:
            tau[:] = 0.0
    else:  # (no such code: term_table packs none)
        tau[:] = 0.0
    return largest


@njit(cache=True, error_model="numpy")
def controller_step(controller: tuple, table: tuple, state: tuple, reference: tuple, points: tuple, out: np.ndarray,
                    term_log: np.ndarray, work: tuple) -> tuple[int, float, float, float, float]:  # fmt: skip
    """One step of :meth:`PriorityController.compute`: the task's error and Eq. 12, the table's terms summed
    (Eq. 13, 14, 17; Eq. 9, 16), Eq. 15 into ``out`` (6, n: τ, τ_task, τ_null, τ_obstacle, τ_bias, ė_n) and each
    term's value into ``term_log`` (T, n). Returns (:data:`DONE`, :data:`DAMPED` or :data:`SINGULAR`, the
    manipulability, the largest force [N], the largest ‖ẋ_o‖ [m/s], σ_min).

    ``controller``: (the task frame's joint, its placement (4, 3), the task's rows, its position rows p, K_p, K_v,
    K_n, B_v, the task-space inertia's damping threshold, each joint's ancestry). ``state``: (the model's parents P,
    the state's terms H, H⁻¹, C, h stacked (3n + 1, n), oR, op, S, v, Ṡ of the kinematics, q, q̇). ``reference``:
    the step's x_d, ẋ_d, ẍ_d and R_d (3, 3; a pose task's). ``points``: as :func:`null_space_term`'s. ``work``: (x
    (3,), R (3, 3), J6, J̇6 (6, n), J, J̇ (m, n), e, x_c, a, ẋ (m,), and (n,) scratch: φ̇, φ̈, τ_o, a term's value
    and rate), where x, e and φ̇ hold the task frame's position, its error and the null-space velocity after the
    call."""
    joint, frame, rows, p, Kp, Kv, Kn, friction, singular, before = controller
    P, st, oR, op, S, v, Sd, q, dq = state
    xd, xd_dot, xd_ddot, Rd = reference
    x, Rf, J6, dJ6, J, dJ, e, xc, a, dx, phi_dot, phi_ddot, tau_o, value, rate = work
    n, m = q.shape[0], J.shape[0]
    H, H_inv, C, nle = st[:n], st[n : 2 * n], st[2 * n : 3 * n], st[3 * n]
    # the task (Eq. 12): position rows x_d − x, orientation rows log₃(R_d Rᵀ)
    frame_jacobians(P, joint, frame, op, oR, S, v, Sd, x, Rf, J6, dJ6)
    for i in range(m):
        r = rows[i]
        for c in range(n):
            J[i, c] = J6[r, c]
            dJ[i, c] = dJ6[r, c]
    for i in range(p):
        e[i] = xd[i] - x[rows[i]]
    if p < m:
        E, rotvec = np.empty((3, 3)), np.empty(3)
        for r in range(3):
            for c in range(3):
                E[r, c] = Rd[r, 0] * Rf[c, 0] + Rd[r, 1] * Rf[c, 1] + Rd[r, 2] * Rf[c, 2]
        log3(E, rotvec)
        for i in range(3):
            e[p + i] = rotvec[i]
    task_acceleration(J, dJ, dq, e, xd_dot, xd_ddot, Kp, Kv, xc, a, dx)
    kinematics = (q, dq, J6, dJ6, rows, before, J, H_inv, xd_dot, oR, op, S)
    codes = table[0]
    manipulability, largest, speed, sigma = np.nan, 0.0, 0.0, np.nan
    nulls, torques = False, False
    for t in range(codes.shape[0]):
        code = codes[t]
        if MANIPULABILITY <= code <= VELOCITY or code == TACTILE:  # (NULL_SPACE's codes)
            ok, measure, s, smallest = null_space_term(table, t, kinematics, points, value, rate)
            if not ok:
                return SINGULAR, manipulability, largest, speed, sigma
            if measure == measure:
                manipulability = measure if manipulability != manipulability else max(manipulability, measure)
            speed = max(speed, s)
            if smallest == smallest:
                sigma = smallest if sigma != sigma else min(sigma, smallest)
            for c in range(n):
                term_log[t, c] = value[c]
                phi_dot[c] = phi_dot[c] + value[c] if nulls else value[c]
                phi_ddot[c] = phi_ddot[c] + rate[c] if nulls else rate[c]
            nulls = True
        else:
            largest = max(largest, torque_term(table, t, kinematics, points, value))
            for c in range(n):
                term_log[t, c] = value[c]
                tau_o[c] = tau_o[c] + value[c] if torques else value[c]
            torques = True
    if not nulls:
        phi_dot[:] = 0.0
        phi_ddot[:] = 0.0
    if not torques:
        tau_o[:] = 0.0
    if manipulability != manipulability:
        manipulability = manipulability_measure(J)  # √det(JJᵀ)
    status = priority_torques(H, H_inv, J, dJ, C, nle, dq, dx, a, Kn, friction, phi_dot, phi_ddot, tau_o, out,
                              singular, p)  # fmt: skip
    return status, manipulability, largest, speed, sigma


@njit(cache=True, error_model="numpy")
def control_row(controller: tuple, table: tuple, state: tuple, reference: tuple, geometry: tuple, pair_work: tuple,
                movers: tuple, j: int, resumed: bool, logs: tuple, work: tuple) -> int:  # fmt: skip
    """Row ``j`` of the log, the state's terms and the geometries placed: the critical points
    (:func:`pinavoid.distance._pairs.critical_points`), :func:`controller_step` and the row (q, q̇, x, the orientation
    error, φ̇, the critical pairs and distances, the scalars (:data:`SCALARS`; its kinetic energy is in already), the
    (6, n) terms and each table row's term). Returns :data:`OK`, :data:`COAL_PAIRS`, :data:`WIDEN` (the count of
    points in the row's ``n_critical``), :data:`SINGULAR_TASK` or :data:`TORQUE` (a non-finite torque, the row
    written).

    ``state``: :func:`controller_step`'s; ``reference``: the whole rows' x_d, ẋ_d, ẍ_d, R_d (one row of R_d unless a
    pose task); ``geometry``, ``pair_work``, ``movers``: :func:`~pinavoid.distance._pairs.critical_points`'; ``logs``:
    (q, q̇, x, orientation error, φ̇, critical pairs, critical distances, scalars, terms (rows, 6, n), term logs (T,
    rows, n)); ``work``: :func:`workspace`'s."""
    log_q, log_dq, log_x, log_orientation, log_phi, log_pairs, log_critical, scalars, terms, term_logs = logs
    xd, xd_dot, xd_ddot, Rd = reference
    q, dq, S = state[7], state[8], state[4]
    rows, p = controller[2], controller[3]
    n, m = q.shape[0], rows.shape[0]
    status, best_o, best_s, points, critical = critical_points(geometry, pair_work, movers, S, j, resumed,
                                                               log_pairs.shape[1])  # fmt: skip
    if status == COAL_PAIRS:
        return COAL_PAIRS
    k, n_obs, distances = points[0], points[1], points[2]
    if status == WIDEN:
        scalars[j, N_CRITICAL] = k  # how many columns the log needs
        return WIDEN
    points = (k, n_obs, distances, points[3], points[4], points[5], points[6],
              (critical, pair_work[3], geometry[0], geometry[1], geometry[5]))  # fmt: skip
    out = terms[j]
    reference_j = (xd[j], xd_dot[j], xd_ddot[j], Rd[min(j, Rd.shape[0] - 1)])
    result, manipulability, largest, speed, sigma = controller_step(controller, table, state, reference_j, points,
                                                                    out, term_logs[:, j], work)  # fmt: skip
    if result == SINGULAR:
        return SINGULAR_TASK
    x, e, phi_dot = work[0], work[6], work[10]
    for c in range(n):
        log_q[j, c] = q[c]
        log_dq[j, c] = dq[c]
        log_phi[j, c] = phi_dot[c]
    if p == m:
        for i in range(p):
            log_x[j, i] = x[rows[i]]
    else:
        for i in range(3):
            log_x[j, i] = x[i]
            log_orientation[j, i] = e[p + i]
    for c in range(k):
        log_pairs[j, c] = critical[c]
        log_critical[j, c] = distances[c]
    row = scalars[j]
    row[CLEARANCE], row[SELF_CLEARANCE], row[N_CRITICAL], row[N_SELF_CRITICAL] = best_o, best_s, n_obs, k - n_obs
    row[MANIPULABILITY_COLUMN], row[MAX_FORCE], row[MAX_AVOID_SPEED], row[MIN_SINGULAR] = (manipulability, largest,
                                                                                         speed, sigma)  # fmt: skip
    row[TASK_DAMPED], row[SENSED_CLEARANCE] = (1.0 if result == DAMPED else 0.0), best_o
    total = 0.0
    for c in range(n):
        total += out[0, c]
    return OK if math.isfinite(total) else TORQUE


@njit(cache=True, error_model="numpy")
def control_once(models: tuple, controller: tuple, table: tuple, reference: tuple, geometry: tuple, pair_work: tuple,
                 movers: tuple, logs: tuple, dynamics_work: tuple, q: np.ndarray, dq: np.ndarray,
                 resume: bool) -> int:  # fmt: skip
    """One control step at (``q``, ``dq``) into row 0 of ``logs``, without a plant: the state's terms and
    kinematics (``models``: the parents P and the joints' table T of the model, ``dynamics._kernels._state_terms``),
    the geometries placed (the obstacles where last placed, and ``movers``' motion row 0), then :func:`control_row`
    (its status). With ``resume`` (after :data:`COAL_PAIRS`, coal's pairs written) the step goes on from its
    distances. ``dynamics_work``: (H, H⁻¹, C, h stacked, oR, op, S, v, Ṡ, Y: the state's terms and kinematics)."""
    P, T = models
    st, oR, op, S, v, Sd, Y = dynamics_work
    row: int = np.int64(0)  # type: ignore[assignment]  # (an int64 as run_steps' j: a literal would compile again)
    if not resume:
        logs[7][0, KINETIC_ENERGY] = _state_terms(P, T, q, dq, st, oR, op, S, v, Sd, Y)
        place_all(geometry[0], oR, op, pair_work[0], pair_work[1], movers, row)
    work = workspace(q.shape[0], controller[2].shape[0])
    return control_row(controller, table, (P, st, oR, op, S, v, Sd, q, dq), reference, geometry, pair_work, movers,
                       row, resume, logs, work)  # fmt: skip


@njit(cache=True, error_model="numpy")
def control_filtered(models: tuple, controller: tuple, table: tuple, reference: tuple, geometry: tuple,
                     pair_work: tuple, movers: tuple, logs: tuple, dynamics_work: tuple, q: np.ndarray, dq: np.ndarray,
                     resume: bool, filtered: tuple) -> tuple[int, int, bool]:  # fmt: skip
    """:func:`control_once`, then the safety filter up to its QP in the same call: its points within its range
    (:func:`pinavoid.safety._kernels.range_points`) and :func:`pinavoid.safety._kernels.prepare` on them with the
    step's torque (``logs[8][0, 0]``) and bias (``logs[8][0, 4]``): one dispatch a filtered step, not three.

    ``filtered``: (the range [m], each pair's obstacle (−1: robot–robot), the obstacles' motion table and
    ``range_points``' outputs (see there), the filter's tables (each pair's joint masks, the other body's, whether it
    is robot–robot, the joints' limits, the effort rows, the joint rows, the parameters) and its workspace (vectors,
    P, A, bounds, rates, pairs): :meth:`pinavoid.safety.SafetyFilter.compiled_args`).

    Returns (status, k, feasible): :func:`control_once`'s status (k = −1 unless OK; :data:`COAL_PAIRS`: resume after
    coal's pairs), :data:`RANGE_COAL` (k = −1) when the filter's points need coal's, else ``prepare``'s number of
    barrier rows and whether the torque keeps every row."""
    status = control_once(models, controller, table, reference, geometry, pair_work, movers, logs, dynamics_work, q,
                          dq, resume)  # fmt: skip
    none: int = np.int64(-1)  # type: ignore[assignment]
    if status != OK:
        return status, none, False
    reach, pair_obstacle, motion, out, tables, ws = filtered
    S, Sd = dynamics_work[3], dynamics_work[5]
    k = range_points(geometry, pair_work, S, Sd, reach, pair_obstacle, motion, out)
    if k < 0:
        return RANGE_COAL, none, False
    nv = q.shape[0]
    st, terms = dynamics_work[0], logs[8]
    d, p_robot, p_other, normals, jacobians, v_other, a_other, index, J, dJ = out
    masks, others, relative, limits, effort_rows, joint_rows, params = tables
    vectors, P, A, bounds, rates, pairs = ws
    rows, feasible = prepare(J, dJ, q, dq, st[:nv], st[nv : 2 * nv], terms[0, 0], terms[0, 4], d[:k], p_robot[:k],
                             p_other[:k], normals[:k], jacobians[:k], v_other[:k], a_other[:k], index[:k], masks,
                             others, relative, limits, effort_rows, joint_rows, params, vectors, P, A, bounds, rates,
                             pairs)  # fmt: skip
    return status, rows, feasible


@njit(cache=True)
def workspace(nv: int, m: int) -> tuple:
    """The ``work`` of :func:`controller_step` for n = ``nv`` joints and m task rows."""
    return (np.empty(3), np.empty((3, 3)), np.empty((6, nv)), np.empty((6, nv)), np.empty((m, nv)),
            np.empty((m, nv)), np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(nv), np.empty(nv),
            np.empty(nv), np.empty(nv), np.empty(nv))  # fmt: skip


@warms_up
def _warm() -> None:
    n = 2
    P = np.zeros((n + 1, 2), dtype=np.int64)
    P[2, 0] = 1
    frame, oR, op = np.zeros((4, 3)), np.zeros((n + 1, 3, 3)), np.zeros((n + 1, 3))
    oR[:, 0, 0] = oR[:, 1, 1] = oR[:, 2, 2] = 1.0
    S, v, Sd = np.zeros((n + 1, 6)), np.zeros((n + 1, 6)), np.zeros((n + 1, 6))
    S[1:, 5], S[2, 0] = 1.0, 1.0
    rows = np.arange(2, dtype=np.int64)
    st = np.zeros((3 * n + 1, n))
    st[:n] = st[n : 2 * n] = np.eye(n)
    q, dq = np.zeros(n), np.zeros(n)
    T = 7
    codes = np.array([MANIPULABILITY, POSTURE, JOINT_RANGE, VELOCITY, TACTILE, JOINT_LIMITS, FORCES], dtype=np.int64)
    table = (codes, np.zeros((T, TABLE_WIDTH), dtype=np.int64), np.ones((T, TABLE_WIDTH)),
             np.ones((T, TABLE_WIDTH, n)), (tactile_memory(), tactile_memory()))  # fmt: skip
    controller = (2, frame, rows, 2, np.ones(2), np.ones(2), np.ones(n), np.zeros(n), 0.005,
                  np.ones((n, n), dtype=np.bool_))  # fmt: skip
    reference = (np.zeros(2), np.zeros(2), np.zeros(2), np.eye(3))
    G, pairs = np.zeros((2, 23)), np.array([[1, 0, 0]], dtype=np.int64)
    points = (1, 1, np.full(1, 0.05), np.array([[1.0, 0.0, 0.0]]), np.ones((1, 3, n)), np.full(1, 0.1),
              np.zeros((1, 3)), (np.zeros(1, dtype=np.int64), np.zeros((1, 3, 3)), G, pairs,
                                 np.zeros(1, dtype=np.bool_)))  # fmt: skip
    state = (P, st, oR, op, S, v, Sd, q, dq)
    term_log = np.zeros((T, 2, n))[:, 0]  # (a step's rows of the loop's (T, rows, n) term logs: not contiguous)
    controller_step(controller, table, state, reference, points, np.zeros((6, n)), term_log, workspace(n, 2))
