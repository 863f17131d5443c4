"""Rigid transforms as unit dual quaternions (rotjax.dualquat). Conversions and transforms
are checked against scipy and NumPy float64 references, sclerp against the closed form of
a screw motion and against the matrix exponential. Also covered: the DLB blend's
hemisphere alignment, finite values and gradients at pure translations and identical
inputs, and errors on bad input."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _cases import from_xyzw, quat_err, quats, to_xyzw, unit
from hypothesis import given
from hypothesis import strategies as st
from scipy.linalg import expm, logm
from scipy.spatial.transform import Rotation, Slerp
from test_quaternion import rotations

import rotjax as rj
from rotjax import _data
from rotjax import dualquat as dq
from rotjax.blend import blend_nlerp

# Compiled once per shape and dtype, shared by the tests.
from_rigid = jax.jit(dq.from_rigid)
as_rigid = jax.jit(dq.as_rigid)
from_matrix = jax.jit(dq.from_matrix)
as_matrix = jax.jit(dq.as_matrix)
multiply = jax.jit(dq.multiply)
conjugate = jax.jit(dq.conjugate)
inverse = jax.jit(dq.inverse)
normalize = jax.jit(dq.normalize)
transform = jax.jit(dq.transform)
blend = jax.jit(dq.blend, static_argnames="axis")
sclerp = jax.jit(dq.sclerp)

Q = quats(seed=5, n=40)  # uniform, shells near 0 and π, half turns, sign flips
T = np.random.default_rng(6).normal(size=(len(Q), 3)) * 2.0
IDENTITY = np.array([1.0, 0, 0, 0, 0, 0, 0, 0])
C8 = np.array([0.3, -0.5, 0.7, 0.2, -0.4, 0.6, 0.1, -0.8])  # a fixed cotangent
# rotjax.checking()'s errors: eqx.error_if's, or inside XLA's runtime error from a jit.
ERRORS = (eqx.EquinoxRuntimeError, jax.errors.JaxRuntimeError, ValueError)


def _name(dtype) -> str:
    return jnp.dtype(dtype).name


def _tol(dtype, f32: float = 2e-5, f64: float = 1e-12) -> float:
    return f32 if _name(dtype) == "float32" else f64


# ------------------------------------------------------------------ NumPy references


def np_from_rigid(q, t):
    """float64 ``(q, ½ (0, t) ⊗ q)`` for unit ``q``."""
    q = np.asarray(q, float)
    t = np.asarray(t, float)
    pure = np.concatenate([np.zeros(t.shape[:-1] + (1,)), t], -1)
    return np.concatenate([q, 0.5 * _data.qmul(pure, q)], -1)


def np_mul_dq(a, b):
    """float64 dual quaternion product ``(a_r b_r, a_r b_d + a_d b_r)``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    real = _data.qmul(a[..., :4], b[..., :4])
    dual = _data.qmul(a[..., :4], b[..., 4:]) + _data.qmul(a[..., 4:], b[..., :4])
    return np.concatenate([real, dual], -1)


def np_rigid(d):
    """float64 ``(q, t)`` of unit dual quaternions: ``t = 2 vec(d ⊗ r*)``."""
    d = np.asarray(d, float)
    return d[..., :4], 2.0 * _data.qmul(d[..., 4:], _data.qconj(d[..., :4]))[..., 1:]


def np_matrix(q, t):
    """float64 4×4 rigid matrices from scipy's rotation and ``t``."""
    q, t = np.asarray(q, float), np.asarray(t, float)
    m = np.zeros(q.shape[:-1] + (4, 4))
    m[..., :3, :3] = Rotation.from_quat(to_xyzw(q).reshape(-1, 4)).as_matrix().reshape(
        q.shape[:-1] + (3, 3)
    )
    m[..., :3, 3] = t
    m[..., 3, 3] = 1.0
    return m


