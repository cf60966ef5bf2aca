"""Shared pieces of the compiled (numba) kernels: small dense linear algebra, the warm-up registry and the compile
notice. It imports none of the kernels' modules (they import it): :mod:`pinavoid.warmup` is the one module that
imports them all.

At the sizes of a control step (n ≈ 7–10 joints, m ≈ 2–6 task rows) NumPy spends ~0.5–1 µs of call overhead per
operation, which dominates the step. The kernels fuse those operations into explicit loops. Each kernel lives beside
its consumer (``tasks/_kernels.py``, ``control/_kernels.py``, ``distance/_kernels.py``, ``strategies/_kernels.py``,
``sim/_kernels.py``) and has a readable NumPy or Pinocchio counterpart that the tests use as its oracle.

Compiled once per machine (``cache=True``), so only the first run pays the compilation. A kernel module registers a
function calling its kernels with the array layouts of the control loop (:func:`warms_up`); :func:`warm_up` runs all
of them (through :mod:`pinavoid.warmup`, which imports every kernel module), so a timed loop does not pay numba's
one-off start-up or a per-signature load.

While pinavoid's kernels compile, one line on stderr says so (:class:`CompileNotice`: what, how long it usually
takes, the time elapsed; ``PINAVOID_COMPILE_NOTICE=0`` or :func:`set_compile_notice` (None) silence it, as
``--quiet`` does). numba keys its cache on the CPU model and features and on the sources' modification times: a
cache warmed on one CPU compiles again on another.
"""

from __future__ import annotations

import atexit
import os
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, TextIO, TypeVar

import numpy as np
from numba import njit
from numba.core import event as numba_event

#: the registered warm-ups of the kernel modules (:func:`warms_up`), in the order they were imported
_WARM_UPS: list[Callable[[], None]] = []
#: the warm-up of every kernel that :func:`warm_up` calls (:func:`installs_warm_up`: :func:`pinavoid.warmup.warm_up`)
_WARM_ALL: list[Callable[..., None]] = []
_WarmAll = TypeVar("_WarmAll", bound=Callable[..., None])

#: the usual wall time of a first run's compilation on the CI kind of machine (2 cores) [s], as measured by
#: ``benchmarks/cold_start.py`` (the compiled default: the dynamics, the tasks, the controller and the loop's step):
#: a cold ``pinavoid run`` 109 s, ``pinavoid warm-up`` 114 s (docs/speed.md, "Cold start")
USUAL_COMPILE_S = (60, 150)


class CompileNotice(numba_event.Listener):
    """One line on a stream while pinavoid's kernels compile: opened at the first compilation numba reports for a
    pinavoid kernel (a cache hit reports none), closed by :meth:`close` (the simulator calls it before its timed
    loop, ``pinavoid warm-up`` when it is done; at exit otherwise) with the time elapsed. On a terminal the line
    counts the seconds as they pass; elsewhere (a log file, CI) it is written once, its end when it closes.

    ``compilations`` counts the kernels this process compiled (numba's cache missed), whatever the stream."""

    def __init__(self, stream: TextIO | str | None = "stderr") -> None:
        #: where the line goes: a stream, None (nowhere) or "stderr" (``sys.stderr`` as it is when written to)
        self.stream = stream
        self.compilations = 0
        self.opened: float | None = None
        self._lock = threading.Lock()
        self._ticker: threading.Thread | None = None

    @staticmethod
    def _ours(event: Any) -> bool:
        dispatcher = (event.data or {}).get("dispatcher")
        module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
        return module.startswith("pinavoid")

    def on_start(self, event: Any) -> None:
        if not self._ours(event):
            return
        self.compilations += 1
        if self.opened is None:
            self.open()

    def on_end(self, event: Any) -> None:
        pass  # the line stays open until close(): more kernels may follow

    def message(self) -> str:
        low, high = USUAL_COMPILE_S
        return (f"pinavoid: compiling its kernels for this CPU, once (usually {low}-{high} s on 2 cores; "
                "`pinavoid warm-up` does it ahead) ...")  # fmt: skip

    def open(self) -> None:
        with self._lock:
            if self.opened is not None:
                return
            self.opened = time.perf_counter()
            stream = self._out()
            if stream is None:
                return
            tty = bool(getattr(stream, "isatty", lambda: False)())
            stream.write(self.message() + ("" if tty else " "))
            stream.flush()
            if tty:
                self._ticker = threading.Thread(target=self._tick, args=(stream,), daemon=True)
                self._ticker.start()

    def _tick(self, stream: TextIO) -> None:
        while True:
            time.sleep(1.0)
            with self._lock:
                if self.opened is None or self._ticker is not threading.current_thread():
                    return
                stream.write(f"\r{self.message()} {time.perf_counter() - self.opened:.0f} s")
                stream.flush()

    def close(self) -> float | None:
        """End the line with the time elapsed since it opened [s] (returned; None when nothing compiled since the
        last close)."""
        with self._lock:
            if self.opened is None:
                return None
            elapsed, self.opened = time.perf_counter() - self.opened, None
            stream = self._out()
            if stream is not None:
                head = f"\r{self.message()} " if self._ticker is not None else ""
                stream.write(f"{head}done in {elapsed:.1f} s\n")
                stream.flush()
            self._ticker = None
        return elapsed

    def _out(self) -> TextIO | None:
        return sys.stderr if self.stream == "stderr" else self.stream  # type: ignore[return-value]


