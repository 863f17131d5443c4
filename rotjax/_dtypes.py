"""16-bit floats (bfloat16, float16) at the public boundary: computed in float32.

rotjax's kernels pick their series thresholds, Newton steps and fitted polynomials for the
dtype's precision, and LAPACK's ``eigh`` and ``svd`` (the blends, means, 9D and 10D) have no
16-bit types. So a public function called with 16-bit floats computes in float32 and
returns the 16-bit dtype: its error is the rounding of a float32 result, at most about
half an ulp of the 16-bit type beyond float32's own error (``tests/test_dtypes.py``
measures every function; README, "Accuracy", has the table). Gradients flow through the
casts, so ``jax.grad`` of a bfloat16 loss is a bfloat16 gradient of the float32 math.

The output dtype is JAX's promotion of the floating input arrays (Python scalars are weak
and do not count, nor do NumPy arrays other than 16-bit ones: constants such as Davenport
axes): bfloat16 with float32 is float32 (computed as usual, no cast), bfloat16 with
float16 is float32. Only floating outputs are cast; flags stay boolean.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Iterable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

SIXTEEN_BIT = (jnp.dtype(jnp.bfloat16), jnp.dtype(jnp.float16))


def _float_dtype(x: Any):
    """The dtype of a floating array leaf (JAX or NumPy), else None."""
    if isinstance(x, jax.Array | np.ndarray | np.generic) and jnp.issubdtype(x.dtype, jnp.floating):
        return jnp.dtype(x.dtype)
    return None


def _promoted(leaves: Iterable[Any]):
    """JAX's promotion of the floating JAX arrays and the 16-bit NumPy ones (other NumPy
    arrays are constants, such as Davenport axes, that do not set the result's dtype)."""
    dtypes = []
    for x in leaves:
        d = _float_dtype(x)
        if d is not None and (isinstance(x, jax.Array) or d in SIXTEEN_BIT):
            dtypes.append(d)
    return jnp.result_type(*dtypes) if dtypes else None


def in_float32(fn: Callable) -> Callable:
    """Wrap a public function so that 16-bit float inputs compute in float32 (module
    docstring); any other call goes straight through."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        target = _promoted(jax.tree.leaves((args, kwargs)))
        if target is None or jnp.dtype(target) not in SIXTEEN_BIT:
            return fn(*args, **kwargs)

        def up(x):
            d = _float_dtype(x)
            return x.astype(jnp.float32) if d is not None and d in SIXTEEN_BIT else x

        def down(y):
            d = _float_dtype(y)
            return y.astype(target) if d is not None else y

        args, kwargs = jax.tree.map(up, (args, kwargs))
        return jax.tree.map(down, fn(*args, **kwargs))

    return wrapper


def accept_sixteen_bit(namespace: dict[str, Any], names: Iterable[str]) -> None:
    """Replace each plain function ``namespace[name]`` by :func:`in_float32` of it (called
    at the end of a public module, over its ``__all__``); aliases of one function stay
    one object."""
    wrapped: dict[int, Callable] = {}
    for name in names:
        fn = namespace[name]
        if inspect.isfunction(fn):
            if id(fn) not in wrapped:
                wrapped[id(fn)] = in_float32(fn)
            namespace[name] = wrapped[id(fn)]
