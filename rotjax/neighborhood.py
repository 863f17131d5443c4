"""Neighborhood operators: choosing among the representatives of a rotation.

A rotation has two unit quaternions, ``q`` and ``−q``, and infinitely many rotation
vectors, ``n(θ + 2πk)``. Interpolating or blending between representatives picks a path;
these operators pick the representatives (the seed's "neighborhood preamble", §5, §7 and
Appendix B).
"""

from __future__ import annotations

import operator

import jax.numpy as jnp

from rotjax._arrays import (
    Array,
    ArrayLike,
    broadcast_batch,
    broadcast_pair,
    check_last,
    compiled,
)
from rotjax._dtypes import accept_sixteen_bit
from rotjax._neighbors import _align, _expmap_neighbors, _expmap_unwrap, _unflip

__all__ = ["align", "unflip", "expmap_neighbors", "expmap_unwrap"]


def _sequence_axis(axis: object, arr: Array, name: str, n: int) -> int:
    """``axis`` as a non-negative index of a sequence axis of ``arr`` (shape
    ``(..., n)``): any axis but the trailing component axis. Raises ValueError naming
    ``axis`` (or ``name`` when ``arr`` has no sequence axis at all)."""
    try:
        ax = operator.index(axis)
    except TypeError:
        raise TypeError(f"axis: expected an int, got {type(axis).__name__}") from None
    if arr.ndim < 2:
        raise ValueError(
            f"{name}: expected shape (..., N, {n}) (a sequence), got shape {arr.shape}"
        )
    nd = arr.ndim
    if not (0 <= ax <= nd - 2 or -nd <= ax <= -2):
        raise ValueError(
            f"axis: expected a sequence axis of {name} (shape {arr.shape}), in [0, {nd - 2}]"
            f" or [{-nd}, -2] (any but the last, the components), got {axis}"
        )
    return ax % nd


# ------------------------------------------------------------------------ quaternions


def align(q: ArrayLike, ref: ArrayLike) -> Array:
    """``q`` or ``−q``, whichever lies in ``ref``'s hemisphere (``dot(result, ref) >= 0``;
    a tie, ``dot = 0``, keeps ``q``). Shapes ``(..., 4)`` broadcast to ``(..., 4)``.

    The sign flip is piecewise constant, so the derivative is that of ``±q``.
    """
    q = check_last(q, 4, "q")
    ref = check_last(ref, 4, "ref")
    broadcast_batch(("q", q.shape[:-1]), ("ref", ref.shape[:-1]))
    return compiled(_align)(q, ref)


def unflip(qs: ArrayLike, axis: int = -2) -> Array:
    """A quaternion sequence with every consecutive dot product ``>= 0``.

    ``qs`` is ``(..., N, 4)`` with the sequence along ``axis`` (default −2, the axis
    before the components; any axis but the last). Each output is ``±`` its input (the
    same rotation); the first is unchanged. With ``s_i = sign(q_i · q_{i−1})`` (``+1`` for
    a dot of 0, as in :func:`align`), output ``i`` is ``q_i · s_1 s_2 ⋯ s_i``: a
    cumulative product of signs in one pass, no Python loop, so it is jit-able and
    linear in ``N``. Then ``out_i · out_{i−1} = s_i (q_i · q_{i−1}) = |q_i · q_{i−1}|``.

    The signs are piecewise constant, so the derivative is that of ``±q_i``.
    """
    qs = check_last(qs, 4, "qs")
    ax = _sequence_axis(axis, qs, "qs", 4)
    return compiled(_unflip_along, ("ax",))(qs, ax=ax)


# -------------------------------------------------------------------- rotation vectors


