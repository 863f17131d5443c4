"""Euclidean cubic splines on ``R^n``, the building block of several rotation splines.

On a segment ``[t_i, t_{i+1}]`` of length ``h_i``, with ``u = (t − t_i)/h_i``, the cubic
Hermite interpolant with values ``y_i, y_{i+1}`` and slopes (``dy/dt``) ``m_i, m_{i+1}``
is ``c0 + c1 u + c2 u² + c3 u³`` with

    c0 = y_i,  c1 = h m_i,  c2 = 3Δ − 2h m_i − h m_{i+1},  c3 = −2Δ + h m_i + h m_{i+1},

``Δ = y_{i+1} − y_i`` (the Hermite basis written in powers of ``u``).

Slopes of the interpolating C² cubic spline (de Boor, *A Practical Guide to Splines*,
ch. IV, the slope form): continuity of ``y''`` at an interior knot reads, with
``d_i = Δ_i / h_i``,

    m_{i−1}/h_{i−1} + 2 (1/h_{i−1} + 1/h_i) m_i + m_{i+1}/h_i = 3 (d_{i−1}/h_{i−1} + d_i/h_i),

a symmetric, diagonally dominant tridiagonal system. Natural ends (``y'' = 0``) add
``(2 m_0 + m_1)/h_0 = 3 d_0/h_0`` and ``(m_{K−2} + 2 m_{K−1})/h_{K−2} = 3 d_{K−2}/h_{K−2}``;
clamped ends fix ``m_0`` and ``m_{K−1}``; periodic ends identify knot ``K−1`` with knot
0 (a cyclic system of size ``K − 1``, solved by Sherman–Morrison on top of the
tridiagonal solve; Press et al., *Numerical Recipes*, §2.7). The tridiagonal solves use
lineax (``TridiagonalLinearOperator``), shared by every column of the right-hand side.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rotjax._arrays import Array

__all__ = ["hermite", "spline_matrix", "solve_tridiagonal", "slopes"]


def hermite(y0: Array, y1: Array, m0: Array, m1: Array, h: Array) -> Array:
    """Power-basis coefficients ``(..., S, 4, n)`` in ``u`` of the cubic Hermite segments
    with end values ``y0, y1`` and end slopes ``m0, m1`` (each ``(..., S, n)``), lengths
    ``h (S,)``."""
    h = h[:, None]
    d = y1 - y0
    c2 = 3.0 * d - h * (2.0 * m0 + m1)
    c3 = -2.0 * d + h * (m0 + m1)
    return jnp.stack([y0, h * m0, c2, c3], axis=-2)


def spline_matrix(h: Array, boundary: str) -> tuple[Array, Array, Array]:
    """``(lower, diag, upper)`` of the slope system for segment lengths ``h (K−1,)``
    (``periodic``: the tridiagonal part of the cyclic system of size ``K−1``; its corner
    entries are ``1/h_{K−2}``)."""
    g = 1.0 / h
    if boundary == "periodic":
        diag = 2.0 * (g + jnp.roll(g, 1))
        return g[:-1], diag, g[:-1]
    inner = 2.0 * (g[:-1] + g[1:])
    if boundary == "natural":
        diag = jnp.concatenate([2.0 * g[:1], inner, 2.0 * g[-1:]])
        return g, diag, g
    one = jnp.ones_like(g[:1])
    zero = jnp.zeros_like(g[:1])
    diag = jnp.concatenate([one, inner, one])
    return jnp.concatenate([g[:-1], zero]), diag, jnp.concatenate([zero, g[1:]])


def solve_tridiagonal(lower: Array, diag: Array, upper: Array, b: Array) -> Array:
    """Solve ``A x = b`` for a tridiagonal ``A (K, K)`` and ``b (..., K, n)`` (every
    column shares ``A``). ``lower[i] = A[i+1, i]``, ``upper[i] = A[i, i+1]``.

    The Thomas algorithm (Golub and Van Loan, *Matrix Computations*, Algorithm 4.3.6),
    two ``lax.scan`` passes; no pivoting, for the diagonally dominant spline systems
    here. Not ``lineax``: its derivative rule solves with ``throw=True``, so a caller
    that linearizes a spline at a placeholder point (optimistix does, before its first
    step, with zeros for the operator) stopped with lineax's "non-finite input" error
    (:mod:`rotjax.fit`). A non-finite ``b`` gives a non-finite result."""
    if diag.shape[0] == 1:
        return b / diag[0]
    x = jnp.moveaxis(b, -2, 0)  # (K, ..., n)
    sub = jnp.concatenate([jnp.zeros_like(lower[:1]), lower])  # A[i, i−1]
    sup = jnp.concatenate([upper, jnp.zeros_like(upper[:1])])  # A[i, i+1]
    shape = (1,) * (x.ndim - 1)

    def forward(carry, item):
        c_prev, d_prev = carry
        a, bb, c, d = item
        m = bb - a * c_prev
        c_new = c / m
        d_new = (d - a.reshape(shape) * d_prev) / m.reshape(shape)
        return (c_new, d_new), (c_new, d_new)

    init = (jnp.zeros((), diag.dtype), jnp.zeros(x.shape[1:], x.dtype))
    _, (cs, ds) = jax.lax.scan(forward, init, (sub, diag, sup, x))

    def backward(x_next, item):
        c, d = item
        xi = d - c.reshape(shape) * x_next
        return xi, xi

    _, out = jax.lax.scan(backward, jnp.zeros(x.shape[1:], x.dtype), (cs, ds), reverse=True)
    return jnp.moveaxis(out, 0, -2)


def _solve_cyclic(h: Array, b: Array) -> Array:
    """Sherman–Morrison for the cyclic slope system of size ``K−1`` (``b (..., K−1, n)``)."""
    lower, diag, upper = spline_matrix(h, "periodic")
    n = diag.shape[0]
    corner = 1.0 / h[-1]  # A[0, n−1] = A[n−1, 0]
    if n <= 2:
        a = jnp.diag(diag) + jnp.diag(upper, 1) + jnp.diag(lower, -1)
        a = a.at[0, n - 1].add(corner).at[n - 1, 0].add(corner)
        return jnp.einsum("ij,...jn->...in", jnp.linalg.inv(a), b)
    gamma = -diag[0]
    d2 = diag.at[0].add(-gamma).at[n - 1].add(-corner * corner / gamma)
    u = jnp.zeros((n, 1), b.dtype).at[0, 0].set(gamma).at[n - 1, 0].set(corner)
    y = solve_tridiagonal(lower, d2, upper, b)
    z = solve_tridiagonal(lower, d2, upper, u)[:, 0]
    vy = y[..., 0, :] + (corner / gamma) * y[..., n - 1, :]
    vz = z[0] + (corner / gamma) * z[n - 1]
    return y - z[:, None] * (vy / (1.0 + vz))[..., None, :]


def slopes(
    h: Array,
    delta: Array,
    boundary: str = "natural",
    m_start: Array | None = None,
    m_end: Array | None = None,
) -> Array:
    """Knot slopes ``(..., K, n)`` of the C² cubic spline with increments
    ``delta (..., K−1, n)`` over segments ``h (K−1,)`` (module docstring); ``clamped``
    takes ``m_start, m_end (..., n)``; ``periodic`` returns ``m_{K−1} = m_0``."""
    g = (1.0 / h)[:, None]
    d = delta * g
    r = 3.0 * d * g  # 3 d_i / h_i
    if boundary == "periodic":
        rhs = r + jnp.roll(r, 1, axis=-2)
        m = _solve_cyclic(h, rhs)
        return jnp.concatenate([m, m[..., :1, :]], axis=-2)
    inner = r[..., :-1, :] + r[..., 1:, :]
    if boundary == "natural":
        rhs = jnp.concatenate([r[..., :1, :], inner, r[..., -1:, :]], axis=-2)
    else:
        shape = inner.shape[:-2] + (1, inner.shape[-1])
        first = jnp.broadcast_to(m_start[..., None, :], shape)
        last = jnp.broadcast_to(m_end[..., None, :], shape)
        rhs = jnp.concatenate([first, inner, last], axis=-2)
    return solve_tridiagonal(*spline_matrix(h, boundary), rhs)