def dq_err(a, b) -> float:
    """Largest component error of dual quaternions up to sign (as transforms)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    s = np.where(np.sum(a[..., :4] * b[..., :4], -1, keepdims=True) < 0, -1.0, 1.0)
    return float(np.max(np.abs(a * s - b)))


def unit_defect(x) -> tuple[float, float]:
    """``(max ||r| − 1|, max |r·d|)``: how far from a unit dual quaternion."""
    x = np.asarray(x, float)
    r, d = x[..., :4], x[..., 4:]
    return (
        float(np.max(np.abs(np.linalg.norm(r, axis=-1) - 1))),
        float(np.max(np.abs(np.sum(r * d, -1)))),
    )


def screw(axis, theta, point, pitch_d):
    """Rotation by ``theta`` about the unit ``axis`` through ``point`` followed by the
    translation ``pitch_d`` along the axis: ``(q, t)`` with ``t = (I − R) p + d n``."""
    n = unit(np.asarray(axis, float))
    theta = np.asarray(theta, float)
    q = np.concatenate([np.cos(theta / 2)[..., None], np.sin(theta / 2)[..., None] * n], -1)
    rot = Rotation.from_rotvec((theta[..., None] * n).reshape(-1, 3)).as_matrix()
    rot = rot.reshape(theta.shape + (3, 3))
    p = np.asarray(point, float)
    t = p - np.einsum("...ij,...j->...i", rot, p) + np.asarray(pitch_d)[..., None] * n
    return q, t


def random_dq(seed: int, shape: tuple[int, ...], scale: float = 2.0):
    rng = np.random.default_rng(seed)
    q = unit(rng.normal(size=shape + (4,)))
    return np_from_rigid(q, rng.normal(size=shape + (3,)) * scale)


# -------------------------------------------------------------------------- conversions


def test_from_rigid_and_as_rigid_round_trip(dtype):
    q, t = jnp.asarray(Q, dtype), jnp.asarray(T, dtype)
    d = from_rigid(q, t)
    assert d.shape == (len(Q), 8) and d.dtype == dtype
    assert dq_err(d, np_from_rigid(Q, T)) < _tol(dtype)
    np.testing.assert_array_equal(np.sign(d[:, :4]), np.sign(q))  # the sign is kept
    assert max(unit_defect(d)) < _tol(dtype)
    q2, t2 = as_rigid(d)
    assert np.max(np.abs(q2 - Q)) < _tol(dtype, 2e-6)
    assert np.max(np.abs(t2 - T)) < _tol(dtype)
    # from_rigid normalizes q, and broadcasts q against t.
    d2 = from_rigid(3.0 * q[:1], t)
    assert d2.shape == (len(Q), 8)
    assert dq_err(d2, np_from_rigid(np.broadcast_to(Q[:1], Q.shape), T)) < _tol(dtype)


def test_matrices_match_scipy_and_round_trip(dtype):
    d = from_rigid(jnp.asarray(Q, dtype), jnp.asarray(T, dtype))
    m = as_matrix(d)
    assert m.shape == (len(Q), 4, 4) and m.dtype == dtype
    want = np_matrix(Q, T)
    assert np.max(np.abs(m - want)) < _tol(dtype)
    np.testing.assert_array_equal(m[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (len(Q), 4)))
    # from_matrix inverts as_matrix up to the sign of the dual quaternion, from scipy's
    # matrices as well.
    assert dq_err(from_matrix(m), np_from_rigid(Q, T)) < _tol(dtype)
    back = from_matrix(jnp.asarray(want, dtype))
    assert dq_err(back, np_from_rigid(Q, T)) < _tol(dtype)
    assert max(unit_defect(back)) < _tol(dtype)


def test_multiply_is_the_matrix_product(dtype):
    a = from_rigid(jnp.asarray(Q, dtype), jnp.asarray(T, dtype))
    b = jnp.asarray(random_dq(7, (len(Q),)), dtype)
    lhs = as_matrix(multiply(a, b))
    rhs = as_matrix(a) @ as_matrix(b)
    assert np.max(np.abs(lhs - rhs)) < 4 * _tol(dtype)
    # Composition with scipy: rotation r_a r_b, translation R_a t_b + t_a.
    qa, ta = np_rigid(np.asarray(a, float))
    qb, tb = np_rigid(np.asarray(b, float))
    ra, rb = Rotation.from_quat(to_xyzw(qa)), Rotation.from_quat(to_xyzw(qb))
    q_ab, t_ab = as_rigid(multiply(a, b))
    assert quat_err(q_ab, from_xyzw((ra * rb).as_quat())) < 4 * _tol(dtype, 2e-6)
    assert np.max(np.abs(t_ab - (ra.apply(tb) + ta))) < 4 * _tol(dtype)
    assert multiply(a[:1], b[:, None]).shape == (len(Q), 1, 8)


def test_transform_is_the_matrix_and_scipy(dtype):
    rng = np.random.default_rng(8)
    x = rng.normal(size=(len(Q), 3)) * 3.0
    d = from_rigid(jnp.asarray(Q, dtype), jnp.asarray(T, dtype))
    got = transform(d, jnp.asarray(x, dtype))
    assert got.shape == (len(Q), 3) and got.dtype == dtype
    want = Rotation.from_quat(to_xyzw(Q)).apply(x) + T
    assert np.max(np.abs(got - want)) < 4 * _tol(dtype)
    xh = np.concatenate([x, np.ones((len(Q), 1))], -1)
    via = np.einsum("nij,nj->ni", np.asarray(as_matrix(d), float), xh)
    assert np.max(np.abs(got - via[:, :3])) < 4 * _tol(dtype)
    # Broadcasting: transforms (N, 1) against points (1, P).
    pts = jnp.asarray(rng.normal(size=(1, 5, 3)), dtype)
    out = transform(d[:, None], pts)
    assert out.shape == (len(Q), 5, 3)
    assert np.max(np.abs(out[3] - transform(d[3], pts[0]))) < _tol(dtype, 1e-6, 1e-15)


def test_non_unit_input_reads_as_its_normalization(dtype):
    """A dual-number multiple (ρ₀ + ε ρ₁) q̂ is the same transform, and normalize
    recovers q̂ from it."""
    d = from_rigid(jnp.asarray(Q, dtype), jnp.asarray(T, dtype))
    rng = np.random.default_rng(9)
    rho0 = rng.uniform(0.2, 3.0, size=(len(Q), 1)) * rng.choice([-1.0, 1.0], size=(len(Q), 1))
    rho1 = rng.normal(size=(len(Q), 1))
    scaled = jnp.concatenate([rho0 * d[:, :4], rho0 * d[:, 4:] + rho1 * d[:, :4]], -1)
    scaled = scaled.astype(dtype)
    q, t = as_rigid(scaled)
    assert np.max(np.abs(q * np.sign(rho0) - np.asarray(d[:, :4]))) < _tol(dtype)
    assert np.max(np.abs(t - T)) < 4 * _tol(dtype)
    assert np.max(np.abs(as_matrix(scaled) - as_matrix(d))) < 4 * _tol(dtype)
    n = normalize(scaled)
    assert max(unit_defect(n)) < _tol(dtype)
    assert dq_err(n, d) < 4 * _tol(dtype)
    # Idempotent to rounding: the second pass removes from n's dual part what the first
    # left along u, its rounding error. The first computed d/|r| − u (u·d)/|r|, two terms
    # of size |d|/|r| that cancel, so that error is a few eps times |d|/|r| of `scaled`
    # (6.3 for one row here, whose real part is 0.22: 1.9e-6 in float32 without FMA).
    sc = np.asarray(scaled, np.float64)
    cond = np.maximum(np.linalg.norm(sc[:, 4:], axis=-1) / np.linalg.norm(sc[:, :4], axis=-1),
                      1.0)[:, None]
    err = np.abs(np.asarray(normalize(n), np.float64) - np.asarray(n, np.float64))
    assert np.all(err <= 8 * np.finfo(dtype).eps * cond), np.max(err / cond)
    # A zero real part: the identity, finite.
    # A zero real part: the identity, finite (rows of the same shape: no new compile).
    zero = jnp.zeros((len(Q), 8), dtype).at[:, 5].set(2.0)
    np.testing.assert_array_equal(normalize(zero), np.broadcast_to(IDENTITY, zero.shape))
    qz, tz = as_rigid(zero)
    np.testing.assert_array_equal(qz, np.broadcast_to([1.0, 0, 0, 0], (len(Q), 4)))
    np.testing.assert_array_equal(tz, 0.0)
    assert np.all(np.isfinite(np.asarray(inverse(zero))))


@given(
    st.lists(st.floats(-3, 3), min_size=8, max_size=8).filter(
        lambda v: sum(x * x for x in v[:4]) > 1e-2
    )
)
def test_property_normalize(v):
    with jax.enable_x64(True):
        x = jnp.asarray(v, jnp.float64)
        n = normalize(x)
        assert max(unit_defect(n)) < 1e-13
        # The same transform, the real part r/|r|, and idempotent.
        for a, b in zip(as_rigid(n), as_rigid(x), strict=True):
            np.testing.assert_allclose(a, b, atol=1e-11)
        np.testing.assert_allclose(n[:4], unit(np.asarray(v[:4])), atol=1e-14)
        np.testing.assert_allclose(normalize(n), n, atol=1e-14)


def test_inverse_and_conjugate(dtype):
    d = from_rigid(jnp.asarray(Q, dtype), jnp.asarray(T, dtype))
    inv = inverse(d)
    eye = np.broadcast_to(IDENTITY, (len(Q), 8))
    assert np.max(np.abs(multiply(d, inv) - eye)) < 4 * _tol(dtype)
    assert np.max(np.abs(multiply(inv, d) - eye)) < 4 * _tol(dtype)
    # For unit dual quaternions the inverse is the conjugate.
    assert np.max(np.abs(inv - conjugate(d))) < 4 * _tol(dtype)
    np.testing.assert_array_equal(conjugate(d), np.asarray(d) * np.array([1, -1, -1, -1] * 2))
    # The inverse rigid transform: q* and −rotate(q*, t), as scipy's inverse.
    r = Rotation.from_quat(to_xyzw(Q))
    qi, ti = as_rigid(inv)
    assert np.max(np.abs(ti - (-r.inv().apply(T)))) < 4 * _tol(dtype)
    assert np.max(np.abs(as_matrix(inv) @ as_matrix(d) - np.eye(4))) < 4 * _tol(dtype)
    # Non-unit: still the multiplicative inverse.
    x = jnp.asarray(np.random.default_rng(10).normal(size=(len(Q), 8)), dtype)
    assert np.max(np.abs(multiply(x, inverse(x)) - IDENTITY)) < _tol(dtype, 2e-4, 1e-11)


# --------------------------------------------------------------------------- sclerp


SCREW_THETAS = np.array([0.0, 1e-9, 1e-5, 0.3, 1.7, 3.0, np.pi - 1e-3, np.pi - 1e-7])


def _screw_case(seed: int = 11):
    """Screw motions about random axes through random points, with the angles
    SCREW_THETAS (0 included: a pure translation along the axis) and random pitches."""
    rng = np.random.default_rng(seed)
    k = len(SCREW_THETAS)
    axis = unit(rng.normal(size=(k, 3)))
    point = rng.normal(size=(k, 3))
    pitch = rng.normal(size=k)
    return axis, point, pitch


PAD = 64  # every sclerp value test runs on (PAD, 8) rows: one compile per dtype


def sclerp_rows(dq0, dq1, t, dtype):
    """``sclerp`` of NumPy inputs, broadcast, flattened and padded to ``PAD`` rows (with
    identities), so that the tests share one compiled function; a NumPy result of the
    broadcast shape."""
    dq0, dq1, t = (np.asarray(x, float) for x in (dq0, dq1, t))
    shape = np.broadcast_shapes(dq0.shape[:-1], dq1.shape[:-1], t.shape)
    m = int(np.prod(shape))
    assert m <= PAD

    def rows(x, last, fill):
        x = np.broadcast_to(x, shape + last).reshape((m,) + last)
        return jnp.asarray(np.concatenate([x, np.broadcast_to(fill, (PAD - m,) + last)]), dtype)

    out = sclerp(rows(dq0, (8,), IDENTITY), rows(dq1, (8,), IDENTITY), rows(t, (), 0.0))
    return np.asarray(out)[:m].reshape(shape + (8,))


@pytest.mark.parametrize("base", ["identity", "random"])
def test_sclerp_is_exact_on_a_screw(dtype, base):
    axis, point, pitch = _screw_case()
    q1, t1 = screw(axis, SCREW_THETAS, point, pitch)
    s = np_from_rigid(q1, t1)
    a = np.broadcast_to(IDENTITY, s.shape) if base == "identity" else random_dq(12, (len(s),))
    a_m = np_matrix(*np_rigid(a))
    dq1 = np_mul_dq(a, s)
    taus = np.array([0.0, 0.25, 0.5, 0.9, 1.0, -0.5, 1.5])[:, None]
    got = sclerp_rows(a, dq1, taus, dtype)
    assert got.shape == (len(taus), len(s), 8) and got.dtype == dtype
    assert max(unit_defect(got)) < _tol(dtype)
    # The closed form: angle τθ about the same line, translation τd along it.
    qt, tt = screw(axis, taus * SCREW_THETAS, point, taus * pitch)
    want = a_m @ np_matrix(qt, tt)
    scale = 1.0 + np.max(np.abs(t1))
    # In float32, a relative angle within rounding of π after composing with a random
    # base is ambiguous (the dot product of the real parts, cos(θ/2), may round to either
    # sign): those columns are left out there.
    cols = SCREW_THETAS < np.pi - 1e-5 if base == "random" and _name(dtype) == "float32" else ...
    err = np.abs(np.asarray(as_matrix(got), float) - want)[:, cols]
    assert np.max(err) < _tol(dtype, 3e-5, 1e-12) * scale
    if base == "identity":
        # The screw parameters themselves, for t in [0, 1]: rotation angle tθ (scipy's
        # magnitude) and translation along the axis t·d.
        q, tr = np_rigid(got[:5])
        angle = Rotation.from_quat(to_xyzw(q.reshape(-1, 4))).magnitude().reshape(5, -1)
        assert np.max(np.abs(angle - taus[:5] * SCREW_THETAS)) < _tol(dtype, 2e-6, 1e-13)
        along = np.sum(tr * axis, -1)
        assert np.max(np.abs(along - taus[:5] * pitch)) < _tol(dtype, 2e-6, 1e-14)
    # Endpoints: dq0 itself at t = 0, dq1 (up to sign) at t = 1.
    assert dq_err(got[0], a) < _tol(dtype)
    assert dq_err(got[4][cols], dq1[cols]) < _tol(dtype) * scale


def _screw_strategy():
    small = st.one_of(st.just(0.0), st.floats(-12, -1).map(lambda u: 10.0**u))
    near_pi = st.floats(-12, -1).map(lambda u: np.pi - 10.0**u)
    theta = st.one_of(small, near_pi, st.floats(0.0, 3.1))
    axis = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda a: sum(x * x for x in a) > 1e-2)
    point = st.tuples(*[st.floats(-3, 3)] * 3)
    return st.tuples(axis, theta, point, st.floats(-3, 3), st.floats(-0.5, 1.5))


@given(_screw_strategy(), rotations, st.tuples(*[st.floats(-3, 3)] * 3))
def test_property_sclerp_on_screws(screw_args, q0, t0):
    """A screw about any line (angles at and near 0, near π), after any base transform,
    at any t in [−0.5, 1.5]: the closed form, in float64."""
    axis, theta, point, pitch, tau = screw_args
    with jax.enable_x64(True):
        q1, t1 = screw(axis, theta, point, pitch)
        a = np_from_rigid(q0, t0)
        got = sclerp_rows(a, np_mul_dq(a, np_from_rigid(q1, t1)), tau, jnp.float64)
        qt, tt = screw(axis, tau * theta, point, tau * pitch)
        want = np_matrix(q0, t0) @ np_matrix(qt, tt)
        assert np.max(np.abs(np.asarray(as_matrix(got[None]))[0] - want)) < 1e-11
        assert max(unit_defect(got)) < 1e-14


def test_sclerp_matches_the_matrix_exponential_and_scipy_slerp(x64):
    """General pairs: A expm(τ logm(A⁻¹ B)) and, for the rotation, scipy's Slerp."""
    a, b = random_dq(13, (12,)), random_dq(14, (12,))
    a[::3] *= -1.0  # signs do not matter
    taus = np.linspace(0.0, 1.0, 5)
    got = sclerp_rows(a[None], b[None], taus[:, None], jnp.float64)
    ma, mb = np_matrix(*np_rigid(a)), np_matrix(*np_rigid(b))
    gm = np.asarray(as_matrix(got))
    for i in range(len(a)):
        log = logm(np.linalg.solve(ma[i], mb[i])).real
        for j, tau in enumerate(taus):
            assert np.max(np.abs(gm[j, i] - ma[i] @ expm(tau * log))) < 1e-9
        slerp = Slerp([0.0, 1.0], Rotation.from_quat(to_xyzw(np.stack([a[i, :4], b[i, :4]]))))
        want = from_xyzw(slerp(taus).as_quat())
        s = np.sign(np.sum(got[:, i, :4] * want, -1, keepdims=True))
        assert np.max(np.abs(got[:, i, :4] * s - want)) < 1e-13


