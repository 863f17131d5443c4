"""Quaternion algebra: the one implementation of each operation, reused everywhere.

Quaternions are ``(..., 4)`` arrays, scalar first ``(w, x, y, z)``, with the Hamilton
product (``i² = j² = k² = ijk = −1``). Unit quaternions represent rotations, and ``q`` and
``−q`` are the same rotation. Leading dimensions broadcast as in NumPy; results keep the
input dtype. All functions are written component-wise (no reductions over the size-4
axis) and are safe under ``jit``, ``vmap``, ``grad``, ``jacfwd``, ``jacrev``, ``hessian``.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from rotjax._arrays import (
    Array,
    ArrayLike,
    as_float_array,
    broadcast_batch,
    check_last,
    check_pair,
    compiled,
    is_concrete,
)
from rotjax._dtypes import accept_sixteen_bit
from rotjax._lie import _exp, _log
from rotjax._quat import (
    _angle,
    _conj,
    _distance,
    _dot,
    _hemisphere_sign,
    _mul,
    _norm2,
    _normalize,
    _rotate,
)

__all__ = [
    "multiply",
    "conjugate",
    "inverse",
    "normalize",
    "canonicalize",
    "rotate",
    "identity",
    "random",
    "dot",
    "angle",
    "magnitude",
    "distance",
    "power",
    "approx_equal",
]


def multiply(p: ArrayLike, q: ArrayLike) -> Array:
    """Hamilton product ``p ⊗ q``: the rotation that applies ``q`` first, then ``p``.

    Shapes ``(..., 4)`` and ``(..., 4)`` broadcast to ``(..., 4)``.
    ``as_matrix(multiply(p, q)) == as_matrix(p) @ as_matrix(q)``.
    """
    p, q = check_pair(p, q, "p", "q", 4, 4)
    return compiled(_mul)(p, q)


def conjugate(q: ArrayLike) -> Array:
    """``(w, −x, −y, −z)``; the inverse rotation for unit ``q``. Shape ``(..., 4)``."""
    return compiled(_conj)(check_last(q, 4, "q"))


def inverse(q: ArrayLike) -> Array:
    """``q* / |q|²``, the multiplicative inverse, also for non-unit ``q``.

    Shape ``(..., 4)``. The zero quaternion has no inverse; it maps to zero (finite, with
    zero derivatives) rather than NaN.
    """
    return compiled(_inverse)(check_last(q, 4, "q", unit=False))


def _inverse(q: Array) -> Array:
    n2 = _norm2(q)
    zero = n2 == 0
    inv = jnp.where(zero, 0.0, 1.0 / jnp.where(zero, 1.0, n2))
    return _conj(q) * inv[..., None]


def normalize(q: ArrayLike) -> Array:
    """``q / |q|``; the zero quaternion maps to the identity ``(1, 0, 0, 0)``, never NaN.

    Shape ``(..., 4)``. The derivative is that of ``q / |q|`` (zero at ``q = 0``).
    """
    return compiled(_normalize)(check_last(q, 4, "q", unit=False))


def canonicalize(q: ArrayLike) -> Array:
    """The representative of ``±q`` with ``w > 0``; for ``w = 0``, the first non-zero of
    ``x, y, z`` is positive (scipy's tie rule). Shape ``(..., 4)``."""
    return compiled(_canonicalize)(check_last(q, 4, "q"))


def _canonicalize(q: Array) -> Array:
    return q * _hemisphere_sign(q)[..., None]


def rotate(q: ArrayLike, v: ArrayLike) -> Array:
    """Rotate vectors: ``vec(q ⊗ (0, v) ⊗ q*)`` for unit ``q`` (active rotation).

    Shapes ``q (..., 4)`` and ``v (..., 3)`` broadcast to ``(..., 3)``;
    ``rotate(q, v) == as_matrix(q) @ v``. ``q`` must be a unit quaternion (a non-unit one
    also scales; normalize first if unsure).
    """
    q, v = check_pair(q, v, "q", "v", 4, 3)
    return compiled(_rotate)(q, v)


def identity(shape: tuple[int, ...] | int = (), dtype: Any = None) -> Array:
    """Identity quaternions ``(1, 0, 0, 0)`` of shape ``shape + (4,)``."""
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    dtype = jnp.result_type(float) if dtype is None else jnp.dtype(dtype)
    return compiled(_identity, ("shape", "dtype"))(shape=shape, dtype=dtype)


def _identity(*, shape: tuple[int, ...], dtype: Any) -> Array:
    return jnp.zeros(shape + (4,), dtype).at[..., 0].set(1.0)


def random(key: Array, shape: tuple[int, ...] | int = (), dtype: Any = None) -> Array:
    """Uniformly distributed (Haar) random rotations of shape ``shape + (4,)``.

    A normalized 4D standard normal is uniform on S³ (and so on SO(3)); the result is not
    canonicalized. ``key`` is a JAX PRNG key (``jax.random.key`` or ``PRNGKey``).
    """
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    dtype = jnp.result_type(float) if dtype is None else jnp.dtype(dtype)
    return compiled(_random, ("shape", "dtype"))(key, shape=shape, dtype=dtype)


def _random(key: Array, *, shape: tuple[int, ...], dtype: Any) -> Array:
    return _normalize(jax.random.normal(key, shape + (4,), dtype))


def dot(p: ArrayLike, q: ArrayLike) -> Array:
    """4D dot product ``p · q``; shapes ``(..., 4)`` broadcast to ``(...)``."""
    p, q = check_pair(p, q, "p", "q", 4, 4)
    return compiled(_dot)(p, q)


def angle(q: ArrayLike) -> Array:
    """Rotation angle ``θ = 2·atan2(|vec q|, |w|)`` in ``[0, π]``, shape ``(...)``.

    Stable at 0 and π (no ``acos``) and independent of the scale of ``q``. The angle is a
    cone at θ = 0 and at θ = π, where it has no derivative: there the gradient is the zero
    subgradient, never NaN.
    """
    return compiled(_angle)(check_last(q, 4, "q"))


def distance(p: ArrayLike, q: ArrayLike) -> Array:
    """Geodesic distance on SO(3): the rotation angle of ``p* ⊗ q``, in ``[0, π]``.

    ``2·atan2(|vec(p* ⊗ q)|, |w(p* ⊗ q)|)`` (docs/conventions.md); invariant under ``p → −p``
    and ``q → −q``; zero subgradient at 0 and π (see :func:`angle`).
    """
    p, q = check_pair(p, q, "p", "q", 4, 4)
    return compiled(_distance)(p, q)


#: ``magnitude(q)``: scipy's name for the rotation angle; the same function as :func:`angle`.
magnitude = angle


def power(q: ArrayLike, s: ArrayLike) -> Array:
    """``q^s``: the rotation about ``q``'s axis by ``s`` times its angle, for real ``s``.

    ``q^s = exp(s · log q)`` with ``log q = θ n`` the principal rotation vector, ``θ ∈ [0,
    π]`` (:func:`rotjax.as_rotvec`: ``q`` normalized, put in the ``w ≥ 0`` hemisphere, at
    exactly θ = π the axis of the tie rule), so ``q`` and ``−q`` give the same result:
    scipy's ``Rotation.__pow__`` (``(r ** s).as_rotvec() == s * r.as_rotvec()``). ``q^0``
    is the identity, ``q^1`` the rotation ``q``, ``q^−1`` its inverse, and ``q^a ⊗ q^b =
    q^(a+b)``; ``power(q, t)`` for ``t ∈ [0, 1]`` is slerp from the identity. Shapes:
    ``q (..., 4)`` and ``s (...)`` broadcast, result ``(..., 4)`` in ``q``'s dtype.
    Derivatives are those of ``log`` and ``exp`` (finite at the identity and at π; at π
    the axis, and so ``q^s`` for ``s ≠ ±1``, jumps with the sign of ``w``).
    """
    q = check_last(q, 4, "q")
    s = as_float_array(s, "s")
    broadcast_batch(("q", q.shape[:-1]), ("s", s.shape))
    return compiled(_power)(q, s)


def _power(q: Array, s: Array) -> Array:
    return _exp(_log(q) * s.astype(q.dtype)[..., None]).astype(q.dtype)


def approx_equal(p: ArrayLike, q: ArrayLike, atol: float | None = None) -> Array:
    """Whether ``p`` and ``q`` are the same rotation within ``atol`` radians:
    ``distance(p, q) <= atol``, a boolean array ``(...)`` (shapes broadcast). ``q`` and
    ``−q`` are equal.

    ``atol=None``: ``max(1e-8, 16 eps)`` for the inputs' dtype, scipy's ``1e-8`` in
    float64 and sixteen roundings' worth below it (float32: 1.9e-6 rad; the angle of two
    roundings of one rotation is a few eps, since the distance takes ``atan2`` of the
    vector part, exact to rounding near 0). Not differentiable (a comparison).
    """
    p, q = check_pair(p, q, "p", "q", 4, 4)
    dtype = jnp.result_type(p.dtype, q.dtype)
    if atol is None:
        atol = max(1e-8, 16.0 * float(jnp.finfo(dtype).eps))
    atol = as_float_array(atol, "atol")
    if is_concrete(atol) and not np.all(np.asarray(atol) >= 0):
        raise ValueError(f"atol: expected a tolerance >= 0 radians, got {atol}")
    return compiled(_approx_equal)(p, q, atol)


def _approx_equal(p: Array, q: Array, atol: Array) -> Array:
    return _distance(p, q) <= atol


# bfloat16 and float16 compute in float32 (rotjax._dtypes)
accept_sixteen_bit(globals(), __all__)
