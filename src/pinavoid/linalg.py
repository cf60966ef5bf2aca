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