def test_sclerp_shortest_path_and_midpoint(dtype):
    a, b = random_dq(15, (6,)), random_dq(16, (6,))
    half = sclerp_rows(a, b, 0.5, dtype)
    # −dq1 is the same transform: the same curve, bit for bit.
    np.testing.assert_array_equal(sclerp_rows(a, -b, 0.5, dtype), half)
    # The midpoint of two transforms is their equal-weight DLB (exact for two inputs:
    # the dual normalization of 1 + x̂ is the square root of a unit x̂).
    ab = jnp.asarray(np.stack([a, b], axis=-2), dtype)
    mid = blend(ab, jnp.ones(2, dtype))
    assert dq_err(mid, half) < _tol(dtype)


def test_sclerp_broadcasts(x64):
    a, b = random_dq(15, (6,)), random_dq(16, (6,))
    t = np.array([[0.0], [0.5], [1.0]])
    out = dq.sclerp(a, b, t)  # eager: (6, 8), (6, 8) and (3, 1) give (3, 6, 8)
    assert out.shape == (3, 6, 8) and out.dtype == jnp.float64
    np.testing.assert_allclose(out, sclerp_rows(a, b, t, jnp.float64), atol=1e-15)
    shape = jax.eval_shape(dq.sclerp, jnp.ones((2, 1, 8)), jnp.ones((5, 8)), jnp.ones((4, 1, 1)))
    assert shape.shape == (4, 2, 5, 8)