def expmap_neighbors(r0: ArrayLike, r1: ArrayLike) -> tuple[Array, Array]:
    """The pair of rotation vectors for ``r0``'s and ``r1``'s rotations that are nearest
    each other in R³: the exponential-map neighborhood operator (the seed's Appendix B).

    ``r0``, ``r1``: ``(..., 3)`` rotation vectors of any length, batch shapes broadcast;
    returns ``(r0_out, r1_out)``, both of the broadcast shape ``(..., 3)``, with
    ``exp(r0_out) = exp(r0)`` and ``exp(r1_out) = exp(r1)`` as rotations.

    Each input is first reduced to ``r = θ n`` with ``θ ∈ [0, π]`` (``log(exp(r))``, the
    tie rule of :func:`rotjax.as_rotvec` at ``θ = π``); its other representative near
    the ball is ``r' = n (θ − 2π)``. Of the four pairs A ``(r0, r1)``, B ``(r0, r1')``,
    C ``(r0', r1)``, D ``(r0', r1')`` the one with the smallest Euclidean distance is
    returned; ties keep A, then B, then C. With ``θ0 = πu``, ``θ1 = πv``,
    ``z = n0 · n1``, the squared distances relative to A, in units of ``4π²``, are::

        d(A) = 0,  d(B) = 1 − v + z u,  d(C) = 1 − u + z v,  d(D) = (1 − z)(2 − u − v)

    The seed's Appendix B has d(A), d(B), d(C) right but prints
    ``d(D) = 2(z + 1) + (z − 1)(u + v)``; expanding ``|r0' − r1'|² − |r0 − r1|²`` gives
    the ``d(D)`` above instead, which is ``>= 0 = d(A)``, so D never wins (the seed's
    conclusion holds; its formula does not) and only A, B, C are compared. B beats C
    when ``d(B) − d(C) = (1 + z)(u − v) <= 0``. The decisions are made on the scaled
    forms ``θ1(π − θ1) + r0·r1`` (``∝ d(B)``) and ``θ0(π − θ0) + r0·r1`` (``∝ d(C)``),
    so no axis is ever divided out.

    At an identity key (``θ = 0``) the axis ``n``, and so ``r'``, is undefined; A is kept.
    No axis could do better: with ``u = 0``, ``d(B) = 1 − v >= 0``,
    ``d(C) = 1 + z v >= 0`` and ``d(D) = (1 − z)(2 − v) >= 0`` for every ``z``.

    Component-wise, jit-able and NaN-free with finite derivatives everywhere (identity
    keys, ``θ = π``, ``r1 = ±r0``): the choice is piecewise constant and ``1/θ`` uses a
    double where.
    """
    r0, r1 = broadcast_pair(r0, r1, 3, "r0", "r1")
    return compiled(_expmap_neighbors)(r0, r1)


def expmap_unwrap(rs: ArrayLike, axis: int = -2) -> Array:
    """A sequence of rotation vectors unwrapped to be continuous in R³.

    ``rs`` is ``(..., N, 3)`` with the sequence along ``axis`` (default −2, the axis
    before the components; any axis but the last); the result has the same shape, and
    each output is the same rotation as its input.

    Each key is first reduced to ``θ n`` with ``θ ∈ [0, π]`` (``log(exp(r))``); the first
    key stays as reduced; each later key becomes ``n (θ + 2πk)``, the representative
    nearest the previous *unwrapped* vector ``p``. Over real ``c``,
    ``|n c − p|² = c² − 2c (p·n) + |p|²`` is least at ``c = p·n``, and as a convex
    quadratic its best ``c = θ + 2πk`` on the lattice is the nearest one, so
    ``k = round((p·n − θ)/(2π))`` (``jnp.round``: an exact half rounds to even). These
    are all the representatives: at ``θ = π`` the set for ``−n`` is the same. An identity
    key (``θ = 0``, every axis) becomes the multiple of 2π along ``p`` nearest ``p``:
    ``2π round(|p|/2π) p/|p|``, and 0 when ``p = 0``.

    A ``lax.scan`` along the sequence, vectorized over the batch; jit-able. ``k`` is
    piecewise constant, so derivatives are those of ``n (θ + 2πk)`` for the chosen
    ``k``, finite everywhere (identity keys, ``θ = π``).
    """
    rs = check_last(rs, 3, "rs")
    ax = _sequence_axis(axis, rs, "rs", 3)
    return compiled(_expmap_unwrap_along, ("ax",))(rs, ax=ax)


def _unflip_along(qs: Array, ax: int) -> Array:
    return jnp.moveaxis(_unflip(jnp.moveaxis(qs, ax, -2)), -2, ax)


def _expmap_unwrap_along(rs: Array, ax: int) -> Array:
    return jnp.moveaxis(_expmap_unwrap(jnp.moveaxis(rs, ax, 0)), 0, ax)


# bfloat16 and float16 compute in float32 (rotjax._dtypes)
accept_sixteen_bit(globals(), __all__)
