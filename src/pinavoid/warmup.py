"""Load (or compile) every kernel ahead of a timed loop: the one module that imports every kernel module.

The kernel modules (``tasks/_kernels.py``, ``control/_kernels.py``, ``distance/_kernels.py``, ``sim/_kernels.py``,
``strategies/_kernels.py``, ``limits/_kernels.py``, ``dynamics/_kernels.py``, the compiled loop ``sim/_loop.py``)
import their shared helpers from :mod:`pinavoid._jit`, which imports none of them. This module runs their registered
warm-ups (:func:`pinavoid._jit.warms_up`) and installs :func:`warm_up` as :func:`pinavoid._jit.warm_up` (``import
pinavoid`` imports it), so the simulator and the compiled dynamics call it without importing what lies above them.
``pinavoid warm-up`` (:mod:`pinavoid.experiments.warm`) runs it, then a few steps of the compiled loop and step.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from collections.abc import Callable

from . import _jit

#: the kernel modules whose warm-ups :func:`warm_up` runs (``pinavoid.<name>._kernels``)
MODULES = ("tasks", "control", "distance", "sim", "strategies", "limits")
#: what a second process compiles on a cold cache meanwhile (this one: the rest, then it loads these): kernel modules
#: (their registered warm-ups) and named warm-ups (``pairs``: the closed-form distances' pieces,
#: :func:`pinavoid.distance._pairs.warm`; ``world``: the plant's integrators in its world,
#: :func:`pinavoid.sim._contact.warm_world`, which compiles the dynamics' pieces they call; ``safety``: the filter's,
#: :func:`warm_safety`), by whether the compiled dynamics is asked for; chosen so that the two take about as long
#: and this process needs none of the other's kernels before it waits for them
_HELPER_MODULES = {False: ("distance", "tasks"), True: ("distance", "pairs", "world")}
#: whether this process already had kernels compiled by a second process (once a process at most)
_COMPILE_PROCESS_TRIED = False


def _import_kernels(names: tuple[str, ...] = MODULES) -> None:
    """Import kernel modules (they register their warm-ups on import)."""
    for name in names:
        importlib.import_module(f"pinavoid.{name}._kernels")


@_jit.installs_warm_up
def warm_up(dynamics: bool = False, safety: bool = False, lazy: bool = False) -> None:
    """Load (or compile) every registered kernel now; with ``dynamics``, also the compiled dynamics' kernels
    (``sim.dynamics = "compiled"``) and the compiled loop's pieces (:mod:`pinavoid.sim._loop`, but for its step
    itself); with ``safety``, the safety filter's (:func:`warm_safety`). With ``lazy``, only on a cold cache
    (:func:`cache_cold`); on a warm one nothing: each kernel loads at its first call, and a run that takes the compiled
    loop loads a few of the ~40 (~1 s less for a warm ``pinavoid run``).

    On a cold cache (a new machine: the first kernel loaded misses numba's cache) a second Python process compiles
    part of them meanwhile (:data:`_HELPER_MODULES`: the distances' kernels, and with ``dynamics`` the closed-form
    pairs' and the plant's in its world; it imports the kernel modules alone and writes the same cache); this process
    compiles the rest, then loads that part. On two cores the cold warm-up takes about half as long.
    ``PINAVOID_COMPILE_PROCESS=0`` turns that off.
    """
    global _COMPILE_PROCESS_TRIED
    if lazy and not cache_cold(dynamics):
        return
    _import_kernels()
    from .dynamics import _kernels as dynamics_kernels
    from .sim._kernels import _warm as warm_sim
    from .sim._kernels import rk4_start
    from .tasks._kernels import manipulability_terms

    helper = None
    if os.environ.get("PINAVOID_COMPILE_PROCESS", "1") != "0" and not _COMPILE_PROCESS_TRIED:
        misses = getattr(rk4_start, "stats", None)  # no stats with NUMBA_DISABLE_JIT=1
        warm_sim()
        cold = misses is not None and bool(rk4_start.stats.cache_misses) and not manipulability_terms.overloads
        cold = cold or (dynamics and misses is not None and not _cached(dynamics_kernels.rk4))
    else:
        cold = False
    names = _HELPER_MODULES[dynamics] + (("safety",) if safety else ())
    if cold:
        _COMPILE_PROCESS_TRIED = True  # once a process: its own compilations fill the cache for the next runs
        helper = _start_helper(names)
    extras: tuple[str, ...] = ("pairs", "world") if dynamics else ()
    extras += ("safety",) if safety else ()
    helped = [name for name in (*MODULES, *extras) if cold and name in names]
    try:
        for function in list(_jit._WARM_UPS):
            if _module_of(function) not in helped:
                function()
        if dynamics:
            dynamics_kernels.warm()  # (here meanwhile: the world's pieces compile theirs, beside)
        for name in extras:
            if name not in helped:
                _EXTRAS[name]()
        if helper is not None:
            helper.wait(timeout=300)
    except BaseException:  # a hung helper, or an interrupt meanwhile: no orphan
        if helper is not None:
            helper.kill()
            helper.wait()
        if not isinstance(sys.exc_info()[1], subprocess.TimeoutExpired):
            raise
    # what the other process compiled: loaded from the cache it wrote (or compiled here if it failed)
    warm_modules(tuple(helped))


def _start_helper(names: tuple[str, ...]) -> subprocess.Popen | None:
    """A second Python process running :func:`warm_modules` (``names``) on the kernel modules alone: empty packages
    stand for pinavoid's (whose imports are Pinocchio, coal, SciPy), the same pinavoid as this process's, whatever
    the working folder. None if it cannot start."""
    package = os.path.dirname(os.path.abspath(__file__))
    code = (f"import sys, types; pkg = {package!r}\n"
            f"for name in {('', *MODULES, 'dynamics', 'safety')!r}:\n"
            f"    module = types.ModuleType('pinavoid' + ('.' + name if name else ''))\n"
            f"    module.__path__ = [pkg + ('/' + name if name else '')]\n"
            f"    sys.modules[module.__name__] = module\n"
            f"from pinavoid.warmup import warm_modules; warm_modules({names!r})")  # fmt: skip
    root = os.path.dirname(package)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (root, os.environ.get("PYTHONPATH"))))}
    try:
        return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                env=env)  # fmt: skip
    except OSError:
        return None


def warm_safety() -> None:
    """Load (or compile) the safety filter's kernels (:func:`pinavoid.safety._kernels.warm`): not in a run's warm-up,
    as only a run with the filter needs them (a :class:`~pinavoid.safety.SafetyFilter` loads them when made);
    ``pinavoid warm-up`` runs this with the rest, before a run closes the compile notice's line."""
    from .safety import _kernels

    _kernels.warm()


def _warm_pairs() -> None:
    from .distance import _pairs

    _pairs.warm()


def _warm_world() -> None:
    from .sim import _contact

    _contact.warm_world()


#: the named warm-ups beside the kernel modules' registered ones (see :data:`_HELPER_MODULES`)
_EXTRAS: dict[str, Callable[[], None]] = {"pairs": _warm_pairs, "world": _warm_world, "safety": warm_safety}


def warm_modules(names: tuple[str, ...]) -> None:
    """Load (or compile) the warm-ups ``names``, in this order: kernel modules' (e.g. ``"tasks"``: the registered
    warm-ups of ``pinavoid.tasks._kernels``; the shared helpers they call are compiled with them), then the named
    ones of :data:`_EXTRAS` (``pairs``, ``world``, ``safety``)."""
    modules = tuple(name for name in names if name in MODULES)
    _import_kernels(modules)
    for function in list(_jit._WARM_UPS):
        if _module_of(function) in modules:
            function()
    for name in names:
        if name in _EXTRAS:
            _EXTRAS[name]()


def cache_cold(dynamics: bool = False) -> bool:
    """Whether numba's cache lacks what a run compiles first, from its index files alone (nothing loaded): the
    compiled loop's kernel (``sim._loop.run_steps``), the plant's step (``sim._kernels.rk4_start``) and, with
    ``dynamics``, the compiled dynamics' (``dynamics._kernels.rk4``). True on a new machine or CPU, a new clone, a new
    ``NUMBA_CACHE_DIR`` or new sources (an upgrade); a kernel edited since in another module is not seen (numba does
    not see it either: its cache keys on its own module's sources)."""
    from .dynamics import _kernels as dynamics_kernels
    from .sim import _loop
    from .sim._kernels import rk4_start

    kernels = (_loop.run_steps, rk4_start, *((dynamics_kernels.rk4,) if dynamics else ()))
    return not all(_cached(kernel) for kernel in kernels)


def _cached(kernel: object) -> bool:
    """Whether numba's cache holds ``kernel`` (a dispatcher) for this CPU and these sources: loaded already, or its
    index on disk is fresh (the sources' stamp) and has an entry for this CPU's model and features. True when numba
    does not say (no cache, or its internals moved): no second process then."""
    if getattr(kernel, "overloads", None):
        return True
    cache_file = getattr(getattr(kernel, "_cache", None), "_cache_file", None)
    path = getattr(cache_file, "_index_path", None)
    if not isinstance(path, str):
        return True
    if not os.path.exists(path):
        return False
    try:  # (numba's own reading: an empty index when it is stale)
        index = cache_file._load_index()  # type: ignore[union-attr]
        magic = kernel.targetctx.codegen().magic_tuple()  # type: ignore[attr-defined]
    except Exception:  # a numba whose cache is laid out otherwise
        return True
    return any(isinstance(key, tuple) and len(key) > 1 and key[1] == magic for key in index)


def _module_of(warm: Callable[[], None]) -> str:
    """The kernel module of a warm-up: ``tasks`` for ``pinavoid.tasks._kernels``."""
    return warm.__module__.rsplit(".", 2)[-2]
