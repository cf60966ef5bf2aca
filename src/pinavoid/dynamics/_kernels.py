"""Compiled rigid-body algorithms of a tree of 1-DoF joints, in the world frame (Featherstone's, as Pinocchio's).

Spatial vectors are Pinocchio's: a motion is (linear, angular), a force (linear, angular), both at the world origin.
The robot is two tables built by :func:`pinavoid.dynamics.compile_chain` from a ``pin.Model``:

* ``P`` (N, 2) int: for every joint ``i`` (row 0 is the universe) its parent and its kind (:data:`REVOLUTE`,
  :data:`PRISMATIC`); joint ``i`` moves coordinate ``i - 1``.
* ``T`` (N, 29) float: the joint axis in its frame (columns 0:3), the joint placement in the parent frame (rotation
  3:12 row-major, translation 12:15), the body's mass (15), centre of mass in the joint frame (16:19), rotational
  inertia about it (19:28, row-major) and the joint's armature (28); row 0 holds the gravity vector (0:3).

The oracles are Pinocchio's ``aba``, ``crba``, ``nonLinearEffects``, ``computeCoriolisMatrix`` and
``computeMinverse`` (tests/test_dynamics.py, to 1e-12 on every shipped robot).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

REVOLUTE, PRISMATIC = 0, 1
#: columns of the float table T
AXIS, ROTATION, TRANSLATION, MASS, COM, INERTIA, ARMATURE = 0, 3, 12, 15, 16, 19, 28


@njit(cache=True, error_model="numpy")
def _kinematics(P: np.ndarray, T: np.ndarray, q: np.ndarray, oR: np.ndarray, op: np.ndarray,
                S: np.ndarray) -> None:  # fmt: skip
    """World placements (oR, op) of every joint frame and the world motion subspace S (N, 6) of every joint."""
    for a in range(3):
        op[0, a] = 0.0
        for b in range(3):
            oR[0, a, b] = 1.0 if a == b else 0.0
    R0 = np.empty((3, 3))
    Rj = np.empty((3, 3))
    for i in range(1, P.shape[0]):
        par = P[i, 0]
        for a in range(3):  # the joint's placement in the world: oM_parent * M_placement
            p = op[par, a]
            for b in range(3):
                p += oR[par, a, b] * T[i, TRANSLATION + b]
                r = 0.0
                for k in range(3):
                    r += oR[par, a, k] * T[i, ROTATION + 3 * k + b]
                R0[a, b] = r
            op[i, a] = p
        ax, ay, az = T[i, AXIS], T[i, AXIS + 1], T[i, AXIS + 2]
        w0 = R0[0, 0] * ax + R0[0, 1] * ay + R0[0, 2] * az  # the axis in the world
        w1 = R0[1, 0] * ax + R0[1, 1] * ay + R0[1, 2] * az
        w2 = R0[2, 0] * ax + R0[2, 1] * ay + R0[2, 2] * az
        x = q[i - 1]
        if P[i, 1] == REVOLUTE:
            s, c = math.sin(x), math.cos(x)
            t = 1.0 - c
            # Rodrigues; a unit principal axis gives exactly cos on its diagonal and 1 on its own
            Rj[0, 0] = 1.0 if ax * ax == 1.0 else c + ax * ax * t
            Rj[1, 1] = 1.0 if ay * ay == 1.0 else c + ay * ay * t
            Rj[2, 2] = 1.0 if az * az == 1.0 else c + az * az * t
            Rj[0, 1], Rj[1, 0] = ax * ay * t - az * s, ax * ay * t + az * s
            Rj[0, 2], Rj[2, 0] = ax * az * t + ay * s, ax * az * t - ay * s
            Rj[1, 2], Rj[2, 1] = ay * az * t - ax * s, ay * az * t + ax * s
            for a in range(3):
                for b in range(3):
                    oR[i, a, b] = R0[a, 0] * Rj[0, b] + R0[a, 1] * Rj[1, b] + R0[a, 2] * Rj[2, b]
            px, py, pz = op[i, 0], op[i, 1], op[i, 2]
            S[i, 0], S[i, 1], S[i, 2] = py * w2 - pz * w1, pz * w0 - px * w2, px * w1 - py * w0  # p × ω
            S[i, 3], S[i, 4], S[i, 5] = w0, w1, w2
        else:
            for a in range(3):
                for b in range(3):
                    oR[i, a, b] = R0[a, b]
            op[i, 0] += w0 * x
            op[i, 1] += w1 * x
            op[i, 2] += w2 * x
            S[i, 0], S[i, 1], S[i, 2] = w0, w1, w2
            S[i, 3], S[i, 4], S[i, 5] = 0.0, 0.0, 0.0


@njit(cache=True, error_model="numpy")
def _world_inertia(T: np.ndarray, i: int, oR: np.ndarray, op: np.ndarray, Y: np.ndarray) -> None:
    """The 6×6 spatial inertia of body ``i`` at the world origin, in the world frame, into ``Y``:
    [[m I, −m [c]×], [m [c]×, R I_c Rᵀ − m [c]×[c]×]] with c the world centre of mass."""
    m = T[i, MASS]
    lx, ly, lz = T[i, COM], T[i, COM + 1], T[i, COM + 2]
    c0 = op[i, 0] + oR[i, 0, 0] * lx + oR[i, 0, 1] * ly + oR[i, 0, 2] * lz
    c1 = op[i, 1] + oR[i, 1, 0] * lx + oR[i, 1, 1] * ly + oR[i, 1, 2] * lz
    c2 = op[i, 2] + oR[i, 2, 0] * lx + oR[i, 2, 1] * ly + oR[i, 2, 2] * lz
    for a in range(3):  # the rotational block R I_c Rᵀ, with Y's lower-left block as scratch for R I_c
        for b in range(3):
            Y[3 + a, b] = (
                oR[i, a, 0] * T[i, INERTIA + b]
                + oR[i, a, 1] * T[i, INERTIA + 3 + b]
                + oR[i, a, 2] * T[i, INERTIA + 6 + b]
            )
    for a in range(3):
        for b in range(3):
            Y[3 + a, 3 + b] = Y[3 + a, 0] * oR[i, b, 0] + Y[3 + a, 1] * oR[i, b, 1] + Y[3 + a, 2] * oR[i, b, 2]
    mc0, mc1, mc2 = m * c0, m * c1, m * c2
    # − m [c]×[c]× = m (|c|² I − c cᵀ)
    Y[3, 3] += mc1 * c1 + mc2 * c2
    Y[4, 4] += mc0 * c0 + mc2 * c2
    Y[5, 5] += mc0 * c0 + mc1 * c1
    Y[3, 4] -= mc0 * c1
    Y[4, 3] -= mc0 * c1
    Y[3, 5] -= mc0 * c2
    Y[5, 3] -= mc0 * c2
    Y[4, 5] -= mc1 * c2
    Y[5, 4] -= mc1 * c2
    for a in range(3):
        for b in range(3):
            Y[a, b] = m if a == b else 0.0
    # m [c]× below, its transpose −m [c]× above
    Y[3, 0], Y[3, 1], Y[3, 2] = 0.0, -mc2, mc1
    Y[4, 0], Y[4, 1], Y[4, 2] = mc2, 0.0, -mc0
    Y[5, 0], Y[5, 1], Y[5, 2] = -mc1, mc0, 0.0
    Y[0, 3], Y[0, 4], Y[0, 5] = 0.0, mc2, -mc1
    Y[1, 3], Y[1, 4], Y[1, 5] = -mc2, 0.0, mc0
    Y[2, 3], Y[2, 4], Y[2, 5] = mc1, -mc0, 0.0


@njit(cache=True, error_model="numpy")
def _cross_motion(v: np.ndarray, m: np.ndarray, out: np.ndarray) -> None:
    """out = v × m (motions): (ω × m_lin + v_lin × m_ang, ω × m_ang)."""
    l0, l1, l2, w0, w1, w2 = v[0], v[1], v[2], v[3], v[4], v[5]
    out[0] = w1 * m[2] - w2 * m[1] + l1 * m[5] - l2 * m[4]
    out[1] = w2 * m[0] - w0 * m[2] + l2 * m[3] - l0 * m[5]
    out[2] = w0 * m[1] - w1 * m[0] + l0 * m[4] - l1 * m[3]
    out[3] = w1 * m[5] - w2 * m[4]
    out[4] = w2 * m[3] - w0 * m[5]
    out[5] = w0 * m[4] - w1 * m[3]


@njit(cache=True, error_model="numpy")
def _cross_force(v: np.ndarray, f: np.ndarray, out: np.ndarray) -> None:
    """out = v ×* f (motion on force): (ω × f_lin, ω × f_ang + v_lin × f_lin)."""
    l0, l1, l2, w0, w1, w2 = v[0], v[1], v[2], v[3], v[4], v[5]
    out[0] = w1 * f[2] - w2 * f[1]
    out[1] = w2 * f[0] - w0 * f[2]
    out[2] = w0 * f[1] - w1 * f[0]
    out[3] = w1 * f[5] - w2 * f[4] + l1 * f[2] - l2 * f[1]
    out[4] = w2 * f[3] - w0 * f[5] + l2 * f[0] - l0 * f[2]
    out[5] = w0 * f[4] - w1 * f[3] + l0 * f[1] - l1 * f[0]


@njit(cache=True, error_model="numpy")
def _motion(P: np.ndarray, T: np.ndarray, q: np.ndarray, dq: np.ndarray, oR: np.ndarray, op: np.ndarray,
            S: np.ndarray, v: np.ndarray, Sd: np.ndarray, Y: np.ndarray) -> None:  # fmt: skip
    """Every body's world placement (oR, op), motion subspace S, velocity v, Ṡ = v × S (Sd) and world inertia Y."""
    _kinematics(P, T, q, oR, op, S)
    for a in range(6):
        v[0, a] = 0.0
    for i in range(1, P.shape[0]):
        par, x = P[i, 0], dq[i - 1]
        for a in range(6):
            v[i, a] = v[par, a] + S[i, a] * x
        _cross_motion(v[i], S[i], Sd[i])
        _world_inertia(T, i, oR, op, Y[i])