SPECIAL = {  # (dq0, dq1) pairs, each run at t = 0, 0.3 and 1 (one compile per dtype)
    "pure_translation": (IDENTITY, np_from_rigid([1.0, 0, 0, 0], [0.5, -1.0, 2.0])),
    "identical": (random_dq(17, ()), random_dq(17, ())),
    "identical_opposite_signs": (random_dq(17, ()), -random_dq(17, ())),
    "identity_pair": (IDENTITY, IDENTITY),
    "translation_after_rotation": (
        random_dq(18, ()),
        np_mul_dq(random_dq(18, ()), np_from_rigid([1.0, 0, 0, 0], [0.0, 3.0, -1.0])),
    ),
    "tiny_angle": (IDENTITY, np_from_rigid(*screw([0.0, 0, 1], 1e-7, [1.0, 0, 0], 0.2))),
    "near_pi": (IDENTITY, np_from_rigid(*screw([0.0, 1, 0], np.pi - 1e-6, [1.0, 0, 0], 0.2))),
    "half_turn": (IDENTITY, np_from_rigid([0.0, 1, 0, 0], [0.3, 0.4, 0.5])),
}


def _special_batch():
    pairs = list(SPECIAL.values())
    dq0 = np.stack([p[0] for p in pairs for _ in range(3)])
    dq1 = np.stack([p[1] for p in pairs for _ in range(3)])
    return dq0, dq1, np.tile([0.0, 0.3, 1.0], len(pairs))


