"""Block-banded linear algebra (rotjax._banded), against dense numpy references: block LU
(``factor`` + ``solve``) on block-diagonally dominant and symmetric positive definite band
matrices, ``materialize`` of a linear map (and of a Jacobian) from its matvec,
``band_transpose``, and the lineax solver ``BlockBanded`` (solve, transposed operator, the
transposed solver state, gradients through ``lineax.linear_solve``) and its input checks.

To keep compilations few, cases of one shape share one compiled function: module-level
``jax.jit`` functions called on several matrices, or one ``jax.vmap`` over them."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
import pytest

from rotjax._banded import (
    BlockBanded,
    SymmetricImplicitAdjoint,
    band_transpose,
    factor,
    materialize,
    solve,
)

N = 7  # blocks: not a multiple of 2w + 1 for w = 1 or 2
TOL = {"float32": 2e-5, "float64": 1e-12}  # relative to the largest reference entry


# --- dense <-> band ------------------------------------------------------------------------


def band_to_dense(band):
    """Dense ``(n b, n b)`` matrix of ``band (n, 2w + 1, b, b)``: ``A[i, i + d − w] =
    band[i, d]``; entries of ``band`` outside the matrix are ignored."""
    band = np.asarray(band)
    n, p, b, _ = band.shape
    w = (p - 1) // 2
    a = np.zeros((n * b, n * b), band.dtype)
    for i in range(n):
        for d in range(p):
            j = i + d - w
            if 0 <= j < n:
                a[i * b : (i + 1) * b, j * b : (j + 1) * b] = band[i, d]
    return a


def dense_to_band(a, b, w):
    """``band[i, d] = A[i, i + d − w]``, zero outside the matrix."""
    a = np.asarray(a)
    n = a.shape[0] // b
    band = np.zeros((n, 2 * w + 1, b, b), a.dtype)
    for i in range(n):
        for d in range(2 * w + 1):
            j = i + d - w
            if 0 <= j < n:
                band[i, d] = a[i * b : (i + 1) * b, j * b : (j + 1) * b]
    return band


def outside_band(a, b, w):
    """Mask of the entries of a dense ``(n b, n b)`` matrix outside half-bandwidth ``w``."""
    blk = np.arange(a.shape[0]) // b
    return np.abs(blk[:, None] - blk[None, :]) > w


def jnp_band_to_dense(band):
    """Differentiable :func:`band_to_dense` (a scatter of the blocks inside the matrix)."""
    n, p, b, _ = band.shape
    w = (p - 1) // 2
    i, d = np.meshgrid(np.arange(n), np.arange(p), indexing="ij")
    j = i + d - w
    keep = (j >= 0) & (j < n)
    i, d, j = i[keep], d[keep], j[keep]
    a = jnp.zeros((n, n, b, b), band.dtype).at[i, j].set(band[i, d])
    return jnp.swapaxes(a, 1, 2).reshape(n * b, n * b)


# --- random band matrices ------------------------------------------------------------------


def random_dd(rng, n, b, w):
    """A random band, strictly row diagonally dominant (hence block LU without pivoting is
    stable); diagonal blocks are full, not multiples of the identity."""
    a = band_to_dense(rng.standard_normal((n, 2 * w + 1, b, b)))
    off = np.abs(a).sum(axis=1) - np.abs(np.diag(a))
    sign = np.where(rng.random(n * b) < 0.5, -1.0, 1.0)
    a[np.diag_indices_from(a)] = sign * (off + 0.5)
    return dense_to_band(a, b, w)


def random_spd(rng, n, b, w):
    """A random symmetric positive definite band ``M Mᵀ + I / 10`` with ``M`` block lower
    triangular of lower bandwidth ``w`` (so ``M Mᵀ`` has half-bandwidth ``w``); not
    diagonally dominant in general."""
    m = rng.standard_normal((n, 2 * w + 1, b, b))
    m[:, w + 1 :] = 0.0  # no upper blocks
    m[:, w] += 2.0 * np.eye(b)
    m = band_to_dense(m)
    a = m @ m.T + 0.1 * np.eye(n * b)
    return dense_to_band(a, b, w)


def rel_err(actual, expected):
    expected = np.asarray(expected, np.float64)
    return np.max(np.abs(np.asarray(actual, np.float64) - expected)) / np.max(np.abs(expected))


# --- block LU ------------------------------------------------------------------------------


@jax.jit
def _factor_solve(band, r):
    f = factor(band)
    return f, solve(f, r)


def is_block_dd(a, b):
    """Block diagonal dominance in the 2-norm: ``‖A_ii⁻¹‖⁻¹ > Σ_{j ≠ i} ‖A_ij‖``."""
    n = a.shape[0] // b
    blk = a.reshape(n, b, n, b).transpose(0, 2, 1, 3)
    norms = np.linalg.norm(blk, 2, axis=(-2, -1))
    smin = np.linalg.svd(blk[np.arange(n), np.arange(n)], compute_uv=False)[:, -1]
    return bool(np.all(smin > norms.sum(axis=1) - np.diagonal(norms)))


@pytest.mark.parametrize("b", [2, 3])
@pytest.mark.parametrize("w", [1, 2])
def test_factor_solve_against_dense(w, b, dtype):
    """``solve(factor(band), r)`` equals the dense solve, for two diagonally dominant and two
    symmetric positive definite (not diagonally dominant) matrices; ``L U`` reproduces the
    matrix and ``Uinv`` inverts ``U``'s diagonal blocks."""
    rng = np.random.default_rng(10 * w + b)
    bands = [random_dd(rng, N, b, w) for _ in range(2)] + [
        random_spd(rng, N, b, w) for _ in range(2)
    ]
    tol = TOL[jnp.dtype(dtype).name]
    eye = np.eye(b)
    for k, band in enumerate(bands):
        a = band_to_dense(band)
        if k >= 2:  # the SPD cases are not covered by the dominance argument
            assert np.allclose(a, a.T) and not is_block_dd(a, b)
        r = rng.standard_normal((N, b))
        (lo, up, uinv), x = _factor_solve(jnp.asarray(band, dtype), jnp.asarray(r, dtype))
        assert x.dtype == dtype and x.shape == (N, b)
        assert lo.shape == (N, w, b, b) and up.shape == (N, w + 1, b, b)
        assert uinv.shape == (N, b, b)
        ref = np.linalg.solve(a, r.reshape(-1)).reshape(N, b)
        assert rel_err(x, ref) < tol, k
        # dense L (unit lower) and U from the factor layout
        lmat = np.eye(N * b)
        umat = np.zeros((N * b, N * b))
        for i in range(N):
            for q in range(w):
                j = i - w + q
                if j >= 0:
                    lmat[i * b : (i + 1) * b, j * b : (j + 1) * b] = lo[i, q]
            for q in range(w + 1):
                j = i + q
                if j < N:
                    umat[i * b : (i + 1) * b, j * b : (j + 1) * b] = up[i, q]
            assert rel_err(np.asarray(uinv[i], np.float64) @ up[i, 0], eye) < tol, (k, i)
        assert rel_err(lmat @ umat, a) < tol, k