#: the process's compile notice (on stderr unless PINAVOID_COMPILE_NOTICE=0)
NOTICE = CompileNotice(None if os.environ.get("PINAVOID_COMPILE_NOTICE", "1") == "0" else "stderr")
numba_event.register("numba:compile", NOTICE)
atexit.register(NOTICE.close)


def set_compile_notice(stream: TextIO | str | None) -> None:
    """Where the compile notice goes (None: nowhere; the CLI's ``--quiet``)."""
    NOTICE.stream = stream


def compile_done() -> float | None:
    """Close the compile notice's line, if one is open (the compilation is over); its time [s] or None."""
    return NOTICE.close()


def warms_up(function: Callable[[], None]) -> Callable[[], None]:
    """Register ``function`` (no arguments) as the warm-up of a kernel module; returns it unchanged."""
    _WARM_UPS.append(function)
    return function


def warm_up(dynamics: bool = False, lazy: bool = False) -> None:
    """Load (or compile) every kernel now; with ``dynamics``, also the compiled dynamics' kernels and the compiled
    loop's: :func:`pinavoid.warmup.warm_up`, the one module that imports every kernel (``import pinavoid`` imports
    it, and it installs itself here with :func:`installs_warm_up`; this module imports none of the kernels'
    modules). With ``lazy``, only on a cold cache (compiled now, two processes sharing it); on a warm one nothing
    now: each kernel loads from the cache at its first call. Without :mod:`pinavoid.warmup` (the kernel modules
    imported alone), the warm-ups registered so far."""
    if _WARM_ALL:
        _WARM_ALL[0](dynamics, lazy=lazy)
        return
    for function in list(_WARM_UPS):
        function()


def installs_warm_up(function: _WarmAll) -> _WarmAll:
    """Make ``function`` (its arguments: ``dynamics``, keyword ``lazy``) the one :func:`warm_up` calls; returns it
    unchanged."""
    _WARM_ALL[:] = [function]
    return function


@njit(cache=True)
def spd_inverse(A: np.ndarray) -> tuple[np.ndarray, float]:
    """Inverse and determinant of a small symmetric positive-definite matrix (Gauss–Jordan, no pivoting needed).

    Returns a determinant <= 0 (and an arbitrary matrix) when ``A`` is not positive definite.
    """
    m = A.shape[0]
    work = np.empty((m, m))
    inv = np.zeros((m, m))  # the identity, by hand: np.eye costs ~0.4 s of compilation
    for i in range(m):
        inv[i, i] = 1.0
        for j in range(m):
            work[i, j] = A[i, j]
    det = 1.0
    for i in range(m):
        pivot = work[i, i]
        if not pivot > 1e-300:
            return inv, 0.0
        det *= pivot
        scale = 1.0 / pivot
        for j in range(m):
            work[i, j] *= scale
            inv[i, j] *= scale
        for r in range(m):
            if r != i:
                f = work[r, i]
                if f != 0.0:
                    for j in range(m):
                        work[r, j] -= f * work[i, j]
                        inv[r, j] -= f * inv[i, j]
    return inv, det


