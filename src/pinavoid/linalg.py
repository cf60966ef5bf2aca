"""Small dense linear algebra for the control loop."""

from __future__ import annotations

import numpy as np


def small_inverse(A: np.ndarray) -> tuple[np.ndarray, float]:
    """Inverse and determinant of a square matrix; closed form up to 3×3 (cheaper than LAPACK at these sizes).

    Raises:
        numpy.linalg.LinAlgError: if ``A`` is singular (zero or non-finite determinant).
    """
    m = A.shape[0]
    if m == 1:
        det = float(A[0, 0])
        inv = np.array([[1.0]]) if det == 0.0 else np.array([[1.0 / det]])
    elif m == 2:
        a, b, c, d = A.ravel().tolist()
        det = a * d - b * c
        inv = np.array([[d, -b], [-c, a]]) / det if det != 0.0 else A
    elif m == 3:
        (a, b, c), (d, e, f), (g, h, i) = A.tolist()
        co = [e * i - f * h, c * h - b * i, b * f - c * e, f * g - d * i, a * i - c * g, c * d - a * f,
              d * h - e * g, b * g - a * h, a * e - b * d]  # fmt: skip
        det = a * co[0] + b * co[3] + c * co[6]
        inv = np.array(co).reshape(3, 3) / det if det != 0.0 else A
    else:
        det = float(np.linalg.det(A))
        inv = np.linalg.inv(A) if det != 0.0 else A
    if not (det != 0.0 and np.isfinite(det)):
        raise np.linalg.LinAlgError(f"singular {m}x{m} matrix (determinant {det})")
    return inv, det


class ClampedCubic:
    """The cubic spline through ``values`` at increasing ``knots`` with zero slope at both ends (SciPy's
    ``CubicSpline(knots, values, bc_type="clamped", axis=0)``, the same coefficients up to round-off), written here as
    SciPy's interpolate package takes ~0.6 s to import and a run needs one spline.

    ``c`` holds each segment's coefficients as SciPy lays them out, shape (4, segments, m): coefficient i of
    (t − knots[s])^(3 − i). A call ``spline(t, nu)`` gives the ``nu``-th derivative (0–3) at ``t`` [a scalar: (m,);
    an array of shape (k,): (k, m)], the end segments extended beyond the knots.
    """

    def __init__(self, knots: np.ndarray, values: np.ndarray) -> None:
        x = np.asarray(knots, dtype=float)
        y = np.asarray(values, dtype=float)
        if x.ndim != 1 or x.size < 2 or y.shape[0] != x.size or not np.all(np.diff(x) > 0.0):
            raise ValueError("a clamped cubic needs two or more increasing knots and one value per knot")
        y2 = y.reshape(x.size, -1)
        h = np.diff(x)
        delta = np.diff(y2, axis=0) / h[:, None]
        slopes = np.zeros_like(y2)  # s_0 = s_n = 0 (clamped); the interior ones from C² continuity
        n = x.size - 1
        if n > 1:
            A = np.zeros((n - 1, n - 1))
            i = np.arange(n - 1)
            A[i, i] = 2.0 * (h[:-1] + h[1:])
            A[i[1:], i[:-1]] = h[2:]
            A[i[:-1], i[1:]] = h[:-2]
            b = 3.0 * (h[1:, None] * delta[:-1] + h[:-1, None] * delta[1:])
            slopes[1:-1] = np.linalg.solve(A, b)
        s0, s1 = slopes[:-1], slopes[1:]
        c = np.empty((4, n, y2.shape[1]))
        c[0] = (s0 + s1 - 2.0 * delta) / (h * h)[:, None]
        c[1] = (3.0 * delta - 2.0 * s0 - s1) / h[:, None]
        c[2] = s0
        c[3] = y2[:-1]
        self.x = x
        self.c = c.reshape(4, n, *y.shape[1:])

    def __call__(self, t: float | np.ndarray, nu: int = 0) -> np.ndarray:
        t_arr = np.asarray(t, dtype=float)
        ts = np.atleast_1d(t_arr)
        s = np.clip(np.searchsorted(self.x, ts, side="right") - 1, 0, self.c.shape[1] - 1)
        tau = (ts - self.x[s]).reshape(-1, *([1] * (self.c.ndim - 2)))
        c3, c2, c1, c0 = self.c[:, s]
        if nu == 0:
            out = ((c3 * tau + c2) * tau + c1) * tau + c0
        elif nu == 1:
            out = (3.0 * c3 * tau + 2.0 * c2) * tau + c1
        elif nu == 2:
            out = 6.0 * c3 * tau + 2.0 * c2
        elif nu == 3:
            out = 6.0 * c3 + 0.0 * tau
        else:
            raise ValueError(f"derivative order {nu!r}: allowed 0, 1, 2, 3")
        return out[0] if t_arr.ndim == 0 else out.reshape(*t_arr.shape, *self.c.shape[2:])
