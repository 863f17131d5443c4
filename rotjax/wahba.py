"""Wahba's problem: :func:`align_vectors`, the rotation that best maps one set of vectors
onto another (scipy's ``Rotation.align_vectors``, its argument order and its ``rssd``).

Davenport's q-method (Davenport 1968; Markley and Crassidis, "Fundamentals of spacecraft
attitude determination and control", 2014, §5.5): with ``B = Σ w_i a_i b_iᵀ`` (3×3),
``Σ w_i aᵢᵀ R(q) bᵢ = qᵀ K q`` for the symmetric 4×4

    K = [[tr B, zᵀ], [z, B + Bᵀ − tr B · I]],   z = (B₃₂ − B₂₃, B₁₃ − B₃₁, B₂₁ − B₁₂)ᵀ

(scalar first, Hamilton product, active rotation ``R(q)``: the sign of ``z`` is this
convention's, checked against scipy in ``tests/test_wahba.py``), so the minimizer of
``Σ w_i |a_i − R b_i|²`` is the unit eigenvector of ``K``'s largest eigenvalue, found as
the smallest of ``−K`` by the eigenvector of :func:`rotjax.from_10d`, whose derivatives
are finite at repeated eigenvalues.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from rotjax._arrays import (
    Array,
    ArrayLike,
    as_float_array,
    broadcast_batch,
    check_last,
    compiled,
    is_concrete,
    safe_sqrt,
)
from rotjax._dtypes import accept_sixteen_bit
from rotjax._matrix import _smallest_eigenvector
from rotjax._quat import _normalize, _rotate

__all__ = ["align_vectors"]


def _minimal_rotation(a: Array, b: Array) -> Array:
    """The shortest-arc rotation taking the direction of ``b (..., 3)`` to that of ``a``:
    ``normalize(|a||b| + a·b, b × a)``; for opposite directions, a half turn about an axis
    perpendicular to ``b`` (the one nearest the coordinate axis least aligned with ``b``);
    for a zero vector, the identity."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    na = safe_sqrt(ax * ax + ay * ay + az * az)
    nb = safe_sqrt(bx * bx + by * by + bz * bz)
    w = na * nb + ax * bx + ay * by + az * bz
    cx, cy, cz = by * az - bz * ay, bz * ax - bx * az, bx * ay - by * ax
    scale = na * nb
    opposite = (w <= 1e-6 * scale) & (scale > 0)
    # a perpendicular of b: b × e_k for the axis e_k least aligned with b
    ex = (jnp.abs(bx) <= jnp.abs(by)) & (jnp.abs(bx) <= jnp.abs(bz))
    ey = ~ex & (jnp.abs(by) <= jnp.abs(bz))
    px = jnp.where(ex, 0.0, jnp.where(ey, -bz, by))
    py = jnp.where(ex, bz, jnp.where(ey, 0.0, -bx))
    pz = jnp.where(ex, -by, jnp.where(ey, bx, 0.0))
    q = jnp.stack([jnp.where(opposite, 0.0, w), jnp.where(opposite, px, cx),
                   jnp.where(opposite, py, cy), jnp.where(opposite, pz, cz)], -1)
    return _normalize(q)


def align_vectors(
    a: ArrayLike, b: ArrayLike, weights: ArrayLike | None = None
) -> tuple[Array, Array]:
    """The rotation ``q (..., 4)`` minimizing ``Σ_i w_i |a_i − rotate(q, b_i)|²``, and the
    root of that sum at the optimum, ``rssd (...)`` (scipy's ``align_vectors(a, b,
    weights)``: ``a`` is the target frame, ``b`` the vectors to rotate).

    Shapes: ``a, b (..., N, 3)`` with batch shapes that broadcast, ``weights (..., N)``
    (default ones, non-negative). ``N ≥ 2``: Davenport's q-method (module docstring),
    canonical sign ``w ≥ 0``. ``N = 1``: the minimal (shortest-arc) rotation taking the
    direction of ``b`` to that of ``a``, as scipy returns (opposite vectors: a half turn
    about a perpendicular of ``b``). Degenerate inputs give finite answers: if the
    optimum is not unique (all vectors collinear, or zero weights and vectors) the value
    is LAPACK's choice of eigenvector and its derivative is zero; zero vectors count as
    nothing. Differentiable in ``a``, ``b`` and ``weights`` (finite everywhere; the
    ``rssd``'s derivative is zero at a perfect fit, where the root has a cone).
    """
    a = check_last(as_float_array(a, "a"), 3, "a", "vectors")
    b = check_last(as_float_array(b, "b"), 3, "b", "vectors")
    if a.ndim < 2 or b.ndim < 2 or a.shape[-2] != b.shape[-2]:
        raise ValueError(f"a and b: expected shapes (..., N, 3) with the same N, got "
                         f"{a.shape} and {b.shape}")
    n = a.shape[-2]
    if n < 1:
        raise ValueError("a and b: expected at least one vector pair, got N = 0")
    dtype = jnp.result_type(a.dtype, b.dtype)
    if weights is None:
        w = jnp.ones((n,), dtype)
    else:
        w = as_float_array(weights, "weights")
        if w.shape[-1:] != (n,):
            raise ValueError(f"weights: expected shape (..., N) with N = {n}, got shape "
                             f"{w.shape}")
        if is_concrete(w) and np.any(np.asarray(w) < 0):  # traced: not checked
            raise ValueError("weights: expected non-negative weights, got a negative one")
        dtype = jnp.result_type(dtype, w.dtype)
    broadcast_batch(("a", a.shape[:-2]), ("b", b.shape[:-2]), ("weights", w.shape[:-1]))
    return compiled(_align_vectors)(a.astype(dtype), b.astype(dtype), w.astype(dtype))


def _align_vectors(a: Array, b: Array, w: Array) -> tuple[Array, Array]:
    """:func:`align_vectors` on validated arrays of one dtype (one compiled kernel)."""
    n = a.shape[-2]
    if n == 1:
        q = _minimal_rotation(a[..., 0, :], b[..., 0, :])
    else:
        bm = jnp.sum(w[..., :, None, None] * a[..., :, :, None] * b[..., :, None, :], -3)
        tr = bm[..., 0, 0] + bm[..., 1, 1] + bm[..., 2, 2]
        z = jnp.stack([bm[..., 2, 1] - bm[..., 1, 2], bm[..., 0, 2] - bm[..., 2, 0],
                       bm[..., 1, 0] - bm[..., 0, 1]], -1)
        s = bm + jnp.swapaxes(bm, -1, -2) - tr[..., None, None] * jnp.eye(3, dtype=a.dtype)
        top = jnp.concatenate([tr[..., None], z], -1)[..., None, :]
        bottom = jnp.concatenate([z[..., :, None], s], -1)
        k = jnp.concatenate([top, bottom], -2)
        q = _smallest_eigenvector(-k)
    r = a - _rotate(q[..., None, :], b)
    rssd = safe_sqrt(jnp.sum(w * jnp.sum(r * r, -1), -1))
    return q, rssd


# bfloat16 and float16 compute in float32 (rotjax._dtypes)
accept_sixteen_bit(globals(), __all__)
