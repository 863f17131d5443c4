"""Derivatives that never break: jit + vmap of grad, jacfwd, jacrev and hessian of every
public function, at the identity, near π, at exactly π, in gimbal lock and at degenerate
inputs, in float32 and float64, with ``jax.debug_nans`` on. Where the function itself has
no derivative (cones, the axis at the identity, gimbal lock) the value is only required
to be finite; elsewhere autodiff is checked against finite differences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _functions import FUNCTIONS, special_inputs

NAMES = sorted(FUNCTIONS)


def _scalarized(fn, x0):
    out = jax.eval_shape(fn, x0[0])
    c = jnp.asarray(np.random.default_rng(0).normal(size=out.shape), x0.dtype)
    return lambda x: jnp.sum(fn(x) * c)


@pytest.mark.parametrize("name", NAMES)
def test_all_derivatives_finite(name, dtype, debug_nans):
    kind, fn = FUNCTIONS[name]
    x = jnp.asarray(special_inputs(kind), dtype)
    g = _scalarized(fn, x)

    # One compile per function and dtype: the value and all four derivatives together.
    @jax.jit
    @jax.vmap
    def everything(xi):
        return {
            "value": fn(xi),
            "grad": jax.grad(g)(xi),
            "jacfwd": jax.jacfwd(fn)(xi),
            "jacrev": jax.jacrev(fn)(xi),
            "hessian": jax.hessian(g)(xi),
        }

    results = everything(x)
    for what, r in results.items():
        bad = ~np.isfinite(np.asarray(r, float)).reshape(len(x), -1).all(-1)
        assert not bad.any(), f"{name} {what}: non-finite at inputs {np.asarray(x)[bad]}"
        assert r.dtype == dtype, (name, what, r.dtype)
    np.testing.assert_allclose(
        results["jacfwd"],
        results["jacrev"],
        atol=1e-4 if dtype == jnp.float32 else 1e-9,
        rtol=1e-5 if dtype == jnp.float32 else 1e-12,
    )


# Smooth points: away from the cones (θ = 0, π), gimbal lock and degenerate inputs, and on
# both sides of the Taylor switch points.
def _smooth_inputs(kind: str) -> np.ndarray:
    rng = np.random.default_rng(1)
    base = {
        "quat": rng.normal(size=(4, 4)),
        "rotvec": np.concatenate(
            [
                rng.normal(size=(3, 3)),
                np.array([[0.0, 0.01, 0.0], [0.0, 0.0, 0.0499], [0.03, 0.04, 0]]),
            ]
        ),
        "matrix": None,
        "euler": rng.uniform(-1, 1, size=(3, 3)),
        "6d": rng.normal(size=(3, 6)),
        "axis_angle": np.concatenate([rng.normal(size=(3, 3)), rng.uniform(0.1, 3, (3, 1))], -1),
    }[kind]
    if kind == "quat":
        small = np.array([[1.0, 0.006, -0.002, 0.003], [1.0, 0.02, 0.01, -0.015]])
        base = np.concatenate([base, small])
    if kind == "matrix":
        from rotjax import as_matrix

        q = rng.normal(size=(3, 4))
        base = np.asarray(as_matrix(jnp.asarray(q / np.linalg.norm(q, axis=-1, keepdims=True))))
        base = base.reshape(-1, 9)
    return base


@pytest.mark.parametrize("name", [n for n in NAMES if n != "canonicalize"])
def test_derivatives_match_finite_differences(name, x64):
    kind, fn = FUNCTIONS[name]
    x = jnp.asarray(_smooth_inputs(kind))
    # Compiled once each: run eagerly, every primitive of fn and of its Jacobian compiled
    # on its own (op by op), which cost more than compiling the two programs.
    jac = jax.jit(jax.vmap(jax.jacfwd(fn)))(x)
    h = 1e-6
    eye = np.eye(x.shape[-1])
    f = jax.jit(jax.vmap(fn))
    cols = [(f(x + h * e) - f(x - h * e)) / (2 * h) for e in eye]
    fd = jnp.stack(cols, axis=-1)
    np.testing.assert_allclose(jac, fd, atol=2e-7, rtol=1e-6)


def test_cones_have_zero_subgradient(x64):
    """angle and distance at 0 and at π: the documented value is the zero subgradient."""
    _, angle = FUNCTIONS["angle"]
    _, dist = FUNCTIONS["distance_identity"]
    for q in ([1.0, 0, 0, 0], [0.0, 0.6, 0.8, 0.0]):
        np.testing.assert_array_equal(jax.grad(angle)(jnp.asarray(q)), 0.0)
        np.testing.assert_array_equal(jax.grad(dist)(jnp.asarray(q)), 0.0)