# --- materialize ---------------------------------------------------------------------------


@pytest.mark.parametrize(("n", "b"), [(N, 3), (2, 2)])
@pytest.mark.parametrize("w", [1, 2])
def test_materialize_linear_map(w, n, b, dtype):
    """``materialize`` of ``x ↦ A x`` gives ``A``'s band exactly (zero outside the matrix),
    for three random band matrices at once; also with fewer blocks than colours."""
    rng = np.random.default_rng(3 + w + n)
    bands = np.stack(
        [
            dense_to_band(band_to_dense(rng.standard_normal((n, 2 * w + 1, b, b))), b, w)
            for _ in range(3)
        ]
    )
    dense = np.stack([band_to_dense(band) for band in bands])

    def run(a):
        def mv(x):
            return jnp.dot(a, x.reshape(-1), precision="highest").reshape(n, b)

        return materialize(mv, n, b, w, dtype)

    got = jax.jit(jax.vmap(run))(jnp.asarray(dense, dtype))
    assert got.shape == (3, n, 2 * w + 1, b, b) and got.dtype == dtype
    np.testing.assert_array_equal(np.asarray(got), bands.astype(dtype))


@pytest.mark.parametrize("w", [1, 2])
def test_materialize_jacobian(w, dtype):
    """``materialize`` of a Jacobian-vector product of a non-linear block-banded function
    equals the dense Jacobian (``jax.jacfwd``) in band form."""
    n, b = N, 3
    rng = np.random.default_rng(50 + w)
    a = jnp.asarray(band_to_dense(rng.standard_normal((n, 2 * w + 1, b, b))), dtype)
    x0 = jnp.asarray(rng.standard_normal((n, b)), dtype)

    def f(x):
        y = a @ x.reshape(-1)
        return (jnp.tanh(y) + y**2 / 3 + jnp.sin(x.reshape(-1)) * y).reshape(n, b)

    def run(x0):
        band = materialize(lambda v: jax.jvp(f, (x0,), (v,))[1], n, b, w, dtype)
        return band, jax.jacfwd(f)(x0).reshape(n * b, n * b)

    band, jac = jax.jit(run)(x0)
    jac = np.asarray(jac)
    assert np.all(jac[outside_band(jac, b, w)] == 0.0)
    assert np.abs(jac).max() > 0.1
    ref = dense_to_band(jac, b, w)
    assert rel_err(band, ref) < 10 * TOL[jnp.dtype(dtype).name]


