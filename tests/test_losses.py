"""rotjax.losses: values against scipy's matrices and angles, the identity between the
two losses, and their gradients at the target, at half turns and elsewhere."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _cases import TOL, quats, to_xyzw
from hypothesis import given
from scipy.spatial.transform import Rotation
from test_quaternion import rotations

import rotjax as rj

P = quats(seed=21)
Q = quats(seed=22)


def test_losses_match_scipy(dtype):
    p, q = jnp.asarray(P, dtype), jnp.asarray(Q, dtype)
    rp, rq = Rotation.from_quat(to_xyzw(P)), Rotation.from_quat(to_xyzw(Q))
    g, c = rj.geodesic_loss(p, q), rj.chordal_loss(p, q)
    assert g.dtype == dtype and c.dtype == dtype and c.shape == (len(P),)
    tol = TOL[jnp.dtype(dtype).name]
    np.testing.assert_allclose(g, (rp.inv() * rq).magnitude(), atol=4 * tol)
    frob = np.sum((rp.as_matrix() - rq.as_matrix()) ** 2, axis=(-1, -2))
    np.testing.assert_allclose(c, frob, atol=16 * tol)
    # either sign, any scale
    np.testing.assert_allclose(rj.chordal_loss(-3.0 * p, q), c, atol=16 * tol)
    np.testing.assert_allclose(rj.geodesic_loss(p, -q), g, atol=4 * tol)


@given(rotations, rotations)
def test_property_chordal_is_four_one_minus_cos(p, q):
    with jax.enable_x64(True):
        pj, qj = jnp.asarray(p), jnp.asarray(q)
        theta = float(rj.geodesic_loss(pj, qj))
        assert abs(float(rj.chordal_loss(pj, qj)) - 4 * (1 - np.cos(theta))) < 1e-13


@jax.jit
def _gradients(p, q):
    gg = jax.vmap(jax.grad(rj.geodesic_loss))(p, q)
    gc = jax.vmap(jax.grad(rj.chordal_loss))(p, q)
    hc = jax.vmap(jax.hessian(rj.chordal_loss))(p, q)
    return gg, gc, hc


def test_gradients_at_the_target_half_turns_and_between(dtype, debug_nans):
    rng = np.random.default_rng(5)
    q = jnp.asarray(quats(seed=23, n=8), dtype)
    half = rj.multiply(q, jnp.asarray([0.0, 0.6, 0.0, 0.8], dtype))  # θ = π from q
    near = rj.multiply(q, rj.from_rotvec(jnp.asarray(rng.normal(size=3) * 1e-3, dtype)))
    gg, gc, hc = _gradients(jnp.concatenate([q, -q, half, near]),
                            jnp.concatenate([q, q, q, q]))
    for g in (gg, gc, hc):
        assert bool(jnp.all(jnp.isfinite(g)))
    n = len(q)
    # at the target (either sign) and at a half turn: the geodesic loss is a cone there,
    # and its gradient a subgradient of it (norm at most 2 per unit of quaternion, zero
    # where p* ⊗ q is exact, the gradient of the rounding's tiny angle otherwise); the
    # chordal loss has a zero gradient
    assert float(jnp.max(jnp.linalg.norm(gg[: 3 * n], axis=-1))) <= 2.0 * (1 + 1e-5)
    np.testing.assert_allclose(gc[: 3 * n], 0.0, atol=1e-5 if dtype == jnp.float32 else 1e-12)
    # near the target: the geodesic gradient keeps its size (dθ = 2 |dq| on the sphere),
    # the chordal one shrinks with θ
    np.testing.assert_allclose(jnp.linalg.norm(gg[3 * n:], axis=-1), 2.0, rtol=1e-3)
    assert float(jnp.max(jnp.linalg.norm(gc[3 * n:], axis=-1))) < 0.1
    # where p* ⊗ q is exactly the identity or exactly a half turn: the zero subgradient
    one = jnp.asarray([[1.0, 0, 0, 0], [1.0, 0, 0, 0]], dtype)
    gg0, gc0, _ = _gradients(one, jnp.asarray([[1.0, 0, 0, 0], [0.0, 0.6, 0.0, 0.8]], dtype))
    np.testing.assert_array_equal(gg0, 0.0)
    np.testing.assert_array_equal(gc0, 0.0)


def test_gradients_match_finite_differences(x64):
    p, q = jnp.asarray(P[:50]), jnp.asarray(Q[:50])
    keep = np.asarray(rj.geodesic_loss(p, q)) > 0.1  # away from the cones
    p, q = p[keep], q[keep]
    gg, gc, _ = _gradients(p, q)
    v = jnp.asarray(np.random.default_rng(6).normal(size=p.shape))
    h = 1e-6
    for loss, g in ((rj.geodesic_loss, gg), (rj.chordal_loss, gc)):
        fd = (loss(p + h * v, q) - loss(p - h * v, q)) / (2 * h)
        np.testing.assert_allclose(jnp.sum(g * v, -1), fd, rtol=1e-6, atol=1e-8)


def test_bad_input():
    q = jnp.asarray(Q[:3])
    with pytest.raises(ValueError, match="p: expected shape"):
        rj.chordal_loss(q[:, :3], q)
    with pytest.raises(ValueError, match="q: expected shape"):
        rj.geodesic_loss(q, q[:, :3])
    with pytest.raises(ValueError, match="batch"):
        rj.chordal_loss(q, jnp.asarray(Q[:2]))
