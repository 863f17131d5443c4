"""Block-banded linear algebra: materialize a block-banded operator with a few
Jacobian-vector products, factor it by block LU, and a lineax solver built on both.

A matrix of ``n × n`` blocks of size ``b × b`` is block-banded with half-bandwidth ``w``
when block ``(i, j)`` vanishes for ``|i − j| > w`` (a block-tridiagonal matrix has
``w = 1``). It is stored as ``band (n, 2w + 1, b, b)`` with ``band[i, d] = A[i, i + d − w]``
(zero outside the matrix).

*Materialization by colouring* (Curtis, Powell and Reid, "On the estimation of sparse
Jacobian matrices", 1974): block columns ``i ≡ c (mod 2w + 1)`` never share a block row,
so the ``(2w + 1) b`` products ``A e`` with ``e`` the sum of unit vectors of component
``j`` over the blocks of one colour ``c`` give every non-zero block:
``A[r, i][:, j] = (A e_{c, j})[r]`` for the unique ``i ≡ c`` within ``w`` of ``r``.
For a Jacobian that is ``(2w + 1) b`` forward-mode passes however large ``n`` is.

*Block LU without pivoting* (Golub and Van Loan, *Matrix Computations*, §4.5, band
Gaussian elimination, applied to blocks): ``L`` keeps the lower and ``U`` the upper
bandwidth ``w``; one ``lax.scan`` over block rows factors and forward-substitutes, a
reverse scan back-substitutes; ``O(n w² b³)`` work. No pivoting across blocks: meant for
block-diagonally dominant or symmetric positive definite matrices (spline systems,
damped normal equations); each diagonal block is inverted exactly.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import optimistix as optx

from rotjax._arrays import Array
from rotjax._matrix import _inverse, _mm_summed, _mv_summed, _safe_inverse

__all__ = [
    "probes",
    "materialize",
    "band_transpose",
    "factor",
    "solve",
    "BlockBanded",
    "SymmetricImplicitAdjoint",
]


def probes(n: int, b: int, p: int, dtype) -> Array:
    """The colouring's probes ``(p, b, n, b)``: ``probes[c, j] = Σ_{i ≡ c (mod p)} e_{i, j}``,
    the sum of the unit vectors of component ``j`` over the blocks of colour ``c``."""
    colour = jnp.arange(n) % p
    out = (colour[None, None, :, None] == jnp.arange(p)[:, None, None, None]) & (
        jnp.arange(b)[None, :, None, None] == jnp.arange(b)[None, None, None, :]
    )
    return out.astype(dtype)


def materialize(mv, n: int, b: int, w: int, dtype) -> Array:
    """``band (n, 2w + 1, b, b)`` of the linear map ``mv: (n, b) -> (n, b)``, known to be
    block-banded with half-bandwidth ``w``, from ``(2w + 1) b`` products (module
    docstring)."""
    p = 2 * w + 1
    blocks = jnp.arange(n)
    ys = jax.vmap(jax.vmap(mv))(probes(n, b, p, dtype))  # (p, j, n rows, b out)
    d = jnp.arange(p)
    cols = blocks[:, None] + d[None, :] - w  # (n, p): column block of band[r, d]
    c = cols % p
    blk = ys[c, :, blocks[:, None], :]  # (n, p, j, b out)
    blk = jnp.swapaxes(blk, -1, -2)  # (n, p, out, j)
    inside = (cols >= 0) & (cols < n)
    return jnp.where(inside[:, :, None, None], blk, 0.0)


def band_transpose(band: Array) -> Array:
    """The band of ``Aᵀ``: ``Aᵀ[i, i + d − w] = A[i + d − w, i]ᵀ = band[i + d − w, 2w − d]ᵀ``."""
    n, p = band.shape[:2]
    w = (p - 1) // 2
    rows = jnp.arange(n)[:, None] + jnp.arange(p)[None, :] - w
    inside = (rows >= 0) & (rows < n)
    t = band[jnp.clip(rows, 0, n - 1), (p - 1) - jnp.arange(p)[None, :]]
    return jnp.where(inside[:, :, None, None], jnp.swapaxes(t, -1, -2), 0.0)


def factor(band: Array, safe: bool = False) -> tuple[Array, Array, Array]:
    """Block LU of a band: ``(L (n, w, b, b), U (n, w + 1, b, b), Uinv (n, b, b))`` with
    ``L[i, k] = L_{i, i − w + k}`` (unit lower, diagonal implicit), ``U[i, k] = U_{i, i + k}``
    and ``Uinv[i] = U_{i, i}⁻¹``. ``safe``: a pivot block singular to working precision
    (:func:`rotjax._matrix._safe_inverse`) is inverted as the identity, so that the result
    stays finite (and wrong) instead of inf or NaN."""
    n, p, b, _ = band.shape
    w = (p - 1) // 2
    eye = jnp.eye(b, dtype=band.dtype)

    def row(carry, a):
        # carry: U rows i−w … i−1 as (w, w + 1, b, b) and their inverse diagonals (w, b, b)
        u_prev, uinv_prev = carry
        lrow = []
        for k in range(w):  # L[i, i − w + k], j = i − w + k
            acc = a[k]
            for m in range(k):  # Σ over l = i − w + m < j of L[i, l] U[l, j]
                acc = acc - _mm_summed(lrow[m], u_prev[m, k - m])
            lrow.append(_mm_summed(acc, uinv_prev[k]))
        urow = []
        for k in range(w + 1):  # U[i, i + k]
            acc = a[w + k]
            for m in range(w):  # l = i − w + m, U[l, i + k] = u_prev[m, w − m + k]
                off = w - m + k
                if off <= w:
                    acc = acc - _mm_summed(lrow[m], u_prev[m, off])
            urow.append(acc)
        urow = jnp.stack(urow)
        uinv = _safe_inverse(urow[0])[0] if safe else _inverse(urow[0])
        lrow = jnp.stack(lrow) if w else jnp.zeros((0, b, b), band.dtype)
        u_new = jnp.concatenate([u_prev[1:], urow[None]], axis=0)
        uinv_new = jnp.concatenate([uinv_prev[1:], uinv[None]], axis=0)
        return (u_new, uinv_new), (lrow, urow, uinv)

    u0 = jnp.zeros((w, w + 1, b, b), band.dtype)
    uinv0 = jnp.broadcast_to(eye, (w, b, b))
    _, (lo, up, uinv) = jax.lax.scan(row, (u0, uinv0), band)
    return lo, up, uinv


def solve(factors: tuple[Array, Array, Array], rhs: Array) -> Array:
    """Solve ``A x = rhs`` for ``rhs (n, b)`` from :func:`factor`'s output."""
    lo, up, uinv = factors
    n, w = lo.shape[:2]
    b = rhs.shape[-1]

    def fwd(prev, item):  # y_i = r_i − Σ L[i, i − w + k] y_{i − w + k}
        lrow, r = item
        y = r
        for k in range(w):
            y = y - _mv_summed(lrow[k], prev[k])
        return jnp.concatenate([prev[1:], y[None]], axis=0), y

    _, y = jax.lax.scan(fwd, jnp.zeros((w, b), rhs.dtype), (lo, rhs))

    def back(nxt, item):  # x_i = U_ii⁻¹ (y_i − Σ_{k ≥ 1} U[i, i + k] x_{i + k})
        urow, ui, yi = item
        acc = yi
        for k in range(1, w + 1):
            acc = acc - _mv_summed(urow[k], nxt[k - 1])
        x = _mv_summed(ui, acc)
        return jnp.concatenate([x[None], nxt[:-1]], axis=0), x

    _, x = jax.lax.scan(back, jnp.zeros((w, b), rhs.dtype), (up, uinv, y), reverse=True)
    return x


