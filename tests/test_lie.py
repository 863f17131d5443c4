"""rotjax._lie: the closed-form derivatives of ``_exp`` and ``_log`` equal autodiff through
their forward code (``.fun``, the guarded forward without the custom rule), on the shells
near θ = 0 and θ = π (exact 0 and π included), sign flips, non-unit and extreme scales;
second derivatives stay finite there."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from _cases import quats, shell_angles, unit
from hypothesis import given, settings
from hypothesis import strategies as st

from rotjax._lie import _exp, _log

# the tangent's error against autodiff's, relative to the tangent's size
RTOL = {"float32": 3e-6, "float64": 1e-13}


def _rotvecs(dtype) -> np.ndarray:
    """Rotation vectors on the shells (θ from 0 and π ± small, up to 3π) and beyond."""
    rng = np.random.default_rng(0)
    small, near_pi = shell_angles(rng, 40)
    theta = np.concatenate([small, near_pi, 2 * np.pi - near_pi, [2 * np.pi, 3 * np.pi],
                            rng.uniform(0, 10, 40)])
    r = unit(rng.normal(size=(len(theta), 3))) * theta[:, None]
    huge = 1e30 if dtype == jnp.float32 else 1e200
    return np.concatenate([r, r[:8] * huge, np.zeros((1, 3))])


def _quats(dtype) -> np.ndarray:
    """The shell quaternions of tests._cases, sign-flipped, at unit, tiny and huge scale,
    and q = 0."""
    q = quats(seed=1, n=40)
    tiny, huge = (1e-30, 1e30) if dtype == jnp.float32 else (1e-200, 1e200)
    return np.concatenate([q, 3.7 * q, q[:20] * tiny, q[:20] * huge, np.zeros((1, 4))])


def _check_jvp(f, x: np.ndarray, dtype, scale: np.ndarray | float = 1.0):
    x = jnp.asarray(x, dtype)
    dx = jnp.asarray(np.random.default_rng(2).normal(size=x.shape) * scale, dtype)
    want = jax.jvp(f.fun, (x,), (dx,))[1]
    got = jax.jvp(f, (x,), (dx,))[1]
    assert bool(jnp.all(jnp.isfinite(got)))
    size = jnp.maximum(jnp.max(jnp.abs(want), axis=-1, keepdims=True), 1.0)
    err = float(jnp.max(jnp.abs(got - want) / size))
    assert err < RTOL[jnp.dtype(dtype).name], err


def test_exp_derivative_matches_autodiff(dtype):
    _check_jvp(_exp, _rotvecs(dtype), dtype)


def test_log_derivative_matches_autodiff(dtype):
    q = _quats(dtype)
    # a tangent of each quaternion's own scale (the derivative scales as 1/|q|)
    _check_jvp(_log, q, dtype, np.maximum(np.max(np.abs(q), axis=-1, keepdims=True), 1e-30))


THETAS = np.array([0.0, 1e-9, 1e-3, np.pi - 1e-6, np.pi])


def test_second_derivatives_finite(x64, debug_nans):
    """Hessians finite and jacfwd = jacrev at θ = 0, 1e-9, 1e-3, π − 1e-6 and π (all five
    in one batched, jitted program per function)."""
    axis = unit(np.array([0.3, -0.5, 0.8]))
    r = jnp.asarray(THETAS[:, None] * axis)
    q = _exp(r)
    for f, x in ((_exp, r), (_log, q), (lambda v: _log(_exp(v)), r)):
        h = jax.jit(jax.vmap(jax.hessian(lambda v, f=f: jnp.sum(jnp.sin(f(v))))))(x)
        assert bool(jnp.all(jnp.isfinite(h)))
        jf, jr = jax.jit(lambda x, f=f: (jax.vmap(jax.jacfwd(f))(x), jax.vmap(jax.jacrev(f))(x)))(x)
        np.testing.assert_allclose(jr, jf, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.sampled_from([0.0, 1e-10, 1e-4, 1e-2, 1.0, 3.0, np.pi - 1e-6, np.pi]),
       st.integers(0, 2**31 - 1))
def test_property_log_of_exp_has_identity_derivative(theta, seed):
    """``d log(exp(r)) = dr`` for ``|r| < π`` (the two rules compose to the identity), in
    float32, on the shells and between."""
    rng = np.random.default_rng(seed)
    r = unit(rng.normal(size=(1, 3))) * min(theta, np.pi - 1e-3)
    dr = rng.normal(size=(1, 3))
    r, dr = jnp.asarray(r, jnp.float32), jnp.asarray(dr, jnp.float32)
    got = jax.jvp(lambda v: _log(_exp(v)), (r,), (dr,))[1]
    np.testing.assert_allclose(got, dr, rtol=0, atol=1e-5 * (1 + float(jnp.max(jnp.abs(dr)))))