@njit(cache=True, error_model="numpy")
def _add_minus_cross(B: np.ndarray, r: int, c: int, x0: float, x1: float, x2: float) -> None:
    """B[r:r+3, c:c+3] −= [x]× (the cross-product matrix of x)."""
    B[r, c + 1] += x2
    B[r, c + 2] -= x1
    B[r + 1, c] -= x2
    B[r + 1, c + 2] += x0
    B[r + 2, c] += x1
    B[r + 2, c + 1] -= x0


@njit(cache=True, error_model="numpy")
def aba(P: np.ndarray, T: np.ndarray, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, ddq: np.ndarray) -> None:
    """Joint accelerations q̈ = H⁻¹(τ − h − g) into ``ddq`` (the articulated-body algorithm, as ``pin.aba``)."""
    _aba(
        P, T, q, dq, tau, ddq, np.empty((P.shape[0], 6, 6)), np.empty((P.shape[0], 3, 3)), np.empty((9, P.shape[0], 6))
    )


@njit(cache=True, error_model="numpy")
def _aba(P: np.ndarray, T: np.ndarray, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, ddq: np.ndarray,
         IA: np.ndarray, oR: np.ndarray, work: np.ndarray) -> None:  # fmt: skip
    """:func:`aba` in the caller's buffers: ``IA`` (N, 6, 6), ``oR`` (N, 3, 3), ``work`` (9, N, 6)."""
    N = P.shape[0]
    S, v, c, pA, U, acc = work[0], work[1], work[2], work[3], work[4], work[5]
    op, Du, h = work[6], work[7], work[8, 0]  # op in columns 0:3 of its rows, D and u in columns 0, 1 of theirs
    _motion(P, T, q, dq, oR, op, S, v, c, IA)  # c = Ṡ for now
    for i in range(1, N):
        x = dq[i - 1]
        for a in range(6):
            c[i, a] *= x  # c = Ṡ q̇_i, the velocity-product acceleration
        for a in range(6):
            r = 0.0
            for b in range(6):
                r += IA[i, a, b] * v[i, b]
            h[a] = r
        _cross_force(v[i], h, pA[i])
    for i in range(N - 1, 0, -1):
        Ui = U[i]
        Dv, sp = T[i, ARMATURE], 0.0
        for a in range(6):
            r = 0.0
            for b in range(6):
                r += IA[i, a, b] * S[i, b]
            Ui[a] = r
        for a in range(6):
            Dv += S[i, a] * Ui[a]
            sp += S[i, a] * pA[i, a]
        ui = tau[i - 1] - sp
        Du[i, 0], Du[i, 1] = Dv, ui
        par = P[i, 0]
        if par > 0:  # the articulated inertia and bias force seen through the joint, to the parent
            inv = 1.0 / Dv
            uc = 0.0
            for a in range(6):
                uc += Ui[a] * c[i, a]
            for a in range(6):
                r = 0.0
                for b in range(6):
                    Ia = IA[i, a, b] - Ui[a] * Ui[b] * inv
                    IA[par, a, b] += Ia
                    r += IA[i, a, b] * c[i, b]
                pA[par, a] += pA[i, a] + r - Ui[a] * uc * inv + Ui[a] * ui * inv
    for a in range(3):
        acc[0, a] = -T[0, a]
        acc[0, 3 + a] = 0.0
    for i in range(1, N):
        par = P[i, 0]
        ua = 0.0
        for a in range(6):
            acc[i, a] = acc[par, a] + c[i, a]
            ua += U[i, a] * acc[i, a]
        x = (Du[i, 1] - ua) / Du[i, 0]
        ddq[i - 1] = x
        for a in range(6):
            acc[i, a] += S[i, a] * x


