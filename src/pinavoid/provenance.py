"""Where a run was computed: the CPU and the numerical libraries' builds, recorded in every run's ``meta["build"]``
and ``metrics.json``.

Two runs of one scenario give the same figures, bit for bit, on the same machine and library build. On another CPU
(Intel or AMD, another OpenBLAS kernel) or with other wheels the last bits differ: BLAS and LAPACK kernels (NumPy's
SVD in the velocity strategies, its matrix products) round differently. :func:`build_info` says which of those a run
had, so that two result folders can be told apart by more than their figures.
"""

from __future__ import annotations

import copy
import functools
import importlib.metadata
import platform
from pathlib import Path
from typing import Any

#: the distributions whose versions a run records (import name → distribution name)
LIBRARIES = {"numpy": "numpy", "scipy": "scipy", "numba": "numba", "pin": "pin", "coal": "coal"}


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, :func:`platform.processor` elsewhere); "unknown" when
    neither says."""
    try:
        for line in Path("/proc/cpuinfo").read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Model", "cpu model") and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(distribution: str) -> str | None:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


def blas_lapack() -> list[str]:
    """The BLAS/LAPACK libraries loaded in this process, one line each: "openblas 0.3.27 (SkylakeX kernel)
    libscipy_openblas64_-ff651d7f.so" (the thread count left out: Dask's workers run one). NumPy's and SciPy's
    wheels each bundle their own, both listed. From ``threadpoolctl`` (what runs); NumPy's build configuration
    (what it was built against) where that is not installed."""
    import numpy  # noqa: F401  (loads NumPy's BLAS, so that it is listed)
    import scipy.linalg  # noqa: F401

    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return _numpy_build_blas()
    lines = []
    for lib in threadpool_info():
        if lib.get("user_api") != "blas":
            continue
        kernel = f" ({lib['architecture']} kernel)" if lib.get("architecture") else ""
        name = Path(str(lib.get("filepath", ""))).name
        lines.append(f"{lib.get('internal_api', 'blas')} {lib.get('version') or '?'}{kernel} {name}".rstrip())
    return sorted(lines) or _numpy_build_blas()  # sorted: the order they were loaded in is no part of the build


def _numpy_build_blas() -> list[str]:
    import numpy

    try:
        config: dict[str, dict[str, Any]] = numpy.show_config(mode="dicts")["Build Dependencies"]  # type: ignore
    except (TypeError, KeyError):  # NumPy < 1.26's show_config has no dicts
        return ["unknown"]
    return [f"{name} {dep.get('name')} {dep.get('version')} (built against)" for name, dep in config.items()
            if name in ("blas", "lapack")]  # fmt: skip


def build_info() -> dict[str, Any]:
    """The machine and library build of this process: CPU model, architecture, OS, Python, the versions of NumPy,
    SciPy, numba, pin and coal, and the BLAS/LAPACK in use (a fresh copy each call, computed once a process)."""
    return copy.deepcopy(_build_info())


@functools.cache
def _build_info() -> dict[str, Any]:
    info: dict[str, Any] = {
        "cpu": cpu_model(),
        "machine": platform.machine(),
        "system": platform.platform(),
        "python": platform.python_version(),
    }
    info.update({name: _version(dist) for name, dist in LIBRARIES.items()})
    info["blas_lapack"] = blas_lapack()
    return info


def same_build(a: dict[str, Any] | None, b: dict[str, Any] | None) -> bool:
    """Whether two runs' ``build`` records name the same CPU model and library builds (the condition under which
    pinavoid promises identical figures)."""
    if not a or not b:
        return False
    keys = ("cpu", "machine", "python", *LIBRARIES, "blas_lapack")
    return all(_plain(a.get(k)) == _plain(b.get(k)) for k in keys)


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple | list) else value