def _sclerp_loss(dq0, dq1, t):
    return jnp.sum(dq.sclerp(dq0, dq1, t) * jnp.asarray(C8, dq0.dtype))


_sclerp_grad = jax.jit(jax.grad(_sclerp_loss, argnums=(0, 1, 2)))


def test_sclerp_finite_values_and_gradients_at_special_inputs(dtype, debug_nans):
    dq0, dq1, t = _special_batch()
    out = sclerp_rows(dq0, dq1, t, dtype)
    assert np.all(np.isfinite(out))
    assert max(unit_defect(out)) < _tol(dtype)
    # Pure translation: the translations lerp, the rotation stays.
    q, tr = np_rigid(out[:3])
    np.testing.assert_allclose(q, np.broadcast_to([1.0, 0, 0, 0], (3, 4)), atol=_tol(dtype))
    np.testing.assert_allclose(tr, np.outer([0.0, 0.3, 1.0], [0.5, -1.0, 2.0]), atol=_tol(dtype))
    # Identical inputs, either sign, and the identity pair: dq0 throughout.
    for row in range(3, 12):
        assert dq_err(out[row], dq0[row]) < _tol(dtype)
    g0, g1, gt = _sclerp_grad(*(jnp.asarray(x, dtype) for x in (dq0, dq1, t)))
    for g in (g0, g1, gt):
        assert np.all(np.isfinite(np.asarray(g)))
    # d/dt at a pure translation: d(t) = ½ (0, t·v), so the derivative is ½ C8·(0, v).
    np.testing.assert_allclose(gt[:3], 0.5 * C8[5:] @ [0.5, -1.0, 2.0], rtol=_tol(dtype, 1e-5))
    # At identical inputs nothing moves with t.
    np.testing.assert_allclose(gt[3:12], 0.0, atol=_tol(dtype, 1e-5, 1e-12))