@njit(cache=True, error_model="numpy")
def rk4(P: np.ndarray, T: np.ndarray, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, friction: np.ndarray,
        h: float, substeps: int, out: np.ndarray) -> None:  # fmt: skip
    """``substeps`` classical Runge–Kutta steps of length ``h`` of q̈ = ABA(q, q̇, τ − B_v q̇) from (q, q̇) with τ
    held: the state after them into ``out`` rows 0 (q) and 1 (q̇). The same formulas as the plant's NumPy path."""
    n = q.shape[0]
    qc, vc = q.copy(), dq.copy()
    qs, vs, ts = np.empty(n), np.empty(n), np.empty(n)
    accq, accv, a = np.empty(n), np.empty(n), np.empty(n)
    N = P.shape[0]
    IA, oR, work = np.empty((N, 6, 6)), np.empty((N, 3, 3)), np.empty((9, N, 6))
    half = 0.5 * h
    s6 = h / 6.0
    for _ in range(substeps):
        for k in range(n):
            ts[k] = tau[k] - friction[k] * vc[k]
            accq[k], accv[k] = 0.0, 0.0
        _aba(P, T, qc, vc, ts, a, IA, oR, work)
        for stage in range(3):  # stages 2, 3, 4 at q + c v_prev, q̇ + c a_prev; weights 1, 2, 2 (then 1)
            c = h if stage == 2 else half
            weight = 1.0 if stage == 0 else 2.0
            for k in range(n):
                v = vc[k] if stage == 0 else vs[k]
                accq[k] += weight * v
                accv[k] += weight * a[k]
                qs[k] = qc[k] + c * v
                vs[k] = vc[k] + c * a[k]
                ts[k] = tau[k] - friction[k] * vs[k]
            _aba(P, T, qs, vs, ts, a, IA, oR, work)
        for k in range(n):
            qc[k] = qc[k] + s6 * (accq[k] + vs[k])
            vc[k] = vc[k] + s6 * (accv[k] + a[k])
    for k in range(n):
        out[0, k] = qc[k]
        out[1, k] = vc[k]


