"""Rotation splines, derivatives (rotjax.spline): batching, jit with the spline as a
pytree, gradients in keys and times against central differences, jacfwd/jacrev/hessian
at the identity and at and near π under debug_nans, and a property test of C2Spline.
(Split from test_spline.py so that the two halves run on separate test workers.)"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _cases import quat_err, rot_dist, unit
from hypothesis import given, settings
from hypothesis import strategies as st
from test_spline import BUILD, CLASSES, K, build, jumps, sample_times, scale, track

import rotjax as rj
from rotjax.spline import AbstractSpline, C2Spline, CatmullRom

# ---------------------------------------------------------------- shapes, jit, grad


@jax.jit
def _sample(spline, ts):
    return spline(ts), spline.angular_velocity(ts)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_batch_jit_and_gradients(cls, x64):
    """Batched keys ``(2, K, 4)``: output shapes, each track as if alone; the spline passes
    through jit as a pytree; gradients with respect to keys and times match central
    differences."""
    times, keys = track(11, batch=(2,))
    times, keys = jnp.asarray(times), jnp.asarray(keys)
    s = build(cls, times, keys, jnp.float64)
    ts = jnp.asarray(sample_times(np.asarray(times)))
    q, w = _sample(s, ts)
    assert q.shape == (2, K, 4) and w.shape == (2, K, 3)
    assert s(ts[2]).shape == (2, 4) and s.angular_acceleration(ts[1], "space").shape == (2, 3)
    one = build(cls, times, keys[1], jnp.float64)
    assert quat_err(q[1], one(ts)) < 1e-13
    if cls is C2Spline:
        assert s.converged.shape == s.residual.shape == (2,)

    def loss(k, t):
        sp = BUILD[cls](t, k)
        if cls in (CatmullRom, C2Spline):  # through ω as well (one C¹ and one C² class)
            q, w = _sample(sp, ts)
            return jnp.sum(q[..., 1:] ** 2) + jnp.sum(w**2)
        return jnp.sum(sp(ts)[..., 1:] ** 2)

    value_and_grad = jax.jit(jax.value_and_grad(loss, argnums=(0, 1)))  # one compilation

    def value(k, t):
        return value_and_grad(k, t)[0]

    gk, gt = value_and_grad(keys, times)[1]
    assert np.all(np.isfinite(gk)) and np.all(np.isfinite(gt))
    e = jnp.zeros_like(keys).at[1, 3, 2].set(1e-6)
    fd = (value(keys + e, times) - value(keys - e, times)) / 2e-6
    assert abs(float(gk[1, 3, 2]) - float(fd)) < 1e-5 * max(1.0, abs(float(fd)))
    e = jnp.zeros_like(times).at[2].set(1e-6)
    fd = (value(keys, times + e) - value(keys, times - e)) / 2e-6
    assert abs(float(gt[2]) - float(fd)) < 1e-5 * max(1.0, abs(float(fd)))


def special_keys(case: str) -> jax.Array:
    if case == "identity":
        return jnp.tile(jnp.array([1.0, 0.0, 0.0, 0.0]), (K, 1))
    th = np.pi - 1e-6 if case == "near_pi" else np.pi
    axes = np.eye(3)[np.arange(K - 1) % 3]
    q = [np.array([1.0, 0, 0, 0])]
    for a in axes:
        q.append(np.asarray(rj.multiply(q[-1], rj.from_rotvec(th * a))))
    return jnp.asarray(np.stack(q), jnp.float32)


JAC = {}


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_jacobians_finite_at_identity_and_pi(cls, debug_nans):
    """jacfwd and jacrev of the sampled curve with respect to the keys, float32, under
    debug_nans: all keys the identity; steps of π − 1e-6 and of exactly π about the axes.
    (grad is checked against differences in float64 above; one compilation per class and
    mode serves the three cases.)"""
    times = jnp.arange(K, dtype=jnp.float32)
    ts = jnp.asarray(sample_times(np.arange(K, dtype=float)), jnp.float32)

    def f(k):
        return BUILD[cls](times, k)(ts)

    if cls not in JAC:
        JAC[cls] = (jax.jit(jax.jacfwd(f)), jax.jit(jax.jacrev(f)))
    for case in ("identity", "near_pi", "at_pi"):
        keys = special_keys(case)
        for jac in JAC[cls]:
            assert np.all(np.isfinite(jac(keys))), case


CLOSED = [c for c in CLASSES if c._segment_rates is not AbstractSpline._segment_rates]


def _project(t: jax.Array, x: jax.Array) -> jax.Array:
    """``t``; for ``(..., 4)`` arrays, each row with its component along ``x``'s removed."""
    if x.ndim == 0 or x.shape[-1] != 4:
        return t
    n2 = jnp.sum(x * x, -1, keepdims=True)
    return t - x * jnp.sum(x * t, -1, keepdims=True) / jnp.where(n2 > 0, n2, 1.0)


def _tangent(x: jax.Array, rng: np.random.Generator) -> jax.Array:
    """A random tangent of ``x``; for ``(..., 4)`` arrays, orthogonal to each row."""
    return _project(jnp.asarray(rng.normal(size=x.shape), x.dtype), x)


