"""XLA:CPU compile settings: :func:`fast_cpu_compile`.

Nearly all of the time a new shape costs on CPU is XLA's code generation, and most of
that goes to the per-fusion kernels of XLA:CPU's MLIR fusion emitters (the default in
current jaxlib). Its classic LLVM emitters (``--xla_cpu_use_fusion_emitters=false``)
compile rotjax's programs in about 0.6× the time. Measured on a 2-core Xeon, jaxlib
0.10.2, by ``python -m benchmarks.compile --xla --audit`` (both settings side by side,
each in a fresh process):

- compile, all 28 entry points of the benchmark together: 110.6 s → 74.1 s (0.67×);
  ``rotjax audit`` 54.8 s → 34.1 s; ``C2Spline`` 2.60 s → 1.44 s; a torque-minimal
  solve 10.4 s → 6.2 s; ``fit_spline`` (CatmullRom) 10.8 s → 7.0 s;
- the calls after compile: the large programs faster (``fit_spline`` ExpMapSpline
  0.43×, the torque-minimal solve 0.46×, ``C2Spline`` 0.88×); element-wise functions
  on 2²⁰ rotations mostly as fast or faster (``multiply`` 0.32×, ``as_euler`` 0.51×,
  ``log_lerp`` 0.77×, ``nlerp`` 0.97×) but ``from_6d`` 1.74× slower (29 → 51 ms).

So it is a choice, not a default: rotjax's own command (``rotjax audit``) and its test
suite make it, a user's program may. The flag lives in ``XLA_FLAGS``, which XLA reads
once, when the first computation starts the backend; so it can only be chosen before
then, and it applies to the whole process.
"""

from __future__ import annotations

import mmap
import os
from collections.abc import MutableMapping
from pathlib import Path

__all__ = ["fast_cpu_compile", "FAST_CPU_COMPILE_FLAG"]

FAST_CPU_COMPILE_FLAG = "--xla_cpu_use_fusion_emitters=false"
_FLAG_NAME = FAST_CPU_COMPILE_FLAG[2:].split("=")[0]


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


def fast_cpu_compile(environ: MutableMapping[str, str] | None = None) -> bool:
    """Ask XLA:CPU for its classic LLVM fusion emitters, which compile faster (module
    docstring), by adding ``FAST_CPU_COMPILE_FLAG`` to ``XLA_FLAGS``.

    Call it before the process's first JAX computation (importing ``jax`` and ``rotjax``
    is fine). It changes nothing, and returns ``False``, when ``XLA_FLAGS`` already
    chooses the emitters either way (the user's choice stands), when the installed jaxlib
    does not know the flag, or when the backend has already started (the flag would be
    read too late). Returns ``True`` when the flag is in effect from now on. Other
    backends (GPU, TPU) ignore it. ``environ`` (default ``os.environ``) is the mapping to
    edit, for subprocesses and tests.

    ``rotjax audit`` and the test suite call it; set ``ROTJAX_XLA_DEFAULTS=1`` to run
    them on XLA's defaults instead.
    """
    env = os.environ if environ is None else environ
    flags = env.get("XLA_FLAGS", "")
    if _FLAG_NAME in flags:
        return False
    if environ is None and _backend_started():
        return False
    if not _jaxlib_knows(_FLAG_NAME):
        return False
    env["XLA_FLAGS"] = f"{flags} {FAST_CPU_COMPILE_FLAG}".strip()
    return True


def wanted() -> bool:
    """``False`` when the process asked for XLA's defaults (``ROTJAX_XLA_DEFAULTS=1``)."""
    return os.environ.get("ROTJAX_XLA_DEFAULTS", "") not in ("1", "true", "yes")
