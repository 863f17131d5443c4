"""Neighborhood operators: choosing among the representatives of a rotation.

A rotation has two unit quaternions, ``q`` and ``−q``, and infinitely many rotation
vectors, ``n(θ + 2πk)``. Interpolating or blending between representatives picks a path;
these operators pick the representatives (the seed's "neighborhood preamble", §5, §7 and
Appendix B).
"""

from __future__ import annotations

import math
import operator

import jax
import jax.numpy as jnp

from rotjax._arrays import (
    Array,
    ArrayLike,
    broadcast_batch,
    broadcast_pair,
    check_last,
    safe_sqrt,
    split3,
)
from rotjax.conversions import _exp, _log
from rotjax.quaternion import _dot

__all__ = ["align", "unflip", "expmap_neighbors", "expmap_unwrap"]

_PI = math.pi
_TWO_PI = 2.0 * math.pi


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


def _align(q: Array, ref: Array) -> Array:
    d = _dot(q, ref)
    return q * jnp.where(d < 0, -1.0, 1.0).astype(q.dtype)[..., None]


def align(q: ArrayLike, ref: ArrayLike) -> Array:
    """``q`` or ``−q``, whichever lies in ``ref``'s hemisphere (``dot(result, ref) >= 0``;
    a tie, ``dot = 0``, keeps ``q``). Shapes ``(..., 4)`` broadcast to ``(..., 4)``.

    The sign flip is piecewise constant, so the derivative is that of ``±q``.
    """
    q = check_last(q, 4, "q")
    ref = check_last(ref, 4, "ref")
    broadcast_batch(("q", q.shape[:-1]), ("ref", ref.shape[:-1]))
    return _align(q, ref)


def _unflip(qs: Array) -> Array:
    """:func:`unflip` along axis −2 of ``(..., N, 4)``."""
    if qs.shape[-2] < 2:
        return qs
    a, b = qs[..., 1:, :], qs[..., :-1, :]
    d = _dot(a, b)
    step = jnp.where(d < 0, -1.0, 1.0).astype(qs.dtype)
    # S_i = s_1 ⋯ s_i, exact in floating point (products of ±1), S_0 = 1.
    ones = jnp.ones(step.shape[:-1] + (1,), qs.dtype)
    sign = jax.lax.stop_gradient(jnp.cumprod(jnp.concatenate([ones, step], axis=-1), axis=-1))
    return qs * sign[..., None]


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
    moved = jnp.moveaxis(qs, ax, -2)
    return jnp.moveaxis(_unflip(moved), -2, ax)


# -------------------------------------------------------------------- rotation vectors


def _reduce(r: Array) -> tuple[Array, Array, Array, Array]:
    """``log(exp(r))`` (the rotation vector of ``r``'s rotation, ``θ ∈ [0, π]``), with
    ``θ``, ``1/θ`` (1 at the identity) and the identity mask ``θ = 0``."""
    red = _log(_exp(r)).astype(r.dtype)
    x, y, z = split3(red)
    t2 = x * x + y * y + z * z
    ident = t2 == 0
    theta = safe_sqrt(t2)
    inv = 1.0 / jnp.where(ident, 1.0, theta)
    return red, theta, inv, ident


def _expmap_neighbors(r0: Array, r1: Array) -> tuple[Array, Array]:
    r0, t0, inv0, id0 = _reduce(r0)
    r1, t1, inv1, id1 = _reduce(r1)
    x0, y0, z0 = split3(r0)
    x1, y1, z1 = split3(r1)
    p = x0 * x1 + y0 * y1 + z0 * z1  # θ0 θ1 z
    # |B|² − |A|² = 4π (π − θ1 + z θ0), times θ1/(4π) ≥ 0 (the sign survives; 0 at θ1 = 0):
    # e_B = θ1 (π − θ1) + θ0 θ1 z, and likewise e_C. θ is clamped to π (rounding can give
    # π + 1 ulp), so that a tie at θ = π keeps A.
    c0 = jnp.minimum(t0, _PI)
    c1 = jnp.minimum(t1, _PI)
    e_b = c1 * (_PI - c1) + p
    e_c = c0 * (_PI - c0) + p
    b_ok = (e_b < 0) & ~id1
    c_ok = (e_c < 0) & ~id0
    # |B|² ≤ |C|²  ⇔  e_B/θ1 ≤ e_C/θ0  ⇔  e_B θ0 ≤ e_C θ1 (= (θ0θ1 + p)(θ0 − θ1) ≤ 0).
    use_b = b_ok & (~c_ok | (e_b * t0 <= e_c * t1))
    use_c = c_ok & ~use_b
    # r' = n (θ − 2π) = r (1 − 2π/θ); at θ = 0 it is never used (and is 0, finite).
    m0 = r0 * (1.0 - _TWO_PI * inv0)[..., None]
    m1 = r1 * (1.0 - _TWO_PI * inv1)[..., None]
    out0 = jnp.where(use_c[..., None], m0, r0)
    out1 = jnp.where(use_b[..., None], m1, r1)
    return out0, out1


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
    return _expmap_neighbors(r0, r1)


def _unit_or_x(v: Array) -> tuple[Array, Array]:
    """``(v/|v|, |v|)``, with ``(1, 0, 0)`` and 0 where ``v = 0`` (finite derivatives)."""
    x, y, z = split3(v)
    n2 = x * x + y * y + z * z
    zero = n2 == 0
    norm = safe_sqrt(n2)
    inv = 1.0 / jnp.where(zero, 1.0, norm)
    fallback = jnp.asarray([1.0, 0.0, 0.0], v.dtype)
    return jnp.where(zero[..., None], fallback, v * inv[..., None]), norm


def _expmap_unwrap(rs: Array) -> Array:
    """:func:`expmap_unwrap` along axis 0 of ``(N, ..., 3)``."""
    red, theta, inv, ident = _reduce(rs)
    if rs.shape[0] < 2:
        return red
    axes = red * inv[..., None]  # n, and 0 at identity keys

    def step(p, key):
        r, t, n, idk = key
        p_hat, _ = _unit_or_x(p)
        # An identity key takes p's direction, so that n (0 + 2πk) is the multiple of 2π
        # along p nearest p (k = round(|p|/2π), 0 for p = 0).
        n = jnp.where(idk[..., None], p_hat, n)
        nx, ny, nz = split3(n)
        px, py, pz = split3(p)
        k = jnp.round((px * nx + py * ny + pz * nz - t) / _TWO_PI)
        k = jax.lax.stop_gradient(k)
        # n (θ + 2πk) written as r + 2πk n: at an identity key with k = 0 the output is
        # the key itself, with the identity as its derivative.
        out = r + (_TWO_PI * k)[..., None] * n
        return out, out

    _, rest = jax.lax.scan(step, red[0], (red[1:], theta[1:], axes[1:], ident[1:]))
    return jnp.concatenate([red[:1], rest], axis=0)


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
    moved = jnp.moveaxis(rs, ax, 0)
    return jnp.moveaxis(_expmap_unwrap(moved), 0, ax)