@njit(cache=True, error_model="numpy")
def semi_implicit_euler(P: np.ndarray, T: np.ndarray, q: np.ndarray, dq: np.ndarray, tau: np.ndarray,
                        friction: np.ndarray, h: float, substeps: int, out: np.ndarray) -> None:  # fmt: skip
    """``substeps`` symplectic Euler steps q̇ += h q̈, q += h q̇ into ``out`` rows 0 (q) and 1 (q̇)."""
    n = q.shape[0]
    qc, vc, ts, a = q.copy(), dq.copy(), np.empty(n), np.empty(n)
    N = P.shape[0]
    IA, oR, work = np.empty((N, 6, 6)), np.empty((N, 3, 3)), np.empty((9, N, 6))
    for _ in range(substeps):
        for k in range(n):
            ts[k] = tau[k] - friction[k] * vc[k]
        _aba(P, T, qc, vc, ts, a, IA, oR, work)
        for k in range(n):
            vc[k] = vc[k] + h * a[k]
            qc[k] = qc[k] + h * vc[k]
    for k in range(n):
        out[0, k] = qc[k]
        out[1, k] = vc[k]


@njit(cache=True, error_model="numpy")
def state_terms(P: np.ndarray, T: np.ndarray, q: np.ndarray, dq: np.ndarray, out: np.ndarray) -> float:
    """H (rows 0:n of ``out``), H⁻¹ (n:2n), the Coriolis matrix C (2n:3n, C q̇ = h and Ḣ = C + Cᵀ, Pinocchio's)
    and h + g (row 3n) at (q, q̇); returns the kinetic energy ½ q̇ᵀ H q̇. When H is not positive definite its
    inverse is NaN.

    Composite-body form: with Y_c, B_c summed over the subtree of joint d, entries (j, d) and (d, j) for j an
    ancestor of d are S_jᵀ Y_c S_d (H), S_jᵀ (Y_c Ṡ_d + B_c S_d) and S_dᵀ (Y_c Ṡ_j + B_c S_j) (C), with
    B = ½ (v×* Y − Y v× + (Y v)×*-as-a-map-of-v), Ṡ = v × S.
    """
    N = P.shape[0]
    oR, op, S = np.empty((N, 3, 3)), np.empty((N, 3)), np.empty((N, 6))
    v, Sd, Yc = np.empty((N, 6)), np.empty((N, 6)), np.empty((N, 6, 6))
    return _state_terms(P, T, q, dq, out, oR, op, S, v, Sd, Yc)