class BlockBanded(lx.AbstractLinearSolver):
    """A lineax solver for square operators on ``(n, b)`` arrays that are block-banded
    with half-bandwidth ``bandwidth`` (in blocks): ``init`` materializes the band by
    colouring (``(2w + 1) b`` operator products) and factors it; ``compute`` is two
    scans. Transposes for implicit differentiation by transposing the band.

    ``refine > 0`` is for operators that are only *nearly* banded (blocks decaying away
    from the diagonal, as the normal equations of a spline fitted through a global solve):
    the band read by colouring is then an approximation ``M`` of the operator ``A`` (the
    dropped blocks, and those folded onto the band by the colouring), and ``refine`` steps
    of iterative refinement ``x ← x + M⁻¹ (b − A x)`` (one product with ``A`` each) make
    the solve exact to the extent that ``‖I − M⁻¹A‖ < 1`` contracts (Golub and Van Loan,
    *Matrix Computations*, §3.5.3, with ``M`` as the approximate factorization)."""

    bandwidth: int = eqx.field(static=True, default=1)
    refine: int = eqx.field(static=True, default=0)
    #: Singular pivot blocks inverted as the identity (:func:`factor`): for a solve that
    #: may meet a placeholder operator of zeros, where lineax would raise on the NaN.
    safe: bool = eqx.field(static=True, default=False)

    def init(self, operator: lx.AbstractLinearOperator, options: dict[str, Any]):
        del options
        struct = operator.in_structure()
        if struct.shape != operator.out_structure().shape or len(struct.shape) != 2:
            raise ValueError("BlockBanded: expected a square operator on (n, b) arrays")
        n, b = struct.shape
        band = materialize(operator.mv, n, b, self.bandwidth, struct.dtype)
        # A symmetric operator is its own transpose: the transposed solve (implicit
        # differentiation in reverse mode) reuses these factors.
        symmetric = lx.is_symmetric(operator)
        return band, factor(band, self.safe), (operator if self.refine else None), symmetric

    def compute(self, state, vector, options):
        del options
        _, factors, operator, _ = state
        x = solve(factors, vector)
        if self.refine:
            def step(_, x):
                return x + solve(factors, vector - operator.mv(x))

            x = jax.lax.fori_loop(0, self.refine, step, x)
        return x, lx.RESULTS.successful, {}

    def transpose(self, state, options):
        band, _, operator, symmetric = state
        if symmetric:
            return state, options
        bt = band_transpose(band)
        return ((bt, factor(bt, self.safe), None if operator is None else operator.transpose(),
                 False), options)

    def conj(self, state, options):
        return state, options

    def assume_full_rank(self) -> bool:
        return True


class SymmetricImplicitAdjoint(optx.ImplicitAdjoint):
    """``optimistix.ImplicitAdjoint`` for a solve whose implicit operator, the Jacobian
    of its optimality condition in the unknowns, is symmetric: the Hessian of a
    least-squares objective ``½|r|²`` (``optimistix.least_squares``, whose ``tags``
    cannot say so, since its solvers apply them to the residuals' Jacobian too) or of a
    minimized energy (a root find of its gradient). Tagged symmetric, the operator is its
    own transpose, so that reverse-mode differentiation through the solve neither traces
    a vector–Jacobian product of it (a second reverse pass through the residuals: a third
    of the trace of a fit's gradient, measured) nor factors a transposed band
    (:meth:`BlockBanded.transpose`)."""

    def apply(self, primal_fn, rewrite_fn, inputs, tags):
        return super().apply(primal_fn, rewrite_fn, inputs, frozenset(tags) | {lx.symmetric_tag})