# --- band_transpose ------------------------------------------------------------------------


@pytest.mark.parametrize("w", [1, 2])
def test_band_transpose(w, dtype):
    """``band_transpose`` gives the band of ``Aᵀ`` (zero outside the matrix), and applied
    twice gives the band back."""
    b = 3
    rng = np.random.default_rng(70 + w)
    bands = np.stack(
        [
            dense_to_band(band_to_dense(rng.standard_normal((N, 2 * w + 1, b, b))), b, w)
            for _ in range(3)
        ]
    ).astype(dtype)
    bt, btt = jax.jit(jax.vmap(lambda x: (band_transpose(x), band_transpose(band_transpose(x)))))(
        jnp.asarray(bands)
    )
    for k, band in enumerate(bands):
        np.testing.assert_array_equal(np.asarray(bt[k]), dense_to_band(band_to_dense(band).T, b, w))
    assert not np.array_equal(np.asarray(bt), bands)  # the test matrices are not symmetric
    np.testing.assert_array_equal(np.asarray(btt), bands)


# --- the lineax solver ---------------------------------------------------------------------


def _operator(band):
    """``FunctionLinearOperator`` of the dense matrix of ``band`` on ``(n, b)`` arrays."""
    n, _, b, _ = band.shape
    a = jnp_band_to_dense(band)
    return lx.FunctionLinearOperator(
        lambda x: jnp.dot(a, x.reshape(-1), precision="highest").reshape(n, b),
        jax.ShapeDtypeStruct((n, b), band.dtype),
    )


