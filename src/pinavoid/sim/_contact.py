"""Compiled kernels of what the plant feels (:mod:`pinavoid.sim.contact`): the compliant contact law, a push's torque
and the plant's integrators with both added at every stage. The per-step plant (:class:`~pinavoid.sim.PlantWorld`)
calls :func:`contact_torque` and :func:`push_torque` on coal's points and Pinocchio's Jacobians; the compiled loop
(:func:`pinavoid.sim._loop.run_steps`) calls :func:`world_step`, which evaluates them on the closed-form distances of
:mod:`pinavoid.distance._pairs` and the compiled kinematics. The NumPy oracle of the law is in
tests/test_fused_contact.py.

The world's tables (:class:`pinavoid.sim.contact.CompiledWorld` builds them), one tuple:

* ``contact``: (whether there is contact, the law's parameters (k, e, c, μ, v_ε), the geometry table G, the pairs
  (p, 3), the masks of the joints moving each pair's first and second body (p, n), whether a pair is robot–robot
  (p,), the moving obstacles' geometries (m,), their planes (m, 4), each pair's index among them (p,); see
  :mod:`pinavoid.distance._pairs`).
* ``pushes``: (d, 8) start, stop [s], F [N], M [N m] of each push; its frame's joint (d,) and the frame's origin in
  that joint's frame (d, 3).
* ``stages``: the moving obstacles' motion rows at each stage time of each step (rows, s, m, 18) and those times
  (rows, s) [s]: s = 3 × substeps for ``rk4`` (t₀, t₀ + h/2, t₀ + h of each substep), substeps for ``semi-implicit-
  euler``, evaluated in Python as the per-step plant evaluates them.
* ``work``: (ends, poses, each pair's nearest points and normal (p, 3, 3), each pair's distance (p,)).
* ``logs``: the simulator's ``contact_force`` (rows, p) and ``penetration`` (rows,), written at each step's first
  stage.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .._jit import warms_up
from ..distance._kernels import point_jacobians, rigid_point_velocities
from ..distance._pairs import pair_distance, place_all
from ..dynamics._kernels import _aba, _kinematics, warm_model

#: the integrators (``sim.integrator``; :mod:`pinavoid.sim._loop`'s)
RK4, EULER = 0, 1
#: :func:`pinavoid.sim._loop.run_steps`' status of a step whose plant the caller makes (with coal's contact): a pair
#: in contact whose nearest points coincide (crossing axes, a sphere centred on a capsule's axis) has no normal but
#: the one coal chooses
PLANT_COAL = 12
#: the contact law's parameters, in that order
STIFFNESS, EXPONENT, DAMPING, FRICTION, SLIP_SPEED = 0, 1, 2, 3, 4


@njit(cache=True, error_model="numpy")
def contact_torque(J: np.ndarray, normals: np.ndarray, depth: np.ndarray, dq: np.ndarray, v_other: np.ndarray,
                   params: np.ndarray, f_n: np.ndarray, tau: np.ndarray) -> None:  # fmt: skip
    """Hunt–Crossley with regularised Coulomb friction at k points: their normal forces into ``f_n`` (k,) [N] and
    τ_c = Σ J_Fᵀ F added to ``tau`` (n,) [N m].

    ``J`` (k, 3, n): each point's J_F (relative for robot–robot pairs); ``normals`` (k, 3): unit, from the link to
    the other body; ``depth`` (k,): δ = −d > 0 [m]; ``v_other`` (k, 3): the other body's point velocity v₂ [m/s];
    ``params``: (k [N/m^e], e, c [s/m], μ, v_ε [m/s]). With v_r = J_F q̇ − v₂, δ̇ = nᵀ v_r and v_t = v_r − δ̇ n:

        f_n = max(k δ^e (1 + c δ̇), 0),  F = −f_n n − μ f_n v_t / √(‖v_t‖² + v_ε²).
    """
    k_c, e, c_d, mu, slip = params[STIFFNESS], params[EXPONENT], params[DAMPING], params[FRICTION], params[SLIP_SPEED]
    n = dq.shape[0]
    for p in range(J.shape[0]):
        v0, v1, v2 = -v_other[p, 0], -v_other[p, 1], -v_other[p, 2]
        for c in range(n):
            v0 += J[p, 0, c] * dq[c]
            v1 += J[p, 1, c] * dq[c]
            v2 += J[p, 2, c] * dq[c]
        n0, n1, n2 = normals[p, 0], normals[p, 1], normals[p, 2]
        rate = n0 * v0 + n1 * v1 + n2 * v2  # δ̇ > 0 while the link goes further in
        force = max(k_c * depth[p] ** e * (1.0 + c_d * rate), 0.0)
        f_n[p] = force
        t0, t1, t2 = v0 - rate * n0, v1 - rate * n1, v2 - rate * n2
        drag = mu * force / math.sqrt(t0 * t0 + t1 * t1 + t2 * t2 + slip * slip)
        F0, F1, F2 = -force * n0 - drag * t0, -force * n1 - drag * t1, -force * n2 - drag * t2
        for c in range(n):
            tau[c] += J[p, 0, c] * F0 + J[p, 1, c] * F1 + J[p, 2, c] * F2


@njit(cache=True, error_model="numpy")
def push_torque(J_world: np.ndarray, p: np.ndarray, push: np.ndarray, tau: np.ndarray) -> None:
    """τ_d = J_frameᵀ [F; M] added to ``tau`` (n,) [N m]: a force F [N] at the point ``p`` (world frame [m]) and a
    torque M [N m] (``push[2:5]``, ``push[5:8]``, world axes), through the WORLD Jacobian ``J_world`` (6, n) of the
    joint carrying the point (zero columns for the joints that do not move it): J_vᵀ F + J_ωᵀ (p × F + M), the
    wrench moved to the world origin (the same as LOCAL_WORLD_ALIGNED's J_frameᵀ [F; M])."""
    F0, F1, F2 = push[2], push[3], push[4]
    m0 = p[1] * F2 - p[2] * F1 + push[5]
    m1 = p[2] * F0 - p[0] * F2 + push[6]
    m2 = p[0] * F1 - p[1] * F0 + push[7]
    for c in range(tau.shape[0]):
        tau[c] += (J_world[0, c] * F0 + J_world[1, c] * F1 + J_world[2, c] * F2
                   + J_world[3, c] * m0 + J_world[4, c] * m1 + J_world[5, c] * m2)  # fmt: skip


@njit(cache=True, error_model="numpy")
def _joint_jacobian(P: np.ndarray, S: np.ndarray, joint: int, out: np.ndarray) -> None:
    """The WORLD Jacobian (6, n) of ``joint``: the motion subspaces S of it and its ancestors, zero elsewhere."""
    for r in range(6):
        for c in range(out.shape[1]):
            out[r, c] = 0.0
    a = joint
    while a > 0:
        for r in range(6):
            out[r, a - 1] = S[a, r]
        a = P[a, 0]


@njit(cache=True, error_model="numpy")
def world_torque(P: np.ndarray, T: np.ndarray, q: np.ndarray, dq: np.ndarray, world: tuple, j: int, s: int,
                 log: bool, kin: tuple, tau: np.ndarray) -> bool:  # fmt: skip
    """τ_c + τ_d [N m] at stage ``s`` of step ``j`` (q, q̇, the stage's time and the obstacles' poses then) into
    ``tau``; with ``log``, the pairs' normal forces and the deepest penetration into the step's log rows. A
    non-finite stage gives NaN (the run stops as diverged, as the per-step plant's). False (``tau`` not written): a
    pair in contact has coincident nearest points, whose normal is coal's choice."""
    _, contact, pushes, stages, work, logs = world
    on, params, G, pairs, masks, other_masks, relative, moving, planes, pair_moving = contact
    table, push_joints, push_local = pushes
    motion, times = stages
    ends, poses, nearest, values = work
    oR, op, S, J_world = kin
    n = q.shape[0]
    total = 0.0
    for c in range(n):
        tau[c] = 0.0
        total += q[c] + dq[c]
    if not math.isfinite(total):
        for c in range(n):
            tau[c] = np.nan
        return True
    _kinematics(P, T, q, oR, op, S)
    t = times[j, s]
    if on:
        place_all(G, oR, op, ends, poses, (moving, planes, motion[j], pair_moving), s)
        count = pairs.shape[0]
        touching = np.empty(count, dtype=np.int64)
        k = 0
        deepest = 0.0
        for i in range(count):
            first, second = pairs[i, 0], pairs[i, 1]
            d = pair_distance(ends, G, first, second, nearest[i])
            values[i] = d
            if d < 0.0:
                if nearest[i, 2, 0] != nearest[i, 2, 0]:
                    return False
                touching[k] = i
                k += 1
                deepest = max(deepest, -d)
        f_n = np.zeros(k)
        if k:
            critical = touching[:k]
            p_robot, p_other, normals = np.empty((k, 3)), np.empty((k, 3)), np.empty((k, 3))
            depth, v_other = np.empty(k), np.zeros((k, 3))
            for c in range(k):
                i = critical[c]
                depth[c] = -values[i]
                for r in range(3):
                    p_robot[c, r], p_other[c, r], normals[c, r] = nearest[i, 0, r], nearest[i, 1, r], nearest[i, 2, r]
            for c in range(n):
                for r in range(6):
                    J_world[r, c] = S[c + 1, r]
            J = point_jacobians(J_world, p_robot, p_other, masks, other_masks, relative, critical)
            for mi in range(moving.shape[0]):
                rows_of = np.flatnonzero(pair_moving[critical] == mi)
                if rows_of.size:
                    twist = motion[j, s, mi]
                    rigid_point_velocities(twist[12:15], twist[15:18], twist[9:12], p_other, rows_of, v_other)
            contact_torque(J, normals, depth, dq, v_other, params, f_n, tau)
        if log:
            forces, penetration = logs
            for i in range(count):
                forces[j, i] = 0.0
            for c in range(k):
                forces[j, touching[c]] = f_n[c]
            penetration[j] = deepest
    point = np.empty(3)
    for d in range(table.shape[0]):
        if table[d, 0] <= t < table[d, 1]:
            joint = push_joints[d]
            for a in range(3):
                point[a] = (op[joint, a] + oR[joint, a, 0] * push_local[d, 0] + oR[joint, a, 1] * push_local[d, 1]
                            + oR[joint, a, 2] * push_local[d, 2])  # fmt: skip
            _joint_jacobian(P, S, joint, J_world)
            push_torque(J_world, point, table[d], tau)
    return True


@njit(cache=True, error_model="numpy")
def world_step(P: np.ndarray, T: np.ndarray, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, friction: np.ndarray,
               h: float, substeps: int, integrator: int, world: tuple, j: int, out: np.ndarray) -> bool:  # fmt: skip
    """The plant's step ``j`` in its world: ``substeps`` steps of length ``h`` of q̈ = ABA(q, q̇, τ − B_v q̇ + τ_w)
    with τ held and τ_w = :func:`world_torque` at every stage (``integrator``: :data:`RK4` or :data:`EULER`, the
    per-step plant's formulas, :meth:`pinavoid.sim.Plant.step`), the state after them into ``out`` rows 0 (q) and 1
    (q̇); the contact at the first stage goes to the log. False: a stage met a contact whose normal only coal gives
    (:func:`world_torque`), ``out`` is not written and the caller makes the step (:data:`PLANT_COAL`)."""
    n, N = q.shape[0], P.shape[0]
    qc, vc = q.copy(), dq.copy()
    IA, oR, work = np.empty((N, 6, 6)), np.empty((N, 3, 3)), np.empty((9, N, 6))
    kin = (np.empty((N, 3, 3)), np.empty((N, 3)), np.empty((N, 6)), np.empty((6, n)))
    f, ts = np.empty(n), np.empty(n)
    qs, vs, a = np.empty((4, n)), np.empty((4, n)), np.empty((4, n))  # the stages' states and accelerations
    rk4 = integrator == RK4
    stages = 4 if rk4 else 1
    s6 = h / 6.0
    for i in range(substeps):
        for k in range(stages):  # RK4's stage k from stage k − 1 (its offset 0, h/2, h/2, h), or Euler's one
            offset = 0.0 if k == 0 else (0.5 * h if k < 3 else h)
            for c in range(n):
                qs[k, c] = qc[c] + offset * vs[k - 1, c] if k else qc[c]
                vs[k, c] = vc[c] + offset * a[k - 1, c] if k else vc[c]
            sample = 3 * i + (k + 1) // 2 if rk4 else i  # the world's samples: the step's start, middle, end
            if not world_torque(P, T, qs[k], vs[k], world, j, sample, i == 0 and k == 0, kin, f):
                return False
            for c in range(n):
                ts[c] = tau[c] - friction[c] * vs[k, c] + f[c]
            _aba(P, T, qs[k], vs[k], ts, a[k], IA, oR, work)
        for c in range(n):
            if rk4:
                qc[c] = qc[c] + s6 * (vs[0, c] + 2.0 * vs[1, c] + 2.0 * vs[2, c] + vs[3, c])
                vc[c] = vc[c] + s6 * (a[0, c] + 2.0 * a[1, c] + 2.0 * a[2, c] + a[3, c])
            else:
                vc[c] = vc[c] + h * a[0, c]
                qc[c] = qc[c] + h * vc[c]
    for c in range(n):
        out[0, c] = qc[c]
        out[1, c] = vc[c]
    return True


def warm_world() -> None:
    """Load (or compile) :func:`world_torque` and :func:`world_step` with the types the compiled loop calls them with
    (a world without contact: :func:`no_world`'s tables have the types of one with contact), on a two-joint chain
    with three stage times (RK4's); on a cold cache the warm-up's second process runs it (:mod:`pinavoid.warmup`)."""
    P, T = warm_model()
    world = no_world(2)
    world = (*world[:3], (np.zeros((1, 3, 0, 18)), np.zeros((1, 3))), *world[4:])
    z = np.zeros(2)
    world_step(P, T, z, z, z, z, 0.1, 1, RK4, world, 0, np.zeros((2, 2)))


def no_world(n: int) -> tuple:
    """The world tables of a plant without contact or pushes (``world_step`` is not called; the types as a world's)."""
    i8, f8 = np.int64, np.float64
    contact = (False, np.zeros(5), np.zeros((0, 23)), np.zeros((0, 3), dtype=i8), np.zeros((0, n)), np.zeros((0, n)),
               np.zeros(0, dtype=np.bool_), np.zeros(0, dtype=i8), np.zeros((0, 4)), np.zeros(0, dtype=i8))  # fmt: skip
    pushes = (np.zeros((0, 8)), np.zeros(0, dtype=i8), np.zeros((0, 3)))
    stages = (np.zeros((1, 1, 0, 18)), np.zeros((1, 1)))
    work = (np.zeros((0, 2, 3)), np.zeros((0, 4, 3)), np.zeros((0, 3, 3)), np.zeros(0, dtype=f8))
    logs = (np.zeros((1, 0)), np.zeros(1))
    return (False, contact, pushes, stages, work, logs)


@warms_up
def _warm() -> None:
    """Load (or compile) the law's kernels with the types both plants call them with, beside the second process that
    compiles the dynamics on a cold cache; :func:`world_torque` and :func:`world_step` (which call the dynamics'
    kernels) compile with the loop's step."""
    z = np.zeros(2)
    contact_torque(np.zeros((1, 3, 2)), np.zeros((1, 3)), np.zeros(1), z, np.zeros((1, 3)), np.zeros(5), np.zeros(1),
                   np.zeros(2))  # fmt: skip
    push_torque(np.zeros((6, 2)), np.zeros(3), np.zeros(8), np.zeros(2))
    _joint_jacobian(np.zeros((2, 2), dtype=np.int64), np.zeros((2, 6)), 1, np.zeros((6, 1)))
