"""Private helpers: shape checks, component split/stack, and safe math.

Every hot path in rotjax works on the components of ``(..., 4)`` and ``(..., 3)`` arrays
(``q[..., 0]``, ...) rather than on reductions over the last axis: see docs/conventions.md for
the measurement behind this rule.

The "double where" pattern used throughout: where a formula has a removable singularity
(``sin(x)/x`` at 0) the branch that is *not* taken still receives a safe input, so that
neither its value nor its derivative is NaN::

    small = x2 < threshold
    x2_safe = jnp.where(small, 1.0, x2)            # inner where: a harmless input
    out = jnp.where(small, series(x2), exact(x2_safe))   # outer where: pick the branch
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from rotjax import _checking

Array = jax.Array
ArrayLike = Any


def as_float_array(x: ArrayLike, name: str) -> Array:
    """``x`` as a floating JAX array (integers and Python scalars become the default float).

    Raises TypeError for non-numeric input, naming the argument.
    """
    if isinstance(x, jax.Array):
        arr = x
    else:
        try:
            # Evaluated now even under an outer jit: a Python or NumPy value stays a
            # concrete array, so the checks on it run and decisions on its value (a
            # smoothing of 0 in rotjax.fit) are made while tracing.
            with jax.ensure_compile_time_eval():
                arr = jnp.asarray(x)
        except (TypeError, ValueError) as err:
            raise TypeError(
                f"{name}: expected an array of floats, got {type(x).__name__}"
            ) from err
    if jnp.issubdtype(arr.dtype, jnp.complexfloating) or arr.dtype == jnp.bool_:
        raise TypeError(f"{name}: expected a real floating array, got dtype {arr.dtype}")
    if not jnp.issubdtype(arr.dtype, jnp.floating):
        with jax.ensure_compile_time_eval():
            arr = arr.astype(jnp.result_type(float))
    if _checking.active():
        arr = _checking.finite(arr, name)
    return arr


def check_last(
    x: ArrayLike, n: int, name: str, what: str = "", unit: bool | None = None
) -> Array:
    """Convert ``x`` and check that its trailing axis has size ``n`` (shapes are static,
    so this raises under ``jit`` too). Inside :func:`rotjax.checking`, a rotation
    argument (``unit``; by default, ``n = 4`` and a quaternion argument name) gets a
    runtime check of its norm."""
    arr = as_float_array(x, name)
    if arr.ndim < 1 or arr.shape[-1] != n:
        kind = f" ({what})" if what else ""
        raise ValueError(f"{name}: expected shape (..., {n}){kind}, got shape {arr.shape}")
    if unit is None:
        unit = n == 4 and name in _checking.QUATERNION_NAMES
    if unit and _checking.active():
        arr = _checking.unit(arr, name)
    return arr


def check_matrix(x: ArrayLike, name: str) -> Array:
    """Convert ``x`` and check for a trailing ``(3, 3)``."""
    arr = as_float_array(x, name)
    if arr.ndim < 2 or arr.shape[-2:] != (3, 3):
        raise ValueError(f"{name}: expected shape (..., 3, 3), got shape {arr.shape}")
    return arr


def broadcast_batch(*named: tuple[str, tuple[int, ...]]) -> tuple[int, ...]:
    """Broadcast leading (batch) shapes, raising ValueError that names the arguments."""
    try:
        return tuple(np.broadcast_shapes(*(s for _, s in named)))
    except ValueError:
        desc = ", ".join(f"{n} with batch shape {s}" for n, s in named)
        raise ValueError(
            f"{' and '.join(n for n, _ in named)}: batch shapes do not broadcast: {desc}"
        ) from None


def broadcast_pair(a: ArrayLike, b: ArrayLike, n: int, na: str, nb: str) -> tuple[Array, Array]:
    """Check two ``(..., n)`` arguments, cast them to a common dtype and broadcast them to
    one shape (ValueError naming the arguments otherwise)."""
    a = check_last(a, n, na)
    b = check_last(b, n, nb)
    batch = broadcast_batch((na, a.shape[:-1]), (nb, b.shape[:-1]))
    a, b = promote(a, b)
    return jnp.broadcast_to(a, batch + (n,)), jnp.broadcast_to(b, batch + (n,))


def promote(*arrays: Array) -> tuple[Array, ...]:
    """Cast to the common floating dtype."""
    dtype = jnp.result_type(*arrays)
    return tuple(a.astype(dtype) for a in arrays)


def split4(q: Array) -> tuple[Array, Array, Array, Array]:
    """The components of ``(..., 4)``, by one ``unstack``: its transpose (in a gradient)
    is one concatenate, where four ``q[..., i]`` transpose to four pads and their sum,
    which doubled the compile time of a loss's gradient (benchmarks/compile.py)."""
    return jnp.unstack(q, axis=-1)


def split3(v: Array) -> tuple[Array, Array, Array]:
    """The components of ``(..., 3)`` (see :func:`split4`)."""
    return jnp.unstack(v, axis=-1)


def stack(*components: Array) -> Array:
    """Stack scalar fields into a trailing axis (broadcasting them first).

    XLA fuses the stack into one loop but evaluates each column's expression separately,
    so a factor shared by several columns (an atan2, a sine) is recomputed per column:
    scale a sliced ``(..., 3)`` block by ``factor[..., None]`` instead.
    """
    comps = jnp.broadcast_arrays(*components)
    return jnp.stack(comps, axis=-1)


