"""rotjax.align_vectors against scipy's Rotation.align_vectors, batched, weighted, and at
degenerate inputs (perfect fits, collinear vectors, opposite single pairs)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import rotjax as rj


def _problems(n: int, count: int = 8, seed: int = 0):
    rng = np.random.default_rng(seed + n)
    a = rng.normal(size=(count, n, 3))
    b = rng.normal(size=(count, n, 3))
    w = rng.uniform(0.1, 2.0, size=(count, n))
    return a, b, w


@pytest.mark.parametrize("n", [1, 2, 5])
def test_matches_scipy(n, dtype):
    a, b, w = _problems(n)
    weights = None if n == 1 else w
    q, rssd = rj.align_vectors(jnp.asarray(a, dtype), jnp.asarray(b, dtype),
                               None if weights is None else jnp.asarray(weights, dtype))
    assert q.shape == (len(a), 4) and rssd.shape == (len(a),) and q.dtype == dtype
    tol = 1e-10 if dtype == jnp.float64 else 2e-4
    for i in range(len(a)):
        r, d = Rotation.align_vectors(a[i], b[i], None if weights is None else weights[i])
        want = jnp.asarray(np.roll(r.as_quat(), 1), dtype)
        assert float(rj.distance(q[i], want)) < tol
        assert abs(float(rssd[i]) - d) < tol * max(1.0, d)


def test_perfect_fit_zero_weights_and_batches(x64):
    rng = np.random.default_rng(3)
    truth = rj.random(jax.random.key(4), (6,), jnp.float64)
    b = jnp.asarray(rng.normal(size=(6, 4, 3)))
    a = rj.rotate(truth[:, None], b)
    q, rssd = rj.align_vectors(a, b)
    assert float(jnp.max(rj.distance(q, truth))) < 1e-12
    assert float(jnp.max(rssd)) < 1e-12
    # a zero weight drops the pair
    noise = jnp.asarray(rng.normal(size=(6, 1, 3)))
    w = jnp.asarray([1.0, 1.0, 1.0, 1.0, 0.0])
    q2, rssd2 = rj.align_vectors(jnp.concatenate([a, noise], -2),
                                 jnp.concatenate([b, noise[:, :, ::-1]], -2), w)
    assert float(jnp.max(rj.distance(q2, truth))) < 1e-12 and float(jnp.max(rssd2)) < 1e-12
    # one call over a batch equals the calls one by one
    one = jnp.stack([rj.align_vectors(a[i], b[i])[0] for i in range(2)])
    np.testing.assert_allclose(q[:2], one, atol=1e-15)


@jax.jit
def _gradients(a, b):
    def f(a, b):
        q, rssd = rj.align_vectors(a, b)
        return jnp.sum(q * jnp.arange(1.0, 5.0, dtype=a.dtype)) + rssd

    return jax.grad(f, argnums=(0, 1))(a, b)


def test_gradients_finite_at_degenerate_inputs(dtype, debug_nans):
    rng = np.random.default_rng(5)
    axis = rng.normal(size=3)
    collinear_a = jnp.asarray(np.outer([1.0, -2.0, 0.5], axis), dtype)  # N = 3, rank 1
    collinear_b = jnp.asarray(np.outer([1.0, -2.0, 0.5], rng.normal(size=3)), dtype)
    b = jnp.asarray(rng.normal(size=(3, 3)), dtype)
    exact_a = rj.rotate(rj.random(jax.random.key(6), (), dtype), b)  # a perfect fit
    for a_, b_ in ((collinear_a, collinear_b), (exact_a, b), (jnp.zeros((3, 3), dtype), b)):
        for g in _gradients(a_, b_):
            assert bool(jnp.all(jnp.isfinite(g)))
    # a single pair of opposite vectors: a half turn, mapping b onto a's direction
    v = jnp.asarray([[0.3, -0.4, 1.2]], dtype)
    q, rssd = rj.align_vectors(-2.0 * v, v)
    np.testing.assert_allclose(rj.rotate(q, v[0]), -v[0], atol=1e-5)
    for g in _gradients(-2.0 * v, v):
        assert bool(jnp.all(jnp.isfinite(g)))


def test_gradient_matches_finite_differences(x64):
    a, b, _ = _problems(4, count=1, seed=9)
    a, b = jnp.asarray(a[0]), jnp.asarray(b[0])
    ga, gb = _gradients(a, b)
    c = jnp.arange(1.0, 5.0)

    def f(a, b):
        q, rssd = rj.align_vectors(a, b)
        return jnp.sum(q * c) + rssd

    rng = np.random.default_rng(10)
    va, vb = jnp.asarray(rng.normal(size=a.shape)), jnp.asarray(rng.normal(size=b.shape))
    h = 1e-6
    fd = (f(a + h * va, b + h * vb) - f(a - h * va, b - h * vb)) / (2 * h)
    np.testing.assert_allclose(float(jnp.sum(ga * va) + jnp.sum(gb * vb)), float(fd),
                               rtol=1e-6)


def test_bad_input():
    a = jnp.zeros((3, 3))
    with pytest.raises(ValueError, match="same N"):
        rj.align_vectors(a, jnp.zeros((2, 3)))
    with pytest.raises(ValueError, match="a: expected shape"):
        rj.align_vectors(jnp.zeros((3, 2)), a)
    with pytest.raises(ValueError, match="weights"):
        rj.align_vectors(a, a, -jnp.ones(3))
    with pytest.raises(ValueError, match="weights"):
        rj.align_vectors(a, a, jnp.ones(2))
