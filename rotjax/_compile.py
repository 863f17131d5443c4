"""XLA:CPU compile settings: :func:`fast_cpu_compile`.

Nearly all of the time a new shape costs on CPU is XLA's code generation, and most of
that goes to the per-fusion kernels of XLA:CPU's MLIR fusion emitters (the default in
current jaxlib). Its classic LLVM emitters (``--xla_cpu_use_fusion_emitters=false``)
compile rotjax's programs in about 0.7× the time, and with LLVM at ``-O0`` as well
(``--xla_backend_optimization_level=0``) in about 0.5×. Measured on a 2-core Xeon,
jaxlib 0.10.2, by ``python -m benchmarks.compile --xla --audit`` (each setting in a
fresh process, side by side), default → classic → classic at -O0:

- compile, the 28 entry points of the benchmark together: 93.4 s → 66.5 s → 46.4 s;
  ``rotjax audit`` 44.1 s → 27.0 s → 18.6 s; ``C2Spline`` 1.98 s → 1.24 s → 0.86 s; a
  torque-minimal solve 7.9 s → 5.5 s → 4.2 s; ``fit_spline`` (CatmullRom) 8.5 s →
  6.5 s → 4.0 s;
- the calls after compile, classic against default: the large programs as fast or
  faster (``fit_spline`` ExpMapSpline 0.42×, the torque-minimal solve 0.51×,
  ``C2Spline`` 0.94×), element-wise functions on 2²⁰ rotations mostly faster
  (``multiply`` 0.26×, ``as_euler`` 0.53×, ``slerp`` 0.58×, ``log_lerp`` 0.80×) but
  ``from_6d`` 1.89× slower; at -O0 every call is slower, 1.2–23× (``slerp`` 23×).

So these are choices, not defaults: rotjax's own command (``rotjax audit``) and its test
suite, bound by compiles at small sizes, take both; a user's program may take either.
The flags live in ``XLA_FLAGS``, which XLA reads once, when the first computation starts
the backend; so they can only be chosen before then, and they apply to the whole
process.
"""

from __future__ import annotations

import functools
import mmap
import os
from collections.abc import Callable, MutableMapping
from pathlib import Path

__all__ = ["fast_cpu_compile", "solver_jit", "FAST_CPU_COMPILE_FLAG", "UNOPTIMIZED_FLAG"]

FAST_CPU_COMPILE_FLAG = "--xla_cpu_use_fusion_emitters=false"
UNOPTIMIZED_FLAG = "--xla_backend_optimization_level=0"


def _name(flag: str) -> str:
    return flag[2:].split("=")[0]


_FLAG_NAME = _name(FAST_CPU_COMPILE_FLAG)


def _jaxlib_knows(name: str) -> bool:
    """Whether the installed jaxlib defines the XLA flag ``name`` (XLA aborts the process
    on a flag it does not know, so an unknown one must never reach ``XLA_FLAGS``)."""
    try:
        import jaxlib
    except ImportError:  # pragma: no cover - jax always brings jaxlib
        return False
    needle = name.encode()
    for path in Path(jaxlib.__file__).parent.glob("*.so"):
        try:
            with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
                if m.find(needle) >= 0:
                    return True
        except (OSError, ValueError):
            continue
    return False


def _backend_started() -> bool:
    try:
        from jax._src import xla_bridge
    except ImportError:  # pragma: no cover - a jax without the private module
        return False
    started = getattr(xla_bridge, "backends_are_initialized", None)
    return bool(started()) if started is not None else False


