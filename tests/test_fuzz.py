"""A fuzz run: 10⁶ float32 inputs per function (the shells near 0 and π, non-unit and
zero quaternions, rotation vectors up to length 100, gimbal lock, degenerate 6D), and no
non-finite value or gradient (a VJP with a random cotangent) anywhere."""

from __future__ import annotations

import zlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _functions import FUNCTIONS

import rotjax as rj

N = 1_000_000


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _fuzz_inputs(kind: str, rng: np.random.Generator) -> np.ndarray:
    n4 = N // 4
    axes = _unit(rng.normal(size=(N, 3)))
    if kind in ("quat", "matrix"):
        small = 10.0 ** rng.uniform(-30, -1, n4)
        near_pi = np.pi - 10.0 ** rng.uniform(-30, -1, n4)
        theta = np.concatenate([small, near_pi, rng.uniform(0, np.pi, N - 2 * n4)])
        theta[:5] = [0.0, np.pi, np.pi, 0.0, np.pi]
        q = np.concatenate([np.cos(theta / 2)[:, None], np.sin(theta / 2)[:, None] * axes], -1)
        q[5:20] = np.eye(4)[np.arange(15) % 4]  # w = 0 exactly: half turns, and ±identity
        q *= rng.choice([-1.0, 1.0], size=(N, 1))
        if kind == "matrix":
            return np.asarray(rj.as_matrix(jnp.asarray(q, jnp.float32))).reshape(N, 9)
        scale = np.where(rng.random(N) < 0.25, 10.0 ** rng.uniform(-3, 3, N), 1.0)
        q = q * scale[:, None]
        q[20:30] = 0.0
        return q
    if kind == "rotvec":
        length = np.concatenate(
            [
                10.0 ** rng.uniform(-30, 2, n4),
                rng.uniform(0, 100, n4),
                2 * np.pi * rng.integers(0, 16, n4) + rng.normal(scale=1e-6, size=n4),
                np.pi + rng.normal(scale=1e-6, size=N - 3 * n4),
            ]
        )
        length[:3] = 0.0
        return axes * length[:, None]
    if kind == "euler":
        e = rng.uniform(-2 * np.pi, 2 * np.pi, size=(N, 3))
        lock = rng.random(N) < 0.3
        e[lock, 1] = rng.choice([0.0, np.pi / 2, -np.pi / 2, np.pi], size=lock.sum())
        return e
    if kind == "6d":
        x = rng.normal(size=(N, 6))
        x[: N // 8, 3:] = x[: N // 8, :3] * rng.normal(size=(N // 8, 1))  # parallel columns
        x[N // 8 : N // 4, :3] = 0.0
        return x
    if kind == "axis_angle":
        a = np.concatenate([axes, rng.uniform(-100, 100, size=(N, 1))], -1)
        a[: N // 16, :3] = 0.0
        return a
    raise KeyError(kind)


_INPUTS: dict[str, jax.Array] = {}


def _inputs(kind: str) -> jax.Array:
    if kind not in _INPUTS:
        rng = np.random.default_rng(zlib.crc32(kind.encode()))  # the same in every process
        _INPUTS[kind] = jnp.asarray(_fuzz_inputs(kind, rng), jnp.float32)
    return _INPUTS[kind]


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_fuzz_no_nonfinite_value_or_gradient(name):
    kind, fn = FUNCTIONS[name]
    x = _inputs(kind)
    assert x.shape[0] == N and x.dtype == jnp.float32

    def value_and_vjp(x):
        out, pullback = jax.vjp(jax.vmap(fn), x)
        cot = jax.random.normal(jax.random.key(0), out.shape, out.dtype)
        (g,) = pullback(cot)
        return out, g

    # With LLVM's optimizations, for this program alone: the suite compiles at -O0
    # (conftest), where these 10⁶-input kernels ran 40 s for the whole table against 17 s
    # optimized, for 8 s of compiles against 15 s (a /tmp script, both in one process);
    # this file took 23.7–31.1 s with it, 30.2–43.1 s without (`pytest -n 0`, three runs
    # each, alternated).
    compiled = jax.jit(value_and_vjp).lower(x).compile(
        compiler_options={"xla_backend_optimization_level": 2})
    out, g = compiled(x)
    for what, arr in (("value", out), ("gradient", g)):
        finite = np.isfinite(np.asarray(arr)).reshape(N, -1).all(-1)
        assert finite.all(), f"{name}: non-finite {what} at {np.asarray(x)[~finite][:5]}"
