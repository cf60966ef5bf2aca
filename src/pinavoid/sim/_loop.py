"""The compiled closed loop of :mod:`pinavoid.sim.fused`: whole control steps in one compiled call.

One step is the simulator's (:meth:`pinavoid.sim.Simulation.run`), in the same order and through the same kernels:
the state's dynamic terms (``dynamics._kernels.state_terms``); the distances of every sphere/capsule pair in closed
form (coal's to 1e-15, tests/test_fused.py); the critical points' Jacobians (``distance._kernels.point_jacobians``);
the task of Eq. 12 (``tasks._kernels.task_acceleration``) on the task frame's LOCAL_WORLD_ALIGNED Jacobian and its
rate (:func:`frame_jacobians`, Pinocchio's to 1e-12); the manipulability gradient of Eq. 17
(``tasks._kernels.manipulability_terms``); the artificial forces of Eq. 9 and 16
(``strategies._kernels.force_torques``); Eq. 15 (``control._kernels.priority_torques``); the plant's step
(``dynamics._kernels.rk4`` or ``semi_implicit_euler``). Each step's row of the log goes where the simulator puts it.

Tables (built by :class:`pinavoid.sim.fused.FusedLoop`):

* ``G`` (geometries, 15): the parent joint (0: the world), the placement in its frame (rotation 1:10 row-major,
  translation 10:13), the half-length of the segment (13; 0 for a sphere) and the radius (14) of every geometry.
* ``pairs`` (pairs, 2): the geometries of every pair (robot–obstacle pairs first, then robot–robot), the first one
  the robot's link (the normal points from it to the second, as coal's).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .._jit import matmul_bt, spd_inverse
from ..control._kernels import priority_torques
from ..distance._kernels import point_jacobians
from ..dynamics._kernels import _motion, rk4, semi_implicit_euler, state_terms
from ..strategies._kernels import force_torques
from ..tasks._kernels import manipulability_terms, task_acceleration

#: kernel statuses: every step done; the kinetic energy above its bound; no joint moves the task frame (JH⁻¹Jᵀ
#: singular); a non-finite torque; a non-finite state after the step; more critical points than the log's columns
OK, ENERGY, SINGULAR, TORQUE, STATE, WIDEN = 0, 1, 2, 3, 4, 5
#: columns of the geometry table G
JOINT, ROTATION, TRANSLATION, HALF, RADIUS = 0, 1, 10, 13, 14
#: the integrators (``sim.integrator``)
RK4, EULER = 0, 1


@njit(cache=True, error_model="numpy")
def place(G: np.ndarray, oR: np.ndarray, op: np.ndarray, ends: np.ndarray) -> None:
    """The world segment of every geometry (its axis is its local z, as coal's capsule) into ``ends`` (g, 2, 3)."""
    for g in range(G.shape[0]):
        j = int(G[g, JOINT])
        for a in range(3):
            c = op[j, a]
            z = 0.0
            for b in range(3):
                c += oR[j, a, b] * G[g, TRANSLATION + b]
                z += oR[j, a, b] * G[g, ROTATION + 3 * b + 2]
            half = G[g, HALF]
            ends[g, 0, a] = c - half * z
            ends[g, 1, a] = c + half * z


@njit(cache=True, error_model="numpy")
def pair_distance(ends: np.ndarray, G: np.ndarray, first: int, second: int, out: np.ndarray) -> float:
    """Signed distance [m] of two geometries at least one of which is a sphere (a segment of length 0), and into
    ``out`` (3, 3) the nearest point on the first, on the second and the unit normal from the first to the second
    (coal's: inside each other the points are where each surface is deepest in the other)."""
    point_first = G[first, HALF] == 0.0  # the sphere's centre against the other's segment
    seg, centre = (second, first) if point_first else (first, second)
    ax, ay, az = ends[seg, 0, 0], ends[seg, 0, 1], ends[seg, 0, 2]
    ux, uy, uz = ends[seg, 1, 0] - ax, ends[seg, 1, 1] - ay, ends[seg, 1, 2] - az
    cx, cy, cz = ends[centre, 0, 0], ends[centre, 0, 1], ends[centre, 0, 2]
    length2 = ux * ux + uy * uy + uz * uz
    s = 0.0
    if length2 > 0.0:
        s = min(max(((cx - ax) * ux + (cy - ay) * uy + (cz - az) * uz) / length2, 0.0), 1.0)
    nx, ny, nz = ax + s * ux, ay + s * uy, az + s * uz  # the segment's nearest point
    if point_first:  # from the first (the centre) to the second (the segment)
        dx, dy, dz = nx - cx, ny - cy, nz - cz
        p1x, p1y, p1z, p2x, p2y, p2z = cx, cy, cz, nx, ny, nz
    else:
        dx, dy, dz = cx - nx, cy - ny, cz - nz
        p1x, p1y, p1z, p2x, p2y, p2z = nx, ny, nz, cx, cy, cz
    gap = math.sqrt(dx * dx + dy * dy + dz * dz)
    dx, dy, dz = dx / gap, dy / gap, dz / gap
    r1, r2 = G[first, RADIUS], G[second, RADIUS]
    out[0, 0], out[0, 1], out[0, 2] = p1x + r1 * dx, p1y + r1 * dy, p1z + r1 * dz
    out[1, 0], out[1, 1], out[1, 2] = p2x - r2 * dx, p2y - r2 * dy, p2z - r2 * dz
    out[2, 0], out[2, 1], out[2, 2] = dx, dy, dz
    return gap - r1 - r2


@njit(cache=True, error_model="numpy")
def frame_jacobians(P: np.ndarray, joint: int, frame: np.ndarray, op: np.ndarray, oR: np.ndarray, S: np.ndarray,
                    v: np.ndarray, Sd: np.ndarray, x: np.ndarray, J6: np.ndarray, dJ6: np.ndarray) -> None:  # fmt: skip
    """The world position ``x`` of a frame fixed to ``joint`` at ``frame`` (its translation in the joint frame), its
    LOCAL_WORLD_ALIGNED Jacobian J6 (6, n) and J̇6 (Pinocchio's ``getFrameJacobian`` and
    ``getFrameJacobianTimeVariation``): columns S_v + S_ω × x and Ṡ_v + Ṡ_ω × x + S_ω × ẋ of the joints supporting
    it."""
    for a in range(3):
        x[a] = op[joint, a] + oR[joint, a, 0] * frame[0] + oR[joint, a, 1] * frame[1] + oR[joint, a, 2] * frame[2]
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
def run_steps(
    P: np.ndarray, T: np.ndarray, G: np.ndarray, pairs: np.ndarray, kinds: np.ndarray, kprox: np.ndarray,
    masks: np.ndarray, other_masks: np.ndarray, relative: np.ndarray, frame: np.ndarray, ints: np.ndarray,
    reals: np.ndarray, rows: np.ndarray, Kp: np.ndarray, Kv: np.ndarray, Kn: np.ndarray, friction: np.ndarray,
    plant_friction: np.ndarray, effort: np.ndarray, before: np.ndarray, q: np.ndarray, dq: np.ndarray,
    start: int, stop: int, xd: np.ndarray, xd_dot: np.ndarray, xd_ddot: np.ndarray, log_q: np.ndarray,
    log_dq: np.ndarray, log_x: np.ndarray, log_phi: np.ndarray, log_pairs: np.ndarray, log_critical: np.ndarray,
    scalars: np.ndarray, terms: np.ndarray, log_gradient: np.ndarray, log_obstacle: np.ndarray,
    log_self: np.ndarray,
) -> tuple[int, int]:  # fmt: skip
    """Steps of rows ``start`` .. ``stop − 1`` of the log from (``q``, ``dq``) (updated in place to the state after
    the last step done); returns (status, the row it stopped at: ``stop`` when OK; the row of the failed step
    otherwise, written up to its failure).

    ``ints``: (the task frame's joint, task rows m, position rows p, manipulability term (1/0), obstacle force term,
    self-collision force term, robot–obstacle pairs, integrator, substeps). ``reals``: (K_m, the manipulability's ε,
    the controller's ε, K_s and p of the obstacle forces, of the self-collision forces, the kinetic energy bound,
    the integration step h). The logs are the simulator's arrays (rows of the buffer); ``log_gradient``,
    ``log_obstacle``, ``log_self``: each term's value (ignored without it).
    """
    n, N = q.shape[0], P.shape[0]
    joint, m, p, has_manipulability = ints[0], ints[1], ints[2], ints[3]
    has_obstacle, has_self, n_obstacle_pairs, integrator, substeps = ints[4], ints[5], ints[6], ints[7], ints[8]
    Km, singular_m, singular, Ks_o, p_o = reals[0], reals[1], reals[2], reals[3], reals[4]
    Ks_s, p_s, max_energy, h = reals[5], reals[6], reals[7], reals[8]
    count = pairs.shape[0]
    st = np.empty((3 * n + 1, n))
    oR, op = np.empty((N, 3, 3)), np.empty((N, 3))
    S, v, Sd, Y = np.empty((N, 6)), np.empty((N, 6)), np.empty((N, 6)), np.empty((N, 6, 6))
    ends = np.empty((G.shape[0], 2, 3))
    values = np.empty(count)
    nearest = np.empty((count, 3, 3))
    near = np.empty(count, dtype=np.int64)
    x = np.empty(3)
    J6, dJ6, J_world = np.empty((6, n)), np.empty((6, n)), np.empty((6, n))
    J, dJ = np.empty((m, n)), np.empty((m, n))
    e, xc, a, dx = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    zero = np.zeros(n)
    tau_o = np.empty(n)
    applied = np.empty(n)
    state = np.empty((2, n))
    width = log_pairs.shape[1]
    for j in range(start, stop):
        energy = state_terms(P, T, q, dq, st)
        if not energy <= max_energy:
            scalars[j, 9] = energy
            return ENERGY, j
        H, H_inv, C, nle = st[:n], st[n : 2 * n], st[2 * n : 3 * n], st[3 * n]
        _motion(P, T, q, dq, oR, op, S, v, Sd, Y)
        place(G, oR, op, ends)
        # every pair within its K_prox, and each kind's smallest distance: a pair whose bounding spheres are farther
        # apart than both is not computed
        best_o, best_s, k = np.inf, np.inf, 0
        for sweep in range(2):
            for i in range(count):
                if sweep == 1 and values[i] == values[i]:  # computed in the first sweep
                    continue
                f, s = pairs[i, 0], pairs[i, 1]
                best = best_o if i < n_obstacle_pairs else best_s
                gx = 0.5 * (ends[f, 0, 0] + ends[f, 1, 0] - ends[s, 0, 0] - ends[s, 1, 0])
                gy = 0.5 * (ends[f, 0, 1] + ends[f, 1, 1] - ends[s, 0, 1] - ends[s, 1, 1])
                gz = 0.5 * (ends[f, 0, 2] + ends[f, 1, 2] - ends[s, 0, 2] - ends[s, 1, 2])
                bound = math.sqrt(gx * gx + gy * gy + gz * gz) - G[f, HALF] - G[f, RADIUS] - G[s, HALF] - G[s, RADIUS]
                bound -= 1e-9 * (1.0 + abs(bound))  # below the distance whatever the rounding
                if bound >= kprox[i] and (sweep == 0 or bound >= best):
                    values[i] = np.nan
                    continue
                d = pair_distance(ends, G, f, s, nearest[i])
                values[i] = d
                if i < n_obstacle_pairs:
                    best_o = min(best_o, d)
                else:
                    best_s = min(best_s, d)
        for i in range(count):
            if values[i] < kprox[i]:
                near[k] = i
                k += 1
        if k > width:
            return WIDEN, j
        critical = near[:k]
        n_obs = 0
        for c in range(k):
            if critical[c] < n_obstacle_pairs:
                n_obs += 1
        p_robot, p_other = np.empty((k, 3)), np.empty((k, 3))
        normals, distances, kp = np.empty((k, 3)), np.empty(k), np.empty(k)
        for c in range(k):
            i = critical[c]
            for r in range(3):
                p_robot[c, r] = nearest[i, 0, r]
                p_other[c, r] = nearest[i, 1, r]
                normals[c, r] = nearest[i, 2, r]
            distances[c], kp[c] = values[i], kprox[i]
        for c in range(n):
            for r in range(6):
                J_world[r, c] = S[c + 1, r]
        jacobians = point_jacobians(J_world, p_robot, p_other, masks, other_masks, relative, critical)
        # the task (Eq. 12)
        frame_jacobians(P, joint, frame, op, oR, S, v, Sd, x, J6, dJ6)
        for i in range(m):
            r = rows[i]
            for c in range(n):
                J[i, c] = J6[r, c]
                dJ[i, c] = dJ6[r, c]
            e[i] = xd[j, i] - x[r]
        task_acceleration(J, dJ, dq, e, xd_dot[j], xd_ddot[j], Kp, Kv, xc, a, dx)
        # the null-space terms (Eq. 17) and the torque terms (Eq. 9, 16)
        if has_manipulability:
            pm, phi_dot, phi_ddot = manipulability_terms(J6, dJ6, rows, before, dq, Km, singular_m)
            manipulability = pm / Km if Km > 0.0 else 0.0
        else:
            phi_dot, phi_ddot = zero, zero
            manipulability = math.sqrt(max(spd_inverse(matmul_bt(J, J))[1], 0.0))  # √det(JJᵀ)
        for c in range(n):
            tau_o[c] = 0.0
        largest = 0.0
        if has_obstacle:
            if n_obs:
                tau_obs, _, largest = force_torques(distances[:n_obs], normals[:n_obs], jacobians[:n_obs], Ks_o,
                                                    kp[:n_obs], p_o)  # fmt: skip
            else:
                tau_obs = zero
            for c in range(n):
                tau_o[c] = tau_obs[c]
                log_obstacle[j, c] = tau_obs[c]
        if has_self:
            if k > n_obs:
                tau_self, _, big = force_torques(distances[n_obs:], normals[n_obs:], jacobians[n_obs:], Ks_s,
                                                 kp[n_obs:], p_s)  # fmt: skip
                largest = max(largest, big)
            else:
                tau_self = zero
            for c in range(n):
                tau_o[c] = tau_self[c] if not has_obstacle else tau_o[c] + tau_self[c]
                log_self[j, c] = tau_self[c]
        out = terms[j]
        status = priority_torques(H, H_inv, J, dJ, C, nle, dq, dx, a, Kn, friction, phi_dot, phi_ddot, tau_o, out,
                                  singular, p)  # fmt: skip
        if not status:
            return SINGULAR, j
        damped = 1.0 if status == 2 else 0.0  # the task-space inertia was damped (the controller's DAMPED)
        # the step's row of the log
        for c in range(n):
            log_q[j, c] = q[c]
            log_dq[j, c] = dq[c]
            log_phi[j, c] = phi_dot[c]
            if has_manipulability:
                log_gradient[j, c] = phi_dot[c]
        for i in range(p):
            log_x[j, i] = x[rows[i]]
        for c in range(k):
            log_pairs[j, c] = critical[c]
            log_critical[j, c] = distances[c]
        scalars[j, 0], scalars[j, 1], scalars[j, 2], scalars[j, 3] = best_o, best_s, n_obs, k - n_obs
        scalars[j, 4], scalars[j, 5], scalars[j, 6], scalars[j, 7] = manipulability, largest, 0.0, np.nan
        scalars[j, 8], scalars[j, 9], scalars[j, 10] = damped, energy, best_o
        total = 0.0
        for c in range(n):
            total += out[0, c]
        if not math.isfinite(total):
            return TORQUE, j
        for c in range(n):
            applied[c] = min(max(out[0, c], -effort[c]), effort[c])
        if integrator == RK4:
            rk4(P, T, q, dq, applied, plant_friction, h, substeps, state)
        else:
            semi_implicit_euler(P, T, q, dq, applied, plant_friction, h, substeps, state)
        total = 0.0
        for c in range(n):
            q[c], dq[c] = state[0, c], state[1, c]
            total += q[c] + dq[c]
        if not math.isfinite(total):
            return STATE, j
    return OK, stop