def fast_cpu_compile(
    environ: MutableMapping[str, str] | None = None, *, optimize_kernels: bool = True
) -> bool:
    """Ask XLA:CPU for its classic LLVM fusion emitters, which compile faster (module
    docstring), by adding ``FAST_CPU_COMPILE_FLAG`` to ``XLA_FLAGS``; with
    ``optimize_kernels=False`` also ``UNOPTIMIZED_FLAG`` (LLVM at ``-O0``: compiles
    faster again, but the kernels run 2–20× slower; for processes bound by compiles at
    small sizes, such as a test suite or the audit).

    Call it before the process's first JAX computation (importing ``jax`` and ``rotjax``
    is fine). A flag whose setting ``XLA_FLAGS`` already chooses is left alone (the
    user's choice stands), and so is one the installed jaxlib does not know (XLA would
    abort). Nothing changes once the backend has started (the flags would be read too
    late). Returns ``True`` when it added a flag, in effect from now on. Other backends
    (GPU, TPU) ignore both. ``environ`` (default ``os.environ``) is the mapping to edit,
    for subprocesses and tests.

    ``rotjax audit`` and the test suite call it with ``optimize_kernels=False``; set
    ``ROTJAX_XLA_DEFAULTS=1`` to run them on XLA's defaults instead.
    """
    env = os.environ if environ is None else environ
    if environ is None and _backend_started():
        return False
    flags = env.get("XLA_FLAGS", "")
    wanted_flags = [FAST_CPU_COMPILE_FLAG] + ([] if optimize_kernels else [UNOPTIMIZED_FLAG])
    added = [f for f in wanted_flags
             if _name(f) not in flags and _jaxlib_knows(_name(f))]
    if not added:
        return False
    env["XLA_FLAGS"] = " ".join([flags, *added]).strip()
    return True


def wanted() -> bool:
    """``False`` when the process asked for XLA's defaults (``ROTJAX_XLA_DEFAULTS=1``)."""
    return os.environ.get("ROTJAX_XLA_DEFAULTS", "") not in ("1", "true", "yes")


def _top_level() -> bool:
    """No trace is active (compile options are only accepted by a top-level jit)."""
    try:
        from jax._src import core
    except ImportError:  # pragma: no cover - a jax without the private module
        return True  # the error below then catches a nested call
    clean = getattr(core, "trace_state_clean", None)
    return bool(clean()) if clean is not None else True


class _SolverJit:
    """:func:`solver_jit`'s wrapper: ``equinox.filter_jit`` with the classic emitters as
    a compile option, and without it from the first call on which the installed jaxlib
    rejects the option (a jaxlib that no longer has the flag)."""

    def __init__(self, fun: Callable):
        functools.update_wrapper(self, fun)
        import equinox as eqx

        self._classic = eqx.filter_jit(fun, compiler_options={_FLAG_NAME: False})
        self._plain = eqx.filter_jit(fun)
        self._use_classic = True  # until jaxlib rejects the option

    def __call__(self, *args, **kwargs):
        chosen = _FLAG_NAME in os.environ.get("XLA_FLAGS", "")  # the user's choice stands
        if self._use_classic and not chosen and _top_level():
            try:
                return self._classic(*args, **kwargs)
            except Exception as err:
                text = str(err)
                if "can only be passed to top-level" in text:
                    # traced inside an outer jit, which compiles with its own options
                    return self._plain(*args, **kwargs)
                if "No such compile option" not in text:
                    raise
                self._use_classic = False
        return self._plain(*args, **kwargs)


def solver_jit(fun: Callable) -> Callable:
    """``equinox.filter_jit(fun)`` compiled with XLA:CPU's classic emitters for this
    program alone (an XLA compile option; other backends ignore it; traced inside an outer
    ``jit``, the call compiles with the outer program's options):
    for rotjax's solver programs (``C2Spline``'s Newton solve, the torque-minimal
    spline, ``fit_spline``), which compile faster *and* run faster with them (module
    docstring: a torque-minimal solve 0.51×, ``fit_spline`` 0.42–0.94×, ``C2Spline``
    0.94× the time). Element-wise kernels keep XLA's default, since some of them
    (``from_6d``) run slower with the classic emitters. ``XLA_FLAGS`` choosing the
    emitters leaves the choice to it."""
    return _SolverJit(fun)
