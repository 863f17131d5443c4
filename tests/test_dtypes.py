"""16-bit floats (rotjax._dtypes): every function of the derivative table, the
interpolants, blends, means and align_vectors accept bfloat16 and float16, return that
dtype, and are within about one ulp of it of the float64 result on the same (rounded)
input; gradients come back in the 16-bit dtype."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _cases import unit
from _functions import FUNCTIONS

import rotjax as rj

SIXTEEN = [jnp.bfloat16, jnp.float16]
NAMES = sorted(FUNCTIONS)


def _inputs(kind: str) -> np.ndarray:
    """Generic inputs of each kind (away from cones, gimbal lock and branch cuts)."""
    rng = np.random.default_rng(3)
    if kind == "quat":
        q = unit(rng.normal(size=(16, 4)))
        return q * np.sign(q[:, :1])  # w > 0: away from canonicalize's sign switch
    if kind == "rotvec":
        return rng.normal(size=(16, 3))
    if kind == "matrix":
        q = unit(rng.normal(size=(16, 4)))
        return np.asarray(rj.as_matrix(jnp.asarray(q))).reshape(-1, 9)
    if kind == "euler":
        return rng.uniform(-1, 1, size=(16, 3))
    if kind == "6d":
        return rng.normal(size=(16, 6))
    if kind == "axis_angle":
        return np.concatenate([rng.normal(size=(16, 3)), rng.uniform(0.1, 3, (16, 1))], -1)
    raise AssertionError(kind)


def _ulps(got, ref, dtype) -> float:
    """The largest error in units of ``eps(dtype) · max(1, |ref|)``."""
    got, ref = np.asarray(got, np.float64), np.asarray(ref, np.float64)
    scale = np.maximum(1.0, np.abs(ref))
    return float(np.max(np.abs(got - ref) / scale) / float(jnp.finfo(dtype).eps))


@pytest.mark.parametrize("dtype", SIXTEEN, ids=lambda d: jnp.dtype(d).name)
def test_every_function_in_sixteen_bit(dtype, x64):
    worst = {}
    for name in NAMES:
        kind, fn = FUNCTIONS[name]
        x16 = jnp.asarray(_inputs(kind), dtype)
        out = fn(x16)
        assert out.dtype == dtype, name
        ref = fn(jnp.asarray(x16, jnp.float64))  # the same rounded input, in float64
        worst[name] = _ulps(out, ref, dtype)
    # the rounding of a float32 result: half an ulp, plus float32's own error
    assert max(worst.values()) <= 1.0, {k: v for k, v in worst.items() if v > 1.0}


@pytest.mark.parametrize("dtype", SIXTEEN, ids=lambda d: jnp.dtype(d).name)
def test_interpolants_blends_and_alignment(dtype, x64):
    rng = np.random.default_rng(4)
    q = jnp.asarray(unit(rng.normal(size=(3, 32, 4))), dtype)
    t = jnp.asarray(rng.uniform(0, 1, 32), dtype)
    w = jnp.asarray(rng.uniform(0.1, 1, (32, 3)), dtype)
    qs = jnp.moveaxis(q, 0, -2)  # (32, 3, 4)
    a = jnp.asarray(rng.normal(size=(32, 5, 3)), dtype)
    b = jnp.asarray(rng.normal(size=(32, 5, 3)), dtype)
    cases = {
        "slerp": lambda q, t, w, qs, a, b: rj.slerp(q[0], q[1], t),
        "nlerp": lambda q, t, w, qs, a, b: rj.nlerp(q[0], q[1], t),
        "onlerp": lambda q, t, w, qs, a, b: rj.onlerp(q[0], q[1], t),
        "log_lerp": lambda q, t, w, qs, a, b: rj.log_lerp(q[0], q[1], t),
        "mrp_lerp": lambda q, t, w, qs, a, b: rj.mrp_lerp(q[0], q[1], t),
        "blend_nlerp": lambda q, t, w, qs, a, b: rj.blend_nlerp(qs, w),
        "blend_log": lambda q, t, w, qs, a, b: rj.blend_log(qs, w),
        "mean_chordal": lambda q, t, w, qs, a, b: rj.mean_chordal(qs, w),
        "mean_karcher": lambda q, t, w, qs, a, b: rj.mean_karcher(qs, w),
        "align_vectors": lambda q, t, w, qs, a, b: rj.align_vectors(a, b)[0],
    }
    args = (q, t, w, qs, a, b)
    args64 = tuple(jnp.asarray(x, jnp.float64) for x in args)
    for name, fn in cases.items():
        out = fn(*args)
        assert out.dtype == dtype, name
        ref = fn(*args64)
        # as rotations (the blends and Wahba fix the sign by their own rules)
        err = float(jnp.max(rj.distance(out.astype(jnp.float64), ref)))
        assert err <= 2 * float(jnp.finfo(dtype).eps), (name, err)
    # the target: bfloat16 slerp within bfloat16 rounding of the float64 result
    s = rj.slerp(q[0], q[1], t)
    assert _ulps(s, rj.slerp(args64[0][0], args64[0][1], args64[1]), dtype) <= 1.0


@pytest.mark.parametrize("dtype", SIXTEEN, ids=lambda d: jnp.dtype(d).name)
def test_gradients_and_mixed_dtypes(dtype):
    p = rj.random(jax.random.key(0), (8,)).astype(dtype)
    q = rj.random(jax.random.key(1), (8,)).astype(dtype)
    g = jax.grad(lambda p: jnp.sum(rj.geodesic_loss(p, q).astype(jnp.float32)))(p)
    assert g.dtype == dtype and bool(jnp.all(jnp.isfinite(g.astype(jnp.float32))))
    # with float32 the promotion is float32, as in JAX; flags stay boolean
    assert rj.multiply(p, q.astype(jnp.float32)).dtype == jnp.float32
    m = rj.as_matrix(p)
    _, ok = rj.affine.logm(m, return_ok=True)
    assert ok.dtype == jnp.bool_
    assert rj.slerp(p, q, 0.5).dtype == dtype  # a Python scalar t is weak
