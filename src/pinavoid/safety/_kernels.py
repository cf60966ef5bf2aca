"""Compiled kernels of the safety filter: its barrier rows (NumPy oracle: :func:`pinavoid.safety.barrier_rows`), its
viable joint bounds (:meth:`pinavoid.safety.JointBounds.acceleration_bounds`), the test of the strategy's q̈_nom
against every row, and its two QPs (:meth:`pinavoid.safety.SafetyFilter.problem`: the one with a slack per row; the
one without slacks, the filter's first try), written into the filter's workspace; the tests compare each with its
oracle (tests/test_safety_kernels.py). Loaded (or compiled) by :func:`warm` when a filter is made.

At the filter's sizes (7 joints, 16 rows) NumPy's call overhead, not the arithmetic, was the step's cost (~30
calls of 1–4 µs each, ~1 ms a step on a loaded machine): here one call does it all.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..distance._kernels import point_jacobians
from ..distance._pairs import COAL, gjk_workspace, pair_distance, support_distance

#: rows of the filter's per-joint table (``limits``, shape (5, nv))
LOWER, UPPER, VELOCITY, BRAKING, EFFORT = 0, 1, 2, 3, 4
#: entries of the filter's parameters (``params``)
RANGE, DISTANCE, GAIN, DT = 0, 1, 2, 3
#: rows of the filter's per-joint vectors (``vectors``, shape (4, nv))
LO, HI, DDQ_NOM, F = 0, 1, 2, 3
#: columns of the obstacles' motion table of :func:`range_points` (position, velocity, angular velocity, acceleration)
POSITION, LINEAR, ANGULAR, ACCELERATION = 0, 3, 6, 9


@njit(cache=True, error_model="numpy")
def _point_drift(J: np.ndarray, dJ: np.ndarray, dq: np.ndarray, p: np.ndarray, mask: np.ndarray, sign: float,
                 out: np.ndarray) -> None:  # fmt: skip
    """out += sign · J̇ q̇ of the world point ``p`` fixed to the link the joints ``mask`` move (see
    :func:`pinavoid.safety.point_drifts`): a_O + α × p + ω × (v_O + ω × p)."""
    vx = vy = vz = wx = wy = wz = ax = ay = az = bx = by = bz = 0.0
    for c in range(J.shape[1]):
        m = mask[c] * dq[c]
        if m != 0.0:
            vx += J[0, c] * m
            vy += J[1, c] * m
            vz += J[2, c] * m
            wx += J[3, c] * m
            wy += J[4, c] * m
            wz += J[5, c] * m
            ax += dJ[0, c] * m
            ay += dJ[1, c] * m
            az += dJ[2, c] * m
            bx += dJ[3, c] * m
            by += dJ[4, c] * m
            bz += dJ[5, c] * m
    px, py, pz = p[0], p[1], p[2]
    ux = vx + (wy * pz - wz * py)  # the point's velocity
    uy = vy + (wz * px - wx * pz)
    uz = vz + (wx * py - wy * px)
    out[0] += sign * (ax + (by * pz - bz * py) + (wy * uz - wz * uy))
    out[1] += sign * (ay + (bz * px - bx * pz) + (wz * ux - wx * uz))
    out[2] += sign * (az + (bx * py - by * px) + (wx * uy - wy * ux))


@njit(cache=True, error_model="numpy")
def barrier_rows_into(J: np.ndarray, dJ: np.ndarray, dq: np.ndarray, d: np.ndarray, p_robot: np.ndarray,
                      p_other: np.ndarray, normals: np.ndarray, jacobians: np.ndarray, v_other: np.ndarray,
                      a_other: np.ndarray, pair_index: np.ndarray, masks: np.ndarray, other_masks: np.ndarray,
                      relative: np.ndarray, params: np.ndarray, A: np.ndarray, b: np.ndarray, distance: np.ndarray,
                      rate: np.ndarray, pairs: np.ndarray) -> int:  # fmt: skip
    """The barrier rows A q̈ ≥ b of the points closer than ``params[RANGE]`` (in their order), written into the first
    rows of ``A`` (≥ (k, nv)), ``b``, ``distance``, ``rate`` (ḋ) and ``pairs`` (their pair); returns their number k.

    ``d`` … ``pair_index``: the points' fields (:class:`pinavoid.distance.Proximity`); ``masks``, ``other_masks``
    (n_pairs, nv) and ``relative`` (n_pairs,): the pairs' joints (:meth:`pinavoid.distance.Distances.pair_masks`).
    """
    nv = J.shape[1]
    limit, d_s, gain = params[RANGE], params[DISTANCE], params[GAIN]
    drift = np.empty(3)
    k = 0
    for i in range(d.shape[0]):
        if not d[i] < limit:
            continue
        pair = pair_index[i]
        n0, n1, n2 = normals[i, 0], normals[i, 1], normals[i, 2]
        along = 0.0  # nᵀ J_F q̇
        for c in range(nv):
            nj = n0 * jacobians[i, 0, c] + n1 * jacobians[i, 1, c] + n2 * jacobians[i, 2, c]
            A[k, c] = -nj
            along += nj * dq[c]
        drift[0] = drift[1] = drift[2] = 0.0
        _point_drift(J, dJ, dq, p_robot[i], masks[pair], 1.0, drift)
        if relative[pair]:
            _point_drift(J, dJ, dq, p_other[i], other_masks[pair], -1.0, drift)
        r = (n0 * v_other[i, 0] + n1 * v_other[i, 1] + n2 * v_other[i, 2]) - along
        feed = n0 * (drift[0] - a_other[i, 0]) + n1 * (drift[1] - a_other[i, 1]) + n2 * (drift[2] - a_other[i, 2])
        b[k] = feed - 2.0 * gain * r - gain * gain * (d[i] - d_s)
        distance[k] = d[i]
        rate[k] = r
        pairs[k] = pair
        k += 1
    return k


@njit(cache=True, error_model="numpy")
def joint_bounds_into(q: np.ndarray, dq: np.ndarray, limits: np.ndarray, dt: float, lo: np.ndarray,
                      hi: np.ndarray) -> None:  # fmt: skip
    """The viable acceleration bounds (:mod:`pinavoid.safety.bounds`) into ``lo``, ``hi`` (nv,): ∓inf for a joint
    without limits; ``limits`` holds each joint's lowest and highest position, speed limit and braking
    deceleration (rows LOWER, UPPER, VELOCITY, BRAKING)."""
    a = dt * dt
    for j in range(q.shape[0]):
        low, up, v, M = limits[LOWER, j], limits[UPPER, j], limits[VELOCITY, j], limits[BRAKING, j]
        lower, upper = -np.inf, np.inf
        qj, vj = q[j], dq[j]
        if math.isfinite(low) and math.isfinite(up):
            upper = 2.0 * (up - qj - dt * vj) / a  # position after the period
            lower = 2.0 * (low - qj - dt * vj) / a
            stop = -vj / dt  # the acceleration that stops the joint in this period
            bb = 2.0 * dt * vj + M * a  # viability towards the upper limit
            c = vj * vj - 2.0 * M * (up - qj - dt * vj)
            delta = bb * bb - 4.0 * a * c
            root = max((-bb + math.sqrt(delta)) / (2.0 * a), stop) if delta >= 0.0 else stop
            upper = min(upper, root)
            bb = -2.0 * dt * vj + M * a  # the mirror image: q -> -q
            c = vj * vj - 2.0 * M * (qj + dt * vj - low)
            delta = bb * bb - 4.0 * a * c
            root = min(-(-bb + math.sqrt(delta)) / (2.0 * a), stop) if delta >= 0.0 else stop
            lower = max(lower, root)
        if math.isfinite(v):
            upper = min(upper, (v - vj) / dt)
            lower = max(lower, (-v - vj) / dt)
        lo[j], hi[j] = lower, upper


@njit(cache=True, error_model="numpy")
def hard_problem_into(H: np.ndarray, tau_bias: np.ndarray, effort: np.ndarray, effort_rows: np.ndarray, k: int,
                      vectors: np.ndarray, P: np.ndarray, A: np.ndarray, bounds: np.ndarray) -> None:  # fmt: skip
    """The QP without slacks, ½xᵀPx + fᵀx s.t. lo ≤ x ≤ hi, −τ_max − τ_bias ≤ H_e x ≤ τ_max − τ_bias, A_b x ≥ b, in
    DAQP's layout: P = H, f = −H q̈_nom (``vectors[F]``), the rows [H_e; A_b] in ``A`` (the k barrier rows already
    in place below the effort rows), the upper bounds in ``bounds[0]`` and the lower ones in ``bounds[1]`` (the box
    lo, hi from ``vectors`` first; the barriers' b already in place)."""
    nv = H.shape[0]
    ne = effort_rows.shape[0]
    ddq = vectors[DDQ_NOM]
    for i in range(nv):
        s = 0.0
        for j in range(nv):
            P[i, j] = H[i, j]
            s += H[i, j] * ddq[j]
        vectors[F, i] = -s
        bounds[0, i], bounds[1, i] = vectors[HI, i], vectors[LO, i]
    for r in range(ne):
        e = effort_rows[r]
        for j in range(nv):
            A[r, j] = H[e, j]
        bounds[0, nv + r] = effort[e] - tau_bias[e]
        bounds[1, nv + r] = -effort[e] - tau_bias[e]
    for r in range(nv + ne, nv + ne + k):
        bounds[0, r] = np.inf


@njit(cache=True, error_model="numpy")
def prepare(J: np.ndarray, dJ: np.ndarray, q: np.ndarray, dq: np.ndarray, H: np.ndarray, H_inv: np.ndarray,
            tau: np.ndarray, tau_bias: np.ndarray, d: np.ndarray, p_robot: np.ndarray, p_other: np.ndarray,
            normals: np.ndarray, jacobians: np.ndarray, v_other: np.ndarray, a_other: np.ndarray,
            pair_index: np.ndarray, masks: np.ndarray, other_masks: np.ndarray, relative: np.ndarray,
            limits: np.ndarray, effort_rows: np.ndarray, joint_rows: np.ndarray, params: np.ndarray,
            vectors: np.ndarray, P: np.ndarray, A: np.ndarray, bounds: np.ndarray, rates: np.ndarray,
            pairs: np.ndarray) -> tuple[int, bool]:  # fmt: skip
    """One step of the filter up to its QP: q̈_nom = H⁻¹(τ − τ_bias) (``vectors[DDQ_NOM]``), the joint bounds
    (``vectors[LO]``, ``vectors[HI]``; ∓inf without ``joint_rows``), the barrier rows (``A`` below its
    ``effort_rows.size`` effort rows, b in ``bounds[1]`` after the nv + effort_rows.size box and effort entries, d and
    ḋ in ``rates[0]``, ``rates[1]``, their pairs in ``pairs``), then the test of τ and q̈_nom against every row: where
    it passes, nothing else; where it fails, the QP without slacks (:func:`hard_problem_into`). Returns (the number
    of barrier rows, whether τ keeps every row)."""
    nv = H.shape[0]
    ne = effort_rows.shape[0]
    lo, hi, ddq = vectors[LO], vectors[HI], vectors[DDQ_NOM]
    for i in range(nv):
        s = 0.0
        for j in range(nv):
            s += H_inv[i, j] * (tau[j] - tau_bias[j])
        ddq[i] = s
    if joint_rows.shape[0]:
        joint_bounds_into(q, dq, limits, params[DT], lo, hi)
    else:
        for i in range(nv):
            lo[i], hi[i] = -np.inf, np.inf
    k = barrier_rows_into(J, dJ, dq, d, p_robot, p_other, normals, jacobians, v_other, a_other, pair_index, masks,
                          other_masks, relative, params, A[ne:], bounds[1, nv + ne :], rates[0], rates[1],
                          pairs)  # fmt: skip
    feasible = True
    for r in range(ne):
        e = effort_rows[r]
        if not abs(tau[e]) <= limits[EFFORT, e]:
            feasible = False
            break
    if feasible:
        for r in range(joint_rows.shape[0]):
            j = joint_rows[r]
            if not (ddq[j] >= lo[j] and ddq[j] <= hi[j]):
                feasible = False
                break
    if feasible:
        for r in range(k):
            s = 0.0
            for j in range(nv):
                s += A[ne + r, j] * ddq[j]
            if not s >= bounds[1, nv + ne + r]:
                feasible = False
                break
    if not feasible:
        hard_problem_into(H, tau_bias, limits[EFFORT], effort_rows, k, vectors, P, A, bounds)
    return k, feasible


@njit(cache=True, error_model="numpy")
def penalty_problem(H: np.ndarray, tau_bias: np.ndarray, ddq_nom: np.ndarray, A_b: np.ndarray, b: np.ndarray,
                    lo: np.ndarray, hi: np.ndarray, effort: np.ndarray, effort_rows: np.ndarray,
                    joint_rows: np.ndarray, weights: np.ndarray) -> tuple:  # fmt: skip
    """(P, f, A, lower, upper) of the QP with a slack per barrier row and per joint bound
    (:meth:`pinavoid.safety.SafetyFilter.problem`, its oracle; the same layout), x = (q̈, s_b, s_j); ``weights``:
    the barrier slacks' quadratic and linear weights, then the joint slacks' (times h̄ = tr(H)/nv here)."""
    nv, k, m = H.shape[0], b.shape[0], joint_rows.shape[0]
    ne = effort_rows.shape[0]
    nx = nv + k + m
    scale = 0.0
    for i in range(nv):
        scale += H[i, i]
    scale /= nv
    P = np.zeros((nx, nx))
    f = np.zeros(nx)
    for i in range(nv):
        s = 0.0
        for j in range(nv):
            P[i, j] = H[i, j]
            s += H[i, j] * ddq_nom[j]
        f[i] = -s
    for i in range(nv, nv + k):
        P[i, i] = weights[0] * scale
        f[i] = weights[1] * scale
    for i in range(nv + k, nx):
        P[i, i] = weights[2] * scale
        f[i] = weights[3] * scale
    n_rows = ne + 2 * m + k
    A = np.zeros((n_rows, nx))
    lower = np.full(nx + n_rows, -np.inf)
    upper = np.full(nx + n_rows, np.inf)
    for i in range(nv, nx):
        lower[i] = 0.0  # the slacks
    for r in range(ne):
        e = effort_rows[r]
        for j in range(nv):
            A[r, j] = H[e, j]
        lower[nx + r] = -effort[e] - tau_bias[e]
        upper[nx + r] = effort[e] - tau_bias[e]
    row = ne
    for i in range(m):  # q̈_j + s ≥ lo_j and q̈_j − s ≤ hi_j
        j = joint_rows[i]
        A[row, j], A[row, nv + k + i] = 1.0, 1.0
        lower[nx + row] = lo[j]
        A[row + 1, j], A[row + 1, nv + k + i] = 1.0, -1.0
        upper[nx + row + 1] = hi[j]
        row += 2
    for r in range(k):
        for j in range(nv):
            A[row + r, j] = A_b[r, j]
        A[row + r, nv + r] = 1.0
        lower[nx + row + r] = b[r]
    return P, f, A, lower, upper


@njit(cache=True, error_model="numpy")
def exact(H: np.ndarray, lam: np.ndarray, ne: int, weights: np.ndarray) -> bool:
    """Whether the solution of the QP without slacks is the optimum of the one with a slack per row (slacks at
    zero): every multiplier of a joint bound (the box, ``lam[:nv]``) is below the joint slacks' penalty and every one
    of a barrier row (``lam[nv + ne:]``) below the barriers' (``weights[3]``, ``weights[1]``, times h̄ = tr(H)/nv)."""
    nv = H.shape[0]
    scale = 0.0
    for i in range(nv):
        scale += H[i, i]
    scale /= nv
    for i in range(nv):
        if not abs(lam[i]) <= weights[3] * scale:
            return False
    for i in range(nv + ne, lam.shape[0]):  # noqa: SIM110 (a loop: numba's kernel)
        if not abs(lam[i]) <= weights[1] * scale:
            return False
    return True


@njit(cache=True, error_model="numpy")
def finish(H: np.ndarray, tau_bias: np.ndarray, tau: np.ndarray, x: np.ndarray, lam: np.ndarray, first: int,
           k: int, effort: np.ndarray, effort_rows: np.ndarray, out: np.ndarray,
           correction: np.ndarray) -> tuple[int, float, float]:  # fmt: skip
    """The torque of a QP's solution x: ``out`` = H q̈ + τ_bias (the effort rows clipped to their limits: the
    solver's tolerance off the hard rows), ``correction`` = out − τ; returns (the rows binding: the nonzero
    multipliers from ``first`` on, the largest barrier slack x[nv : nv + k], the largest joint slack x[nv + k :])."""
    nv = H.shape[0]
    for i in range(nv):
        s = tau_bias[i]
        for j in range(nv):
            s += H[i, j] * x[j]
        out[i] = s
    for r in range(effort_rows.shape[0]):
        e = effort_rows[r]
        out[e] = min(max(out[e], -effort[e]), effort[e])
    for i in range(nv):
        correction[i] = out[i] - tau[i]
    active = 0
    for i in range(first, lam.shape[0]):
        if lam[i] != 0.0:
            active += 1
    s_b = s_j = 0.0
    for i in range(nv, nv + k):
        s_b = max(s_b, x[i])
    for i in range(nv + k, x.shape[0]):
        s_j = max(s_j, x[i])
    return active, s_b, s_j


@njit(cache=True, error_model="numpy")
def range_points(geometry: tuple, work: tuple, S: np.ndarray, Sd: np.ndarray, reach: float, pair_obstacle: np.ndarray,
                 motion: np.ndarray, out: tuple) -> int:  # fmt: skip
    """The filter's points after a compiled control step (:func:`pinavoid.control.step.control_once`): every pair
    closer than max(K_prox, ``reach``) [m], as :attr:`pinavoid.distance.Proximity.within_range` holds them. The step
    computed the pairs within K_prox and each kind's nearest (``work``'s ``values``; NaN: not computed); this computes
    the others whose bound is below the reach: a closed form, the compiled GJK (two polytopes), or coal's, listed in
    ``need`` (their count in ``need[-1]``) for the caller, who writes their values and nearest points and calls again.

    Returns the count k of points (their arrays: ``out``'s first k rows) or −1 (coal's pairs listed).

    ``geometry``, ``work``: :func:`pinavoid.distance._pairs.critical_points`' (the geometries as the step placed them).
    ``S``, ``Sd``: the joints' world motion subspaces and their rates (rows 1…n: the world Jacobian's columns and
    its time variation's). ``pair_obstacle``: each pair's obstacle (−1: a robot–robot pair); ``motion``: each
    obstacle's position, velocity, angular velocity and acceleration (zeros: at rest), world frame (its
    columns: :data:`POSITION` …). ``out``: (d (c,), p_robot (c, 3), p_other (c, 3), n (c, 3), J_F (c, 3, n),
    v_o (c, 3), a_o (c, 3): each point's velocity and acceleration on its obstacle, v + ω × r and
    a + ω × (ω × r), pair index (c,), J (6, n), J̇ (6, n)) with c ≥ the number of pairs."""
    G, pairs, kprox, masks, other_masks, relative, _, shapes = geometry
    ends, poses, values, nearest, need = work
    d_out, p_robot, p_other, normals, jacobians, v_other, a_other, index, J, dJ = out
    n = S.shape[0] - 1
    scratch, simplex = np.empty((3, 3)), gjk_workspace()
    wanted = 0
    for i in range(pairs.shape[0]):
        if values[i] == values[i]:
            continue
        first, second = pairs[i, 0], pairs[i, 1]
        reach_i = max(kprox[i], reach)
        if pairs[i, 2] == COAL:
            bound = pair_distance(ends, G, first, second, scratch)  # of the capsules holding them
            if bound - 1e-9 * (1.0 + abs(bound)) >= reach_i:
                continue
            d = support_distance(shapes, G, poses, first, second, nearest[i], simplex)
        else:
            d = pair_distance(ends, G, first, second, nearest[i])
            if d >= reach_i:
                continue
            if math.isnan(nearest[i, 2, 0]):  # coincident nearest points: coal's own choice
                d = np.nan
        if d != d:
            need[wanted] = i
            wanted += 1
        else:
            values[i] = d
    if wanted:
        need[need.shape[0] - 1] = wanted
        return -1
    k = 0
    for i in range(pairs.shape[0]):
        if values[i] < max(kprox[i], reach):
            index[k] = i
            d_out[k] = values[i]
            for r in range(3):
                p_robot[k, r] = nearest[i, 0, r]
                p_other[k, r] = nearest[i, 1, r]
                normals[k, r] = nearest[i, 2, r]
            o = pair_obstacle[i]
            if o < 0:
                for r in range(3):
                    v_other[k, r] = a_other[k, r] = 0.0
            else:
                m = motion[o]
                rx, ry, rz = (p_other[k, 0] - m[POSITION], p_other[k, 1] - m[POSITION + 1],
                              p_other[k, 2] - m[POSITION + 2])  # fmt: skip
                wx, wy, wz = m[ANGULAR], m[ANGULAR + 1], m[ANGULAR + 2]
                ux, uy, uz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx  # ω × r
                v_other[k, 0], v_other[k, 1], v_other[k, 2] = m[LINEAR] + ux, m[LINEAR + 1] + uy, m[LINEAR + 2] + uz
                a_other[k, 0] = m[ACCELERATION] + (wy * uz - wz * uy)
                a_other[k, 1] = m[ACCELERATION + 1] + (wz * ux - wx * uz)
                a_other[k, 2] = m[ACCELERATION + 2] + (wx * uy - wy * ux)
            k += 1
    for c in range(n):
        for r in range(6):
            J[r, c] = S[c + 1, r]
            dJ[r, c] = Sd[c + 1, r]
    jacobians[:k] = point_jacobians(J, p_robot[:k], p_other[:k], masks, other_masks, relative, index[:k])
    return k


def warm() -> None:
    """Load (or compile) the kernels with the filter's array layouts (data.J and data.dJ are Fortran-ordered; the rest
    C). Only a run with the filter needs them, so they are not in the warm-up registry (:func:`pinavoid._jit.warms_up`:
    ~10 s of a cold start on a loaded 2-core machine): :class:`~pinavoid.safety.SafetyFilter` calls this when it is
    made, and ``pinavoid warm-up`` makes one (:data:`pinavoid.experiments.warm.SCENES`)."""
    nv, k = 3, 2
    J6 = np.asfortranarray(np.vstack([np.eye(3), np.eye(3)]))
    v, m = np.zeros(nv), np.ones((2, nv))
    H = np.eye(nv)
    points = np.zeros((k, 3))
    index, flags = np.zeros(k, dtype=np.int64), np.zeros(2, dtype=np.bool_)
    limits = np.vstack((v - 1.0, v + 1.0, v + 1.0, v + 1.0, v + 1.0))
    rows = np.arange(nv, dtype=np.int64)
    params = np.array([0.15, 0.01, 20.0, 0.001])
    vectors, P, A, bounds = np.zeros((4, nv)), np.zeros((nv, nv)), np.zeros((nv + k, nv)), np.zeros((2, 2 * nv + k))
    rates = np.zeros((2, k))
    prepare(J6, J6, v, v, H, H, v, v, np.full(k, 0.1), points, points, points + 1.0, np.zeros((k, 3, nv)), points,
            points, index, m, m, flags, limits, rows, rows, params, vectors, P, A, bounds, rates, index)  # fmt: skip
    P, f, A, lower, _ = penalty_problem(H, v, v, A[nv:], bounds[1, 2 * nv :], v - 1.0, v + 1.0, v + 1.0, rows, rows,
                                        np.ones(4))  # fmt: skip
    exact(H, lower, 0, np.ones(4))
    finish(H, v, v, f, lower, nv, k, v + 1.0, rows, np.zeros(nv), np.zeros(nv))