def _x_of(band, r):
    solver = BlockBanded(bandwidth=(band.shape[1] - 1) // 2)
    return lx.linear_solve(_operator(band), r, solver=solver).value


@jax.jit
def _lineax_cases(band, r, c):
    solver = BlockBanded(bandwidth=(band.shape[1] - 1) // 2)
    op = _operator(band)
    x = lx.linear_solve(op, r, solver=solver).value
    xt = lx.linear_solve(op.T, r, solver=solver).value
    tstate, topts = solver.transpose(solver.init(op, {}), {})
    xt2, _, _ = solver.compute(tstate, r, topts)
    g_r = jax.grad(lambda r: jnp.sum(c * _x_of(band, r)))(r)
    g_band = jax.grad(lambda band: jnp.sum(c * _x_of(band, r)))(band)
    return x, xt, tstate[0], xt2, g_r, g_band


@pytest.mark.parametrize("w", [1, 2])
def test_block_banded_lineax(w, dtype):
    """``BlockBanded`` through ``lineax.linear_solve`` against dense solves, for one diagonally
    dominant and one positive definite non-symmetric matrix: ``A x = r``; ``Aᵀ x = r`` by
    solving with ``operator.T``; ``Aᵀ x = r`` from ``BlockBanded.transpose`` of the state
    of ``A`` (whose band must be that of ``Aᵀ``); the gradient of ``c · x`` with respect to
    ``r`` (``A⁻ᵀ c``) and to the band of ``A`` (``−λ xᵀ`` on the band, ``λ = A⁻ᵀ c``), both
    of which go through the transposed state."""
    b = 3
    rng = np.random.default_rng(90 + w)
    # SPD plus a skew-symmetric band: still positive definite (xᵀ A x > 0), not symmetric,
    # so that Aᵀ ≠ A is exercised in both cases
    skew = band_to_dense(rng.standard_normal((N, 2 * w + 1, b, b)))
    bands = [random_dd(rng, N, b, w), random_spd(rng, N, b, w) + dense_to_band(skew - skew.T, b, w)]
    tol = TOL[jnp.dtype(dtype).name]
    for k, band in enumerate(bands):
        a = band_to_dense(band)
        assert not np.allclose(a, a.T)
        r, c = rng.standard_normal((N, b)), rng.standard_normal((N, b))
        x, xt, tband, xt2, g_r, g_band = _lineax_cases(
            jnp.asarray(band, dtype), jnp.asarray(r, dtype), jnp.asarray(c, dtype)
        )
        sol = np.linalg.solve(a, r.reshape(-1))
        lam = np.linalg.solve(a.T, c.reshape(-1))
        ref_t = np.linalg.solve(a.T, r.reshape(-1)).reshape(N, b)
        assert x.dtype == dtype and g_band.dtype == dtype
        assert rel_err(x, sol.reshape(N, b)) < tol, k
        assert rel_err(xt, ref_t) < tol, k
        assert rel_err(xt2, ref_t) < tol, k
        assert rel_err(tband, dense_to_band(a.T, b, w)) < tol, k
        assert rel_err(g_r, lam.reshape(N, b)) < tol, k
        assert rel_err(g_band, dense_to_band(-np.outer(lam, sol), b, w)) < tol, k


def test_symmetric_operator_reuses_its_factors(dtype):
    """A symmetric-tagged operator: ``BlockBanded.transpose`` hands back the same state
    (no transposed band factored), and the gradient through the solve is ``A⁻¹ c``."""
    b, w = 3, 2
    rng = np.random.default_rng(7)
    band = jnp.asarray(random_spd(rng, N, b, w), dtype)
    a = band_to_dense(np.asarray(band, np.float64))
    op = lx.FunctionLinearOperator(_operator(band).mv, jax.ShapeDtypeStruct((N, b), dtype),
                                   lx.symmetric_tag)
    solver = BlockBanded(bandwidth=w)
    state = solver.init(op, {})
    assert solver.transpose(state, {})[0] is state
    c = jnp.asarray(rng.standard_normal((N, b)), dtype)
    g = jax.grad(lambda r: jnp.sum(c * lx.linear_solve(op, r, solver=solver).value))(c)
    ref = np.linalg.solve(a, np.asarray(c, np.float64).reshape(-1)).reshape(N, b)
    assert rel_err(g, ref) < TOL[jnp.dtype(dtype).name]


def test_symmetric_implicit_adjoint_matches_optimistix(x64):
    """``SymmetricImplicitAdjoint`` gives the gradient of a least-squares optimum that
    optimistix's own ``ImplicitAdjoint`` gives (``r_j = x_j² − a_j + (x_{j+1} − x_j)``,
    a banded Hessian)."""
    def residuals(x, a):
        return jnp.concatenate([x * x - a, x[1:] - x[:-1]], axis=0)

    def solution(a, adjoint):
        solver = optx.LevenbergMarquardt(rtol=1e-12, atol=1e-12)
        return optx.least_squares(residuals, solver, jnp.ones_like(a), a, adjoint=adjoint,
                                  max_steps=200).value

    a = jnp.asarray(np.random.default_rng(3).uniform(1, 2, size=(N, 3)))
    c = jnp.asarray(np.random.default_rng(4).standard_normal((N, 3)))
    ours = jax.grad(lambda a: jnp.sum(c * solution(
        a, SymmetricImplicitAdjoint(linear_solver=BlockBanded(bandwidth=1)))))(a)
    theirs = jax.grad(lambda a: jnp.sum(c * solution(a, optx.ImplicitAdjoint())))(a)
    np.testing.assert_allclose(np.asarray(ours), np.asarray(theirs), rtol=1e-8, atol=1e-10)


def test_block_banded_rejects_bad_operators():
    """Non-square operators and operators not on ``(n, b)`` arrays raise ``ValueError``."""
    solver = BlockBanded(bandwidth=1)
    cases = [
        # (n, b) -> (n + 1, b): not square
        (
            lambda x: jnp.concatenate([x, x[:1]]),
            jax.ShapeDtypeStruct((4, 2), jnp.float32),
            jnp.ones((5, 2)),
        ),
        # (n, b) -> (n, b + 1): not square
        (
            lambda x: jnp.concatenate([x, x[:, :1]], axis=1),
            jax.ShapeDtypeStruct((4, 2), jnp.float32),
            jnp.ones((4, 3)),
        ),
        # square but on vectors
        (lambda x: 2.0 * x, jax.ShapeDtypeStruct((8,), jnp.float32), jnp.ones(8)),
        # square but on (n, b, c) arrays
        (lambda x: 2.0 * x, jax.ShapeDtypeStruct((4, 2, 2), jnp.float32), jnp.ones((4, 2, 2))),
    ]
    for mv, struct, rhs in cases:
        op = lx.FunctionLinearOperator(mv, struct)
        with pytest.raises(ValueError, match="BlockBanded"):
            solver.init(op, {})
        with pytest.raises(ValueError, match="BlockBanded"):
            lx.linear_solve(op, rhs, solver=solver)
    # the same solver accepts a square (n, b) operator
    ok = lx.FunctionLinearOperator(lambda x: 2.0 * x, jax.ShapeDtypeStruct((4, 2), jnp.float32))
    np.testing.assert_allclose(lx.linear_solve(ok, jnp.ones((4, 2)), solver=solver).value, 0.5)