def test_sclerp_gradients_match_finite_differences(x64):
    """Near θ = 0 the Taylor branches give the right derivatives, not just finite ones:
    for each row, the gradient's directional derivative against central differences."""
    dq0, dq1, t = _special_batch()
    rng = np.random.default_rng(19)
    v0, v1, vt = (rng.normal(size=x.shape) for x in (dq0, dq1, t))
    g0, g1, gt = (np.asarray(g) for g in _sclerp_grad(*(jnp.asarray(x) for x in (dq0, dq1, t))))
    directional = np.sum(g0 * v0, -1) + np.sum(g1 * v1, -1) + gt * vt
    h = 1e-6
    plus = sclerp_rows(dq0 + h * v0, dq1 + h * v1, t + h * vt, jnp.float64) @ C8
    minus = sclerp_rows(dq0 - h * v0, dq1 - h * v1, t - h * vt, jnp.float64) @ C8
    fd = (plus - minus) / (2 * h)
    # Not the half turn or near π: central differences need both sides on the same
    # branch of the shortest-path flip (there cos(θ/2) ≈ 0).
    keep = np.repeat([k not in ("near_pi", "half_turn") for k in SPECIAL], 3)
    assert np.max(np.abs(directional - fd)[keep]) < 1e-6 * (1 + np.max(np.abs(fd)))


# ---------------------------------------------------------------------------- blend


def test_blend_of_one_transform_gives_it_back(dtype):
    d = from_rigid(jnp.asarray(Q, dtype), jnp.asarray(T, dtype))
    out = blend(d[:, None, :], jnp.ones((len(Q), 1), dtype))
    assert out.shape == (len(Q), 8) and out.dtype == dtype
    assert np.max(np.abs(out - d)) < _tol(dtype)