@njit(cache=True, error_model="numpy")
def _state_terms(P: np.ndarray, T: np.ndarray, q: np.ndarray, dq: np.ndarray, out: np.ndarray, oR: np.ndarray,
                 op: np.ndarray, S: np.ndarray, v: np.ndarray, Sd: np.ndarray, Yc: np.ndarray) -> float:  # fmt: skip
    """:func:`state_terms` in the caller's buffers, which keep the kinematics of :func:`_motion` (``oR`` … ``Sd``;
    ``Yc`` ends holding the composite inertias)."""
    N = P.shape[0]
    n = N - 1
    acc, F = np.empty((N, 6)), np.empty((N, 6))
    Bc = np.empty((N, 6, 6))
    _motion(P, T, q, dq, oR, op, S, v, Sd, Yc)  # Yc: each body's own inertia until the composites below
    Z = np.empty((6, 6))
    h, t = np.empty(6), np.empty(6)
    for a in range(3):
        acc[0, a] = -T[0, a]
        acc[0, 3 + a] = 0.0
    for i in range(1, N):
        par, x = P[i, 0], dq[i - 1]
        for a in range(6):
            acc[i, a] = acc[par, a] + Sd[i, a] * x
        Y = Yc[i]
        for a in range(6):
            r, s = 0.0, 0.0
            for b in range(6):
                r += Y[a, b] * v[i, b]
                s += Y[a, b] * acc[i, b]
            h[a], t[a] = r, s
        _cross_force(v[i], h, F[i])
        for a in range(6):
            F[i, a] += t[a]
        # Z = (v×*) Y, column by column (t as the column's buffer; h = Y v is kept for M(h) below)
        for b in range(6):
            _cross_force(v[i], Y[:, b], t)
            for a in range(6):
                Z[a, b] = t[a]
        B = Bc[i]
        for a in range(6):
            for b in range(6):
                B[a, b] = 0.5 * (Z[a, b] + Z[b, a])
        # + ½ M(h), M(h) m = m ×* h: [[0, −[f]×], [−[f]×, −[n]×]] with h = (f, n)
        _add_minus_cross(B, 0, 3, 0.5 * h[0], 0.5 * h[1], 0.5 * h[2])
        _add_minus_cross(B, 3, 0, 0.5 * h[0], 0.5 * h[1], 0.5 * h[2])
        _add_minus_cross(B, 3, 3, 0.5 * h[3], 0.5 * h[4], 0.5 * h[5])
    for i in range(N - 1, 0, -1):  # composites: the subtree's sums
        par = P[i, 0]
        if par > 0:
            for a in range(6):
                F[par, a] += F[i, a]
                for b in range(6):
                    Yc[par, a, b] += Yc[i, a, b]
                    Bc[par, a, b] += Bc[i, a, b]
    H, C = out[0:n], out[2 * n : 3 * n]
    for a in range(n):
        for b in range(n):
            H[a, b] = 0.0
            C[a, b] = 0.0
    F1, G, F2 = np.empty(6), np.empty(6), np.empty(6)
    for i in range(1, N):
        r = 0.0
        for a in range(6):
            r += S[i, a] * F[i, a]
        out[3 * n, i - 1] = r
        for a in range(6):
            f1, g, f2 = 0.0, 0.0, 0.0
            for b in range(6):
                f1 += Yc[i, a, b] * S[i, b]
                g += Yc[i, a, b] * Sd[i, b] + Bc[i, a, b] * S[i, b]
                f2 += Bc[i, b, a] * S[i, b]
            F1[a], G[a], F2[a] = f1, g, f2
        j = i
        while j > 0:
            hm, cj, ci = 0.0, 0.0, 0.0
            for a in range(6):
                hm += S[j, a] * F1[a]
                cj += S[j, a] * G[a]
                ci += F1[a] * Sd[j, a] + F2[a] * S[j, a]
            H[j - 1, i - 1] = hm
            H[i - 1, j - 1] = hm
            C[j - 1, i - 1] = cj
            if j != i:
                C[i - 1, j - 1] = ci
            j = P[j, 0]
        H[i - 1, i - 1] += T[i, ARMATURE]
    positive = _spd_inverse(H, out[n : 2 * n])
    energy = 0.0
    for a in range(n):
        r = 0.0
        for b in range(n):
            r += H[a, b] * dq[b]
        energy += dq[a] * r
    if not positive:
        out[n : 2 * n] = math.nan
    return 0.5 * energy