@njit(cache=True)
def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A @ B with plain loops (no BLAS call: cheaper at these sizes)."""
    r, k = A.shape
    c = B.shape[1]
    out = np.zeros((r, c))
    for i in range(r):
        for t in range(k):
            a = A[i, t]
            for j in range(c):
                out[i, j] += a * B[t, j]
    return out


@njit(cache=True)
def matmul_bt(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A @ Bᵀ with plain loops."""
    r, k = A.shape
    c = B.shape[0]
    out = np.zeros((r, c))
    for i in range(r):
        for j in range(c):
            s = 0.0
            for t in range(k):
                s += A[i, t] * B[j, t]
            out[i, j] = s
    return out


@njit(cache=True)
def matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A @ x with plain loops."""
    r, c = A.shape
    out = np.zeros(r)
    for i in range(r):
        s = 0.0
        for j in range(c):
            s += A[i, j] * x[j]
        out[i] = s
    return out


@njit(cache=True)
def matTvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Aᵀ @ x with plain loops."""
    r, c = A.shape
    out = np.zeros(c)
    for i in range(r):
        xi = x[i]
        for j in range(c):
            out[j] += A[i, j] * xi
    return out


@njit(cache=True)
def group_scale(A: np.ndarray, p: int) -> np.ndarray:
    """The mean diagonal of a symmetric m × m ``A``'s first ``p`` rows (linear, [m]-based) on those rows and the
    mean of the others (angular) on the others, shape (m,): D^(-1/2) A D^(-1/2) is then unit-free."""
    m = A.shape[0]
    lin, ang = 0.0, 0.0
    for r in range(m):
        if r < p:
            lin += A[r, r]
        else:
            ang += A[r, r]
    scale = np.empty(m)
    for r in range(m):
        scale[r] = lin / max(p, 1) if r < p else ang / max(m - p, 1)
    return scale


@njit(cache=True)
def smallest_eigenvalue(A: np.ndarray) -> float:
    """The smallest eigenvalue of a small symmetric matrix (cyclic Jacobi rotations until the off-diagonal part is
    below 1e-30 of the diagonal's; instead of ``np.linalg.eigvalsh``, whose LAPACK binding costs ~0.6 s of a cold
    start). Its oracle is ``np.linalg.eigvalsh`` (tests/test_kernels.py)."""
    m = A.shape[0]
    a = np.empty((m, m))
    for r in range(m):
        for c in range(m):
            a[r, c] = A[r, c]
    for _sweep in range(100):
        off, diagonal = 0.0, 0.0
        for r in range(m):
            diagonal += a[r, r] * a[r, r]
            for c in range(r + 1, m):
                off += a[r, c] * a[r, c]
        if not off > 1e-60 * diagonal:
            break
        for p in range(m - 1):
            for q in range(p + 1, m):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(m):  # A P
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(m):  # Pᵀ (A P)
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
    smallest = a[0, 0]
    for r in range(1, m):
        smallest = min(smallest, a[r, r])
    return smallest


@njit(cache=True)
def singular_factor(A: np.ndarray, det: float, p: int, singular: float) -> float:
    """μ ∈ [0, 1] of a damped inverse near a singularity, from a symmetric positive semi-definite A = JJᵀ (m × m).

    With D = :func:`group_scale` (A, p) and ℓ̂ the smallest eigenvalue of the unit-free D^(-1/2) A D^(-1/2) (their
    sum is m; 0 at a singularity), μ = 1 − (ℓ̂/ε)² below ε = ``singular`` and 0 above. ``det`` is det(A) (<= 0 if
    unknown): the eigenvalues are computed only when det(Â)/m^(m−1), a lower bound of ℓ̂, is below ε. 0 for m = 1
    or ε = 0.
    """
    m = A.shape[0]
    if m < 2 or not singular > 0.0:
        return 0.0
    scale = group_scale(A, p)
    product = 1.0
    for r in range(m):
        product *= scale[r]
    if not product > 0.0:
        return 1.0
    if det > 0.0 and det / product / m ** (m - 1) >= singular:
        return 0.0
    normalized = np.empty((m, m))
    for r in range(m):
        for t in range(m):
            normalized[r, t] = A[r, t] / np.sqrt(scale[r] * scale[t])
    smallest = max(smallest_eigenvalue(normalized), 0.0)
    if smallest >= singular:
        return 0.0
    return 1.0 - (smallest / singular) ** 2


@warms_up
def _warm() -> None:
    spd_inverse(np.eye(2))
    singular_factor(np.eye(2), 1.0, 2, 1e-2)
    group_scale(np.eye(2), 2)