def test_blend_is_unit_and_aligns_hemispheres(dtype):
    rng = np.random.default_rng(20)
    d = np.asarray(random_dq(21, (30, 4)))
    d = d * rng.choice([-1.0, 1.0], size=(30, 4, 1))
    w = rng.uniform(0.05, 1.0, size=(30, 4))
    dj, wj = jnp.asarray(d, dtype), jnp.asarray(w, dtype)
    out = blend(dj, wj)
    assert out.shape == (30, 8)
    assert max(unit_defect(out)) < _tol(dtype)
    # The real part is blend_nlerp of the real parts, with the first input as reference.
    ref = blend_nlerp(dj[..., :4], wj, reference=dj[:, 0, :4])
    assert np.max(np.abs(out[:, :4] - ref)) < _tol(dtype, 2e-6)
    # Flipping any input's sign does not change the blend, except the first input's,
    # which flips the result.
    flips = np.ones((30, 4, 1))
    flips[:, 1:] = rng.choice([-1.0, 1.0], size=(30, 3, 1))
    flipped = blend(jnp.asarray(d * flips, dtype), wj)
    np.testing.assert_allclose(flipped, out, atol=_tol(dtype, 1e-6))
    # A transform and its sign-flipped copy: the transform, whatever the weights.
    one = d[:, :1]
    pair = jnp.asarray(np.concatenate([one, -one, -one, one], axis=1), dtype)
    back = blend(pair, wj)
    assert np.max(np.abs(back - one[:, 0])) < _tol(dtype)
    back = blend(-pair, wj)
    assert np.max(np.abs(back + one[:, 0])) < _tol(dtype)
    # Weights all 0: the identity.
    np.testing.assert_array_equal(blend(dj, jnp.zeros_like(wj)), np.broadcast_to(IDENTITY, (30, 8)))


def test_blend_is_order_free_for_nearby_transforms(dtype):
    """Inputs within one hemisphere of each other: a permutation changes the reference
    (the first input) and so at most the overall sign of the result."""
    rng = np.random.default_rng(25)
    base = random_dq(26, (30, 1))
    q = _data.qexp(rng.normal(size=(30, 4, 3)) * 0.3)  # within about 0.5 rad of base
    d = np_mul_dq(base, np_from_rigid(q, rng.normal(size=(30, 4, 3)) * 0.5))
    d = d * rng.choice([-1.0, 1.0], size=(30, 4, 1))
    w = rng.uniform(0.05, 1.0, size=(30, 4))
    out = np.asarray(blend(jnp.asarray(d, dtype), jnp.asarray(w, dtype)))
    p = rng.permutation(4)
    got = np.asarray(blend(jnp.asarray(d[:, p], dtype), jnp.asarray(w[:, p], dtype)))
    assert dq_err(got, out) < _tol(dtype, 2e-6)


def test_blend_axis_and_broadcasting(x64):
    dtype = x64
    d = jnp.asarray(random_dq(22, (3, 5)), dtype)  # N = 3 along axis 0
    w = jnp.asarray(np.random.default_rng(23).uniform(0.1, 1, size=(3, 5)), dtype)
    ref = blend(jnp.moveaxis(d, 0, 1), w.T)
    np.testing.assert_allclose(blend(d, w, axis=0), ref, atol=_tol(dtype, 1e-6, 1e-15))
    # weights (2, 1, 5, 3) against dqs (5, 3, 8) along axis -2: new batch dimensions.
    ww = jnp.stack([w.T, 2.0 * w.T])[:, None]
    out = blend(jnp.moveaxis(d, 0, 1), ww)
    assert out.shape == (2, 1, 5, 8)
    np.testing.assert_allclose(out[0, 0], ref, atol=_tol(dtype, 1e-6, 1e-15))
    np.testing.assert_allclose(out[1, 0], ref, atol=_tol(dtype, 1e-6, 1e-15))  # scale-free


_blend_grad = jax.jit(jax.grad(lambda d, w: jnp.sum(dq.blend(d, w) * jnp.asarray(C8, d.dtype)),
                               argnums=(0, 1)))


def test_blend_gradients_finite_with_opposite_signs(dtype, debug_nans):
    a = random_dq(24, ())
    d = jnp.asarray(np.stack([np.stack([a, -a]), np.stack([a, a]), np.stack([IDENTITY, a])]), dtype)
    w = jnp.asarray([[0.5, 0.5], [1.0, 1.0], [0.3, 0.7]], dtype)
    gd, gw = _blend_grad(d, w)
    assert np.all(np.isfinite(np.asarray(gd))) and np.all(np.isfinite(np.asarray(gw)))


# --------------------------------------------------------------------------- errors