def stack_matrix(rows: tuple[tuple[Array, Array, Array], ...]) -> Array:
    """Stack nine fields, given row by row, into ``(..., 3, 3)``.

    Row by row on purpose: XLA:CPU leaves a nine-input concatenate unfused (11 kernels,
    twice the time of ``as_matrix`` stacked as three rows of three, measured by
    ``benchmarks/core.py``).
    """
    return jnp.stack([stack(*row) for row in rows], axis=-2)


def eps(dtype: Any) -> float:
    return float(jnp.finfo(dtype).eps)


def taylor_threshold(dtype: Any) -> float:
    """Squared-angle threshold below which the Taylor branches are used.

    Chosen so that a series truncated after its ``x**6`` term is exact to the dtype's
    precision (``x**8 / 10! < eps``), and the exact branch, whose autodiff derivative
    loses about ``eps / x**2`` relative accuracy, is only used where that loss is small.
    """
    return 1e-4 if jnp.finfo(dtype).bits == 64 else 2.5e-3


def sqrt_floor(dtype: Any) -> float:
    """``tiny^(2/3)`` of the dtype (1e-25 in float32, 1e-205 in float64): below it a
    squared norm is treated as 0, so that ``x2^(−3/2)`` in second derivatives of
    ``sqrt(x2)`` or ``v/|v|`` cannot overflow."""
    return float(jnp.finfo(dtype).tiny) ** (2.0 / 3.0)


def safe_sqrt(x2: Array) -> Array:
    """``sqrt(x2)`` for ``x2 >= 0`` with a zero (sub)gradient at 0 instead of inf/NaN.

    ``x2`` below :func:`sqrt_floor` counts as 0 (an absolute error below ``tiny^(1/3)``,
    2e-13 in float32), which keeps Hessians finite as well.
    """
    pos = x2 > sqrt_floor(x2.dtype)
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x2, 1.0)), 0.0)


def safe_atan2(y: Array, x: Array) -> Array:
    """``atan2(y, x)`` whose derivative is 0, not NaN, at ``y = x = 0`` (value 0)."""
    zero = (x == 0) & (y == 0)
    return jnp.where(zero, 0.0, jnp.arctan2(y, jnp.where(zero, 1.0, x)))


def cross3(a: Array, b: Array) -> Array:
    """``a × b`` for ``(..., 3)`` vectors, component-wise."""
    ax, ay, az = split3(a)
    bx, by, bz = split3(b)
    return stack(ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx)


def is_concrete(*arrays: Array) -> bool:
    """True when no argument is a tracer (values known: checks on them can raise)."""
    return not any(isinstance(a, jax.core.Tracer) for a in arrays)


def check_finite(x: Array, name: str) -> None:
    """On concrete values, raise ValueError if ``x`` has a NaN or inf, naming the argument
    and the first bad index. Traced values are not checked here; :func:`rotjax.checking`
    checks them at run time."""
    if not is_concrete(x):
        return
    # NumPy, not jnp: under an outer jit, jnp would stage even a constant's check.
    v = np.asarray(x)
    bad = ~np.isfinite(v)
    if np.any(bad):
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name}: expected finite values, got {v[where]} at index {where} "
            f"(shape {v.shape})"
        )


def check_pair(
    a: ArrayLike, b: ArrayLike, na: str, nb: str, sa: int, sb: int
) -> tuple[Array, Array]:
    """:func:`check_last` on both (trailing sizes ``sa``, ``sb``), then their batch shapes
    checked to broadcast; names in the errors."""
    a = check_last(a, sa, na)
    b = check_last(b, sb, nb)
    broadcast_batch((na, a.shape[:-1]), (nb, b.shape[:-1]))
    return a, b


def check_increasing(x: Array, name: str) -> None:
    """On concrete values, raise ValueError unless the 1-D ``x`` is strictly increasing,
    naming the argument and the first pair out of order."""
    if not is_concrete(x):
        return
    v = np.asarray(x)
    d = np.diff(v)
    if not np.all(d > 0):
        i = int(np.argmax(~(d > 0)))
        raise ValueError(f"{name}: expected strictly increasing values, got {name}[{i}] = "
                         f"{v[i]} >= {name}[{i + 1}] = {v[i + 1]}")


def safe_div(num: Array, den: Array) -> Array:
    """``num / den`` with 0 where ``den == 0``, and finite derivatives there."""
    zero = den == 0
    return jnp.where(zero, 0.0, num / jnp.where(zero, 1.0, den))


@functools.cache
def compiled(kernel: Callable, static: tuple[str, ...] = ()) -> Callable:
    """``jax.jit(kernel, static_argnames=static)``, one per kernel: a public function
    validates its arguments in Python and then calls this, so that an eager call runs one
    compiled program (one compile per shape, dtype and static options, then one
    dispatch) instead of dispatching, and on a new shape compiling, each of its
    primitives separately; inside an outer ``jit`` it is inlined. ``static``: the keyword
    arguments that choose the computation (flags, axis sequences); pass them by name."""
    return jax.jit(kernel, static_argnames=static)
