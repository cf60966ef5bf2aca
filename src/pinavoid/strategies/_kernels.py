"""Compiled kernels of the strategies, the one place their arithmetic lives (both loops call them): the force
strategy (Eq. 9 and 16) and its damping; the velocity strategies' φ̇ (Eq. 5, 7, 14) with their damped
pseudoinverses and J# (Eq. 1); the tactile skin's law and its memory (:func:`tactile_null_velocities`). Their NumPy
oracles are in tests/test_kernels.py, tests/test_velocity.py and tests/test_tactile_compiled.py."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .._jit import matmul, matmul_bt, matvec, spd_inverse, warms_up


@njit(cache=True, error_model="numpy")
def force_torques(
    distances: np.ndarray, normals: np.ndarray, jacobians: np.ndarray, Ks: float, Kprox: np.ndarray, p: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """Eq. 9 and 16: F_i = −K_s (K_prox,i − d_i)^p n_i (0 beyond K_prox,i), τ_o = Σ J_F,iᵀ F_i, and max ‖F_i‖.

    ``Kprox`` holds each point's critical distance [m] (the pair set's, by pair kind), shape (k,).
    """
    k, n = jacobians.shape[0], jacobians.shape[2]
    forces = np.zeros((k, 3))
    tau = np.zeros(n)
    largest = 0.0
    for i in range(k):
        gap = Kprox[i] - distances[i]
        if gap <= 0.0:
            continue
        magnitude = Ks * gap**p
        largest = max(largest, magnitude)
        for r in range(3):
            f = -magnitude * normals[i, r]
            forces[i, r] = f
            for c in range(n):
                tau[c] += jacobians[i, r, c] * f
    return tau, forces, largest


@njit(cache=True, error_model="numpy")
def force_damping(distances: np.ndarray, normals: np.ndarray, jacobians: np.ndarray, Kprox: np.ndarray,
                  dq: np.ndarray, other_velocities: np.ndarray, Kd: float, forces: np.ndarray,
                  tau: np.ndarray) -> float:  # fmt: skip
    """The force strategy's damping (K_d > 0), added in place to ``forces`` (k, 3) and ``tau`` (n,): F_d = K_d ḋ n
    on each point inside K_prox whose gap closes, ḋ = nᵀ(v₂ − J_F q̇) < 0 (v₂: ``other_velocities``, the
    obstacle's velocity at its nearest point, zeros where static). Returns the largest ‖F_i‖ after it [N]."""
    k, n = jacobians.shape[0], jacobians.shape[2]
    largest = 0.0
    for i in range(k):
        speed = 0.0
        for r in range(3):
            jq = 0.0
            for c in range(n):
                jq += jacobians[i, r, c] * dq[c]
            speed += normals[i, r] * (other_velocities[i, r] - jq)
        damp = Kd * speed if distances[i] < Kprox[i] and speed < 0.0 else 0.0
        norm = 0.0
        for r in range(3):
            f = damp * normals[i, r]
            forces[i, r] += f
            norm += forces[i, r] * forces[i, r]
            for c in range(n):
                tau[c] += jacobians[i, r, c] * f
        largest = max(largest, math.sqrt(norm))
    return largest


#: relative threshold below which a singular value is structural (e.g. the z row of a planar arm's J_F): neither
#: inverted nor reported
STRUCTURAL = 1e-9
#: the velocity strategies' methods: Eq. 5 (Maciejewski & Klein) and Eq. 7
MK, PINV = 0, 1


@njit(cache=True, error_model="numpy")
def dls_pinv(A: np.ndarray, damping: float) -> tuple[np.ndarray, float]:
    """Damped least-squares pseudoinverse A# = V diag(σ/(σ² + λ²)) Uᵀ of ``A`` (r, c), shape (c, r), and its
    smallest non-structural singular value (NaN when ``A`` is zero). λ = ``damping`` (0: Moore–Penrose)."""
    r, c = A.shape
    out = np.zeros((c, r))
    U, sigma, Vt = np.linalg.svd(np.ascontiguousarray(A), full_matrices=False)
    top = sigma[0] if sigma.size else 0.0
    if not top > 0.0:
        return out, np.nan
    smallest = np.inf
    for i in range(sigma.size):
        s = sigma[i]
        if not s > STRUCTURAL * top:
            continue
        smallest = min(smallest, s)
        w = s / (s * s + damping * damping)
        for a in range(c):
            va = Vt[i, a] * w
            for b in range(r):
                out[a, b] += va * U[b, i]
    return out, smallest


@njit(cache=True, error_model="numpy")
def generalized_inverse(J: np.ndarray, H_inv: np.ndarray, consistent: bool) -> tuple[np.ndarray, bool]:
    """J# of Eq. 1 (n, m): the dynamically consistent J̄ = H⁻¹Jᵀ(JH⁻¹Jᵀ)⁻¹ (``consistent``) or the Moore–Penrose
    J⁺ = Jᵀ(JJᵀ)⁻¹, and whether JWJᵀ was invertible (False: the matrix returned is meaningless)."""
    B = matmul_bt(H_inv, J) if consistent else np.ascontiguousarray(J.T)  # W Jᵀ, (n, m)
    inverse, det = spd_inverse(matmul(J, B))
    if not (det > 0.0 and math.isfinite(det)):
        return B, False
    return matmul(B, inverse), True


@njit(cache=True, error_model="numpy")
def avoidance_speed(distance: float, Kprox: float, v_max: float) -> tuple[float, float]:
    """(‖ẋ_o‖ [m/s], α_h [-]) at the signed distance ``distance`` [m]: v_max s and 3s² − 2s³, s = clip((K_prox −
    d)/K_prox, 0, 1)."""
    s = min(max((Kprox - distance) / Kprox, 0.0), 1.0)
    return v_max * s, s * s * (3.0 - 2.0 * s)


@njit(cache=True, error_model="numpy")
def null_projector(J: np.ndarray, J_inv: np.ndarray) -> np.ndarray:
    """N = I − J# J (n, n)."""
    N = matmul(J_inv, J)
    for a in range(N.shape[0]):
        for b in range(N.shape[1]):
            N[a, b] = (1.0 if a == b else 0.0) - N[a, b]
    return N


@njit(cache=True, error_model="numpy")
def mk_null_velocity(J_F: np.ndarray, N: np.ndarray, J_inv: np.ndarray, xe_dot: np.ndarray, xo_dot: np.ndarray,
                     damping: float) -> tuple[np.ndarray, float]:  # fmt: skip
    """Eq. 5 (Maciejewski & Klein): φ̇ = [J_F N]# (ẋ_o − J_F J# ẋ_e) (n,), and σ_min of J_F N."""
    A_inv, sigma = dls_pinv(matmul(J_F, N), damping)
    rhs = xo_dot - matvec(J_F, matvec(J_inv, xe_dot))
    return matvec(A_inv, rhs), sigma


@njit(cache=True, error_model="numpy")
def velocity_null_velocities(method: int, consistent: bool, J: np.ndarray, H_inv: np.ndarray, xe_dot: np.ndarray,
                             distances: np.ndarray, normals: np.ndarray, jacobians: np.ndarray, Kprox: np.ndarray,
                             other_velocities: np.ndarray, v_max: float, damping: float,
                             phi: np.ndarray) -> tuple[bool, float, float]:  # fmt: skip
    """The velocity strategies' φ̇ = Σ_i α_h(d_i) φ̇_i (Eq. 14) into ``phi`` (n,), φ̇_i from Eq. 5 (``method`` =
    :data:`MK`) or Eq. 7 (:data:`PINV`) with ẋ_o,i = −v_max s(d_i) n_i plus a moving obstacle's approach speed
    min(n_iᵀv₂, 0) n_i (``other_velocities``: zeros for static ones). Returns (whether J W Jᵀ was invertible, the
    largest ‖ẋ_o,i‖ [m/s], the smallest non-structural singular value of the inverted matrices, NaN if none)."""
    k, n = jacobians.shape[0], phi.shape[0]
    for c in range(n):
        phi[c] = 0.0
    largest, smallest = 0.0, np.inf
    if k == 0:
        return True, 0.0, np.nan
    J_inv, N = np.empty((n, J.shape[0])), np.empty((n, n))
    if method == MK:
        J_inv, ok = generalized_inverse(J, H_inv, consistent)
        if not ok:
            return False, 0.0, np.nan
        N = null_projector(J, J_inv)
    xo = np.empty(3)
    for i in range(k):
        speed, alpha = avoidance_speed(distances[i], Kprox[i], v_max)
        approach = 0.0
        for r in range(3):
            approach += normals[i, r] * other_velocities[i, r]
        approach = min(approach, 0.0)
        norm = 0.0
        for r in range(3):
            xo[r] = -speed * normals[i, r] + approach * normals[i, r]
            norm += xo[r] * xo[r]
        largest = max(largest, math.sqrt(norm))
        J_F = np.ascontiguousarray(jacobians[i])
        if method == MK:
            phi_i, sigma = mk_null_velocity(J_F, N, J_inv, xe_dot, xo, damping)
        else:
            A_inv, sigma = dls_pinv(J_F, damping)
            phi_i = matvec(A_inv, xo)
        if sigma == sigma:
            smallest = min(smallest, sigma)
        for c in range(n):
            phi[c] += alpha * phi_i[c]
    return True, largest, smallest if smallest < np.inf else np.nan


#: how many touched pairs a tactile term remembers at once: a new touch finding every slot taken by a pair still
#: remembered (touched, held or decaying) is not remembered and does not act, its steps counted in the header's
#: :data:`DROPPED`, until a slot frees (a released pair whose speed has decayed away)
TACTILE_CAPACITY = 16
#: the columns of a tactile memory (a float64 array of shape (1 + TACTILE_CAPACITY, TACTILE_WIDTH)): row 0 is its
#: header, each other row (a slot) one remembered pair
TACTILE_WIDTH = 16  # (terms.MEMORY_WIDTH: the kernels import no module above them)
#: the header's columns: the last step's time [s] (NaN: none since the reset), the touches not remembered (the
#: memory full) [steps], the next step's time [s] if the compiled step was told it (NaN: one period after the last)
#: (LAST_T and NEXT_T: terms.LAST_T and terms.NEXT_T, every memory's)
LAST_T, DROPPED, NEXT_T = 0, 1, 2
#: a slot's columns: its pair (−1: free), the contact's start [s] (a later touch starts earlier by the speed it
#: still has), its release [s] (NaN: in contact), the speed reached at the release [m/s], the last normal n (world,
#: 3), the touched link's joint and the touched point in its frame (3), the second link's joint (−1: an obstacle)
#: and its point in that frame (3)
PAIR, BEGAN, RELEASED, REACHED, NORMAL, JOINT1, LOCAL1, JOINT2, LOCAL2 = 0, 1, 2, 3, 4, 7, 8, 11, 12
#: below this speed [m/s] a released pair is forgotten
FORGOTTEN = 1e-9


def tactile_memory() -> np.ndarray:
    """An empty tactile memory (nothing remembered, no step yet)."""
    memory = np.zeros((1 + TACTILE_CAPACITY, TACTILE_WIDTH))
    tactile_reset(memory)
    return memory


def tactile_reset(memory: np.ndarray) -> None:
    """Forget everything, in place (the array a term table holds stays the same)."""
    memory[:] = 0.0
    memory[0, LAST_T] = memory[0, NEXT_T] = np.nan
    memory[1:, PAIR] = -1.0
    memory[1:, RELEASED] = np.nan


@njit(cache=True, error_model="numpy")
def tactile_speed(touched_for: float, released_for: float, reached: float, rate: float, cap: float, hold: float,
                  decay: float) -> float:  # fmt: skip
    """The avoidance speed [m/s] of a point touched for ``touched_for`` [s] (while in contact: ``released_for`` is
    NaN) or released ``released_for`` [s] ago at the speed ``reached`` [m/s]: min(rate t, cap) in contact, then
    held for ``hold`` [s], then decaying with the time constant ``decay`` [s] (0: gone after the hold)."""
    if released_for != released_for:
        return min(rate * touched_for, cap)
    if released_for <= hold:
        return reached
    return reached * math.exp(-(released_for - hold) / decay) if decay > 0.0 else 0.0


@njit(cache=True, error_model="numpy")
def _slot_speed(memory: np.ndarray, s: int, t: float, law: tuple) -> float:
    """The speed [m/s] of slot ``s`` at ``t`` [s]."""
    rate, cap, hold, decay = law[1], law[2], law[3], law[4]
    released = memory[s, RELEASED]
    if released != released:
        return tactile_speed(t - memory[s, BEGAN], np.nan, 0.0, rate, cap, hold, decay)
    return tactile_speed(0.0, t - released, memory[s, REACHED], rate, cap, hold, decay)


@njit(cache=True, error_model="numpy")
def _fix_to_link(memory: np.ndarray, s: int, column: int, joint: int, point: np.ndarray, oR: np.ndarray,
                 op: np.ndarray) -> None:  # fmt: skip
    """Slot ``s``'s ``joint`` and the world ``point`` in that joint's frame, Rᵀ(p − o), from ``column`` on."""
    memory[s, column] = joint
    for a in range(3):
        memory[s, column + 1 + a] = (oR[joint, 0, a] * (point[0] - op[joint, 0]) + oR[joint, 1, a] * (point[1] -
                                     op[joint, 1]) + oR[joint, 2, a] * (point[2] - op[joint, 2]))  # fmt: skip


@njit(cache=True, error_model="numpy")
def tactile_remember(t: float, law: tuple, memory: np.ndarray, points: tuple, oR: np.ndarray, op: np.ndarray) -> None:
    """The skin's memory at ``t`` [s], in place: each pair with a point below the skin (``law[0]``) is touched (a
    new touch starts from the speed it still has), its normal and point(s) remembered fixed to their links; a pair
    remembered in contact and not touched now is released at the speed it reached.

    ``law``: (skin [m], rate [m/s²], cap [m/s], hold [s], decay [s], …). ``points``: the kind's critical points (d
    (k,), n (k, 3), their pairs (k,), p₁ and p₂ (k, 3) world, each pair's joints (k, 2), −1: an obstacle). ``oR``,
    ``op``: the joints' world placements (N, 3, 3), (N, 3)."""
    skin, rate = law[0], law[1]
    distances, normals, pairs, p_robot, p_other, joints = points
    slots = memory.shape[0]
    touched = np.zeros(slots, dtype=np.bool_)
    for i in range(distances.shape[0]):
        if not distances[i] < skin:
            continue
        s, free = -1, -1
        for r in range(1, slots):
            if memory[r, PAIR] == pairs[i]:
                s = r
                break
            if free < 0 and memory[r, PAIR] < 0.0:
                free = r
        if s < 0 or memory[s, RELEASED] == memory[s, RELEASED]:  # a new touch: from the speed it still has
            began = t
            if s < 0:
                if free < 0:  # the memory is full: this touch is not remembered
                    memory[0, DROPPED] += 1.0
                    continue
                s = free
            else:
                began = t - _slot_speed(memory, s, t, law) / rate
            memory[s, PAIR], memory[s, BEGAN], memory[s, RELEASED], memory[s, REACHED] = pairs[i], began, np.nan, 0.0
        for a in range(3):
            memory[s, NORMAL + a] = normals[i, a]
        _fix_to_link(memory, s, JOINT1, joints[i, 0], p_robot[i], oR, op)
        if joints[i, 1] >= 0:
            _fix_to_link(memory, s, JOINT2, joints[i, 1], p_other[i], oR, op)
        else:
            memory[s, JOINT2] = -1.0
        touched[s] = True
    for s in range(1, slots):
        if memory[s, PAIR] >= 0.0 and not touched[s] and memory[s, RELEASED] != memory[s, RELEASED]:
            memory[s, REACHED] = _slot_speed(memory, s, t, law)  # released now: the speed reached is kept
            memory[s, RELEASED] = t
    memory[0, LAST_T], memory[0, NEXT_T] = t, np.nan


@njit(cache=True, error_model="numpy")
def _remembered_jacobian(memory: np.ndarray, s: int, oR: np.ndarray, op: np.ndarray, J_world: np.ndarray,
                         support: np.ndarray) -> np.ndarray:  # fmt: skip
    """J_F (3, n) at slot ``s``'s point(s), carried by their links: J(p₁), or J(p₁) − J(p₂) for a robot–robot pair,
    J(p) = m ⊙ (J_v + J_ω × p) from the WORLD joint Jacobians ``J_world`` (6, n) and ``support`` (N, n): the columns
    moving each joint's body."""
    n = J_world.shape[1]
    J_F = np.zeros((3, n))
    p = np.empty(3)
    for column, sign in ((JOINT1, 1.0), (JOINT2, -1.0)):
        joint = int(memory[s, column])
        if joint < 0:
            continue
        for a in range(3):
            p[a] = (op[joint, a] + oR[joint, a, 0] * memory[s, column + 1] + oR[joint, a, 1] * memory[s, column + 2]
                    + oR[joint, a, 2] * memory[s, column + 3])  # fmt: skip
        for c in range(n):
            m = support[joint, c] * sign
            if m == 0.0:
                continue
            w0, w1, w2 = J_world[3, c], J_world[4, c], J_world[5, c]
            J_F[0, c] += m * (J_world[0, c] + w1 * p[2] - w2 * p[1])
            J_F[1, c] += m * (J_world[1, c] + w2 * p[0] - w0 * p[2])
            J_F[2, c] += m * (J_world[2, c] + w0 * p[1] - w1 * p[0])
    return J_F


@njit(cache=True, error_model="numpy")
def tactile_null_velocities(t: float, law: tuple, memory: np.ndarray, points: tuple, placements: tuple,
                            J: np.ndarray, H_inv: np.ndarray, xe_dot: np.ndarray,
                            phi: np.ndarray) -> tuple[bool, float]:  # fmt: skip
    """The tactile skin's φ̇ = Σ_s [J_F,s N]#(ẋ_o,s − J_F,s J# ẋ_e) (Eq. 5) into ``phi`` (n,) at ``t`` [s], over the
    pairs it remembers (:func:`tactile_remember` first, in place), ẋ_o,s = −v_s n_s with v_s the pair's speed
    (:func:`tactile_speed`), J_F,s at its point(s) carried by their links; a released pair whose speed fell below
    :data:`FORGOTTEN` is forgotten. Returns (whether J W Jᵀ was invertible, the largest v_s [m/s]).

    ``law``: (skin [m], rate [m/s²], cap [m/s], hold [s], decay [s], damping λ [m], whether J# is the dynamically
    consistent one). ``placements``: (oR, op, the WORLD joint Jacobians (6, n), the joints' support masks (N, n))."""
    oR, op, J_world, support = placements
    tactile_remember(t, law, memory, points, oR, op)
    n, slots = phi.shape[0], memory.shape[0]
    for c in range(n):
        phi[c] = 0.0
    speeds = np.zeros(slots)
    largest = 0.0
    for s in range(1, slots):
        if memory[s, PAIR] < 0.0:
            continue
        v = _slot_speed(memory, s, t, law)
        if v > FORGOTTEN:
            speeds[s] = v
            largest = max(largest, v)
        elif memory[s, RELEASED] == memory[s, RELEASED]:  # released and decayed away
            memory[s, PAIR], memory[s, RELEASED] = -1.0, np.nan
    if largest == 0.0:
        return True, 0.0
    J_inv, ok = generalized_inverse(J, H_inv, law[6])
    if not ok:
        return False, largest
    N = null_projector(J, J_inv)
    xo = np.empty(3)
    for s in range(1, slots):
        if speeds[s] == 0.0:
            continue
        for a in range(3):
            xo[a] = -speeds[s] * memory[s, NORMAL + a]
        J_F = _remembered_jacobian(memory, s, oR, op, J_world, support)
        phi_s, _ = mk_null_velocity(J_F, N, J_inv, xe_dot, xo, law[5])
        for c in range(n):
            phi[c] += phi_s[c]
    return True, largest


@warms_up
def _warm() -> None:
    d, n, J, kp = np.zeros(1), np.zeros((1, 3)), np.zeros((1, 3, 3)), np.full(1, 0.2)
    force_torques(d, n, J, 1.0, kp, 1.0)
    force_damping(d, n, J, kp, np.zeros(3), np.zeros((1, 3)), 1.0, np.zeros((1, 3)), np.zeros(3))
    task, H_inv = np.ones((2, 3)), np.eye(3)
    for method in (MK, PINV):
        velocity_null_velocities(method, True, task, H_inv, np.zeros(2), d, n, J, kp, np.zeros((1, 3)), 0.1, 0.0,
                                 np.zeros(3))  # fmt: skip
    generalized_inverse(task, H_inv, False)
    law = (0.002, 5.0, 1.0, 0.1, 0.2, 0.05, True)
    pairs, joints = np.zeros(1, dtype=np.int64), np.array([[1, -1]], dtype=np.int64)
    oR, op = np.zeros((2, 3, 3)), np.zeros((2, 3))
    oR[:, 0, 0] = oR[:, 1, 1] = oR[:, 2, 2] = 1.0
    tactile_null_velocities(0.0, law, tactile_memory(), (d, n, pairs, n, n, joints),
                            (oR, op, np.zeros((6, 3)), np.zeros((2, 3))), task, H_inv, np.zeros(2),
                            np.zeros(3))  # fmt: skip