@njit(cache=True, error_model="numpy")
def _spd_inverse(A: np.ndarray, inv: np.ndarray) -> bool:
    """``inv`` = A⁻¹ of a symmetric positive-definite ``A`` by its Cholesky factor A = L Lᵀ (A⁻¹ = L⁻ᵀ L⁻¹);
    False when ``A`` is not positive definite."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            r = A[i, j]
            for k in range(j):
                r -= L[i, k] * L[j, k]
            L[i, j] = r / d
    W = np.zeros((n, n))  # L⁻¹, lower triangular
    for j in range(n):
        W[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, n):
            r = 0.0
            for k in range(j, i):
                r -= L[i, k] * W[k, j]
            W[i, j] = r / L[i, i]
    for i in range(n):  # (L⁻ᵀ L⁻¹)_ij = Σ_k W_ki W_kj over k ≥ max(i, j)
        for j in range(i + 1):
            r = 0.0
            for k in range(i, n):
                r += W[k, i] * W[k, j]
            inv[i, j] = r
            inv[j, i] = r
    return True


def warm_model() -> tuple[np.ndarray, np.ndarray]:
    """The tables (P, T) of a two-joint chain (a revolute and a prismatic joint, unit masses and inertias) that the
    warm-ups call the kernels on."""
    P = np.array([[0, 0], [0, REVOLUTE], [1, PRISMATIC]], dtype=np.int64)
    T = np.zeros((3, 29))
    T[1:, AXIS + 2] = 1.0
    T[1:, ROTATION] = T[1:, ROTATION + 4] = T[1:, ROTATION + 8] = T[1:, MASS] = 1.0
    T[1:, INERTIA] = T[1:, INERTIA + 4] = T[1:, INERTIA + 8] = 1.0
    return P, T


def warm() -> None:
    """Load (or compile: ~5–6 s on a new machine) the kernels the plant and the state use (:func:`aba` alone, for
    ``ChainDynamics.acceleration``, compiles on its first call). Not in :func:`pinavoid._jit.warm_up`'s registry: only
    a run on the compiled dynamics pays it (:class:`~pinavoid.dynamics.ChainDynamics` calls ``warm_up(dynamics=True)``,
    which runs it in a second process on a new machine)."""
    P, T = warm_model()
    z = np.zeros(2)
    out = np.zeros((7, 2))
    rk4(P, T, z, z, z, z, 0.1, 1, out)
    semi_implicit_euler(P, T, z, z, z, z, 0.1, 1, out)
    state_terms(P, T, z, z, out)