@pytest.mark.parametrize("cls", CLOSED, ids=lambda c: c.__name__)
def test_closed_form_rates_match_nested_forward_passes(cls, x64, debug_nans):
    """A class's closed-form ``(ω, ω̇)`` (its ``_segment_rates``) against the default, two
    nested forward passes through its curve: the values, and their forward (along a
    random direction) and reverse (a gradient) derivatives in all of the spline's arrays
    (keys, times, coefficients), float64, for random keys, the identity and steps of
    π − 1e-6 and of π (finite there, under debug_nans; at exactly π the derivative is a
    one-sided choice, so only finite). Each spline is built once, outside the derivatives;
    the tangents of its quaternion arrays keep them unit (the closed forms use that the
    keys are unit, which the constructors ensure)."""
    times = jnp.arange(K, dtype=jnp.float64)
    ts = jnp.asarray(sample_times(np.arange(K, dtype=float)))
    c = jnp.asarray(np.random.default_rng(3).normal(size=(2, K, 3)))

    @eqx.filter_jit
    def both(arrays, rest, tangent):
        def rates(a, closed):
            s = eqx.combine(a, rest)
            fn = s._segment_rates if closed else functools.partial(AbstractSpline._segment_rates, s)
            return jnp.stack(fn(s.segment_index(ts), ts)[1:])

        out = []
        for closed in (True, False):
            f = functools.partial(rates, closed=closed)
            value, tangent_out = jax.jvp(f, (arrays,), (tangent,))
            grad = jax.grad(lambda a, f=f: jnp.sum(f(a) * c))(arrays)
            # the gradients' components along the tangents (as the JVP's directions)
            out.append((value, tangent_out,
                        *(_project(g, x) for g, x in zip(jax.tree.leaves(grad),
                                                         jax.tree.leaves(arrays), strict=True))))
        return out

    rng = np.random.default_rng(4)
    for case, keys in [("random", track(2)[1]), ("identity", special_keys("identity")),
                       ("near_pi", special_keys("near_pi")), ("at_pi", special_keys("at_pi"))]:
        arrays, rest = eqx.partition(BUILD[cls](times, jnp.asarray(keys, jnp.float64)),
                                     eqx.is_inexact_array)
        tangent = jax.tree.map(lambda x: _tangent(x, rng), arrays)
        closed, nested = both(arrays, rest, tangent)
        for i, (x, y) in enumerate(zip(closed, nested, strict=True)):
            assert np.all(np.isfinite(np.asarray(x))), (case, i)
            if case != "at_pi":
                bound = 1e-9 * (1.0 + float(jnp.max(jnp.abs(y))))
                assert float(jnp.max(jnp.abs(x - y))) < bound, (case, i)


@pytest.mark.parametrize("cls", [CatmullRom], ids=lambda c: c.__name__)
def test_hessian_finite_at_identity_and_pi(cls, debug_nans):
    times = jnp.arange(K, dtype=jnp.float32)
    ts = jnp.asarray(sample_times(np.arange(K, dtype=float)), jnp.float32)
    hess = jax.jit(jax.hessian(lambda k: jnp.sum(BUILD[cls](times, k)(ts)[..., 1])))
    for case in ("identity", "near_pi", "at_pi"):
        h = hess(special_keys(case))
        assert h.shape == (K, 4, K, 4) and np.all(np.isfinite(h)), case


def test_c2_hessian_vector_product_matches_differences(x64):
    """Second derivatives through C2Spline's root (its implicit derivative differentiated
    once more): a Hessian-vector product of a loss of the curve against central
    differences of its gradient. With the root held constant inside the derivative rule,
    this was off by 25 % (and a fit's implicit gradient with it)."""
    times = jnp.linspace(0.0, 2.0, 6)
    base = rj.random(jax.random.key(1), (2,)).astype(jnp.float64)
    base = rj.spline.QuaternionCubic(jnp.asarray([0.0, 2.0]), base)(times)
    ts = jnp.linspace(0.05, 1.95, 17)
    target = rj.random(jax.random.key(2), (17,)).astype(jnp.float64)

    def f(d):
        curve = C2Spline(times, rj.multiply(base, rj.exp(d)), robust=False)
        return jnp.sum(rj.as_rotvec(rj.multiply(rj.conjugate(curve(ts)), target)) ** 2)

    grad = jax.jit(jax.grad(f))
    rng = np.random.default_rng(0)
    d0 = jnp.asarray(rng.normal(size=(6, 3)) * 0.05)
    v = jnp.asarray(rng.normal(size=(6, 3)))
    hv = jax.jit(lambda d: jax.jvp(grad, (d,), (v,))[1])(d0)
    h = 1e-6
    fd = (grad(d0 + h * v) - grad(d0 - h * v)) / (2 * h)
    np.testing.assert_allclose(np.asarray(hv), np.asarray(fd), rtol=1e-6, atol=1e-6)


# ---------------------------------------------------------------- property test


@settings(max_examples=8)
@given(
    angles=st.lists(
        st.one_of(
            st.floats(0.0, 1e-4),  # the shell near θ = 0 (0 itself included)
            st.floats(165.0, 170.0),  # wide steps, near π
            st.floats(0.0, 170.0),
        ),
        min_size=K - 1,
        max_size=K - 1,
    ),
    seed=st.integers(0, 2**16),
)
def test_property_c2_interpolates_and_is_c2(angles, seed):
    rng = np.random.default_rng(seed)
    times = track(1)[0]  # one shared knot vector: one compilation
    axes = unit(rng.normal(size=(K - 1, 3)))
    with jax.enable_x64(True):
        q = [unit(rng.normal(size=4))]
        for a, th in zip(axes, angles, strict=True):
            q.append(np.asarray(rj.multiply(q[-1], rj.from_rotvec(np.deg2rad(th) * a))))
        keys = np.stack(q)
        s = build(C2Spline, times, keys, jnp.float64)
        assert bool(s.converged)
        assert rot_dist(s(jnp.asarray(times)), keys) < 1e-12
        assert jumps(s, 1) < 1e-10 * scale(s, 1)
        assert jumps(s, 2) < 1e-9 * scale(s, 2)