GOOD = np.concatenate([[1.0, 0, 0, 0], [0.0, 0.5, 0, 0]])
NAN8 = np.where(np.arange(8) == 5, np.nan, GOOD)


@pytest.mark.parametrize(
    "fn, args, kwargs, word, exc",
    [
        (dq.from_rigid, (np.ones(3), np.ones(3)), {}, "q: expected shape", ValueError),
        (dq.from_rigid, (np.ones(4), np.ones(4)), {}, "t: expected shape", ValueError),
        (dq.from_rigid, (np.ones((2, 4)), np.ones((3, 3))), {}, "q and t: batch", ValueError),
        (dq.from_rigid, (np.ones(4), [np.inf, 0, 0]), {}, "t: expected finite", ValueError),
        (dq.as_rigid, (np.ones(7),), {}, "dq: expected shape", ValueError),
        (dq.as_rigid, (NAN8,), {}, "dq: expected finite", ValueError),
        (dq.as_rigid, ("abc",), {}, "dq: expected an array of floats", TypeError),
        (dq.as_rigid, (np.ones(8) * 1j,), {}, "dq: expected a real floating array", TypeError),
        (dq.from_matrix, (np.eye(3),), {}, "m: expected shape", ValueError),
        (dq.from_matrix, (np.full((4, 4), np.nan),), {}, "m: expected finite", ValueError),
        (dq.as_matrix, (np.ones((2, 4)),), {}, "dq: expected shape", ValueError),
        (dq.multiply, (GOOD, np.ones(4)), {}, "b: expected shape", ValueError),
        (dq.multiply, (np.ones((2, 8)), np.ones((3, 8))), {}, "a and b: batch", ValueError),
        (dq.conjugate, (np.ones(4),), {}, "dq: expected shape", ValueError),
        (dq.inverse, (NAN8,), {}, "dq: expected finite", ValueError),
        (dq.normalize, (np.ones((3, 9)),), {}, "dq: expected shape", ValueError),
        (dq.transform, (GOOD, np.ones(4)), {}, "points: expected shape", ValueError),
        (dq.transform, (GOOD, [0.0, np.nan, 0]), {}, "points: expected finite", ValueError),
        (dq.blend, (np.ones(8), np.ones(1)), {}, "dqs: expected shape", ValueError),
        (dq.blend, (np.ones((0, 8)), np.ones(0)), {}, "dqs: expected at least one", ValueError),
        (dq.blend, (np.ones((3, 8)), np.ones(4)), {}, "weights: expected one weight", ValueError),
        (dq.blend, (np.ones((2, 3, 8)), np.ones((3, 2))), {}, "weights: expected", ValueError),
        (dq.blend, (np.ones((3, 8)), [1.0, np.nan, 1.0]), {}, "weights: expected finite",
         ValueError),
        (dq.blend, (np.ones((3, 8)), np.ones(3)), {"axis": -1}, "axis: expected", ValueError),
        (dq.blend, (np.ones((3, 8)), np.ones(3)), {"axis": 1}, "axis: expected", ValueError),
        (dq.blend, (np.ones((3, 8)), np.ones(3)), {"axis": 1.0}, "axis: expected an integer",
         TypeError),
        (dq.sclerp, (GOOD, np.ones(7), 0.5), {}, "dq1: expected shape", ValueError),
        (dq.sclerp, (np.ones((2, 8)), GOOD, np.ones(3)), {}, "dq0 and dq1 and t: batch",
         ValueError),
        (dq.sclerp, (GOOD, GOOD, np.nan), {}, "t: expected finite", ValueError),
        (dq.sclerp, (NAN8, GOOD, 0.5), {}, "dq0: expected finite", ValueError),
    ],
)
def test_bad_input_raises_naming_the_argument(fn, args, kwargs, word, exc):
    with pytest.raises(exc, match="^" + word) as info:
        fn(*args, **kwargs)
    msg = str(info.value)
    assert "got" in msg or "do not broadcast" in msg


def test_shape_errors_raise_under_jit_and_values_are_checked_by_checking():
    with pytest.raises(ValueError, match="^dq: expected shape"):
        jax.jit(dq.as_rigid)(jnp.ones(7))
    # Under jit the values are traced: no error, the NaN propagates (documented) ...
    out = jax.jit(dq.normalize)(jnp.asarray(NAN8))
    assert np.isnan(np.asarray(out)).any()
    # ... unless traced inside rotjax.checking() (a fresh lambda: traces are cached).
    with rj.checking(), pytest.raises(ERRORS, match="dq: expected finite"):
        jax.block_until_ready(jax.jit(lambda x: dq.normalize(x))(jnp.asarray(NAN8)))
