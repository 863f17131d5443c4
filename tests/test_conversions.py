"""rotjax.conversions against scipy.spatial.transform (float64 to 1e-12 on random inputs
and on the shells near 0 and π), and round trips in float32 and float64."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _cases import TOL, from_xyzw, quat_err, quats, rot_dist, to_xyzw, unit
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from test_quaternion import rotations

import rotjax as rj

Q = quats(seed=11)
SEQS = ["xyz", "xzy", "yxz", "yzx", "zxy", "zyx", "xyx", "xzx", "yxy", "yzy", "zxz", "zyz"]
ALL_SEQS = SEQS + [s.upper() for s in SEQS]


def _name(dtype) -> str:
    return jnp.dtype(dtype).name


def _scipy(q):
    return Rotation.from_quat(to_xyzw(np.asarray(q, float)))


# ------------------------------------------------------------------- float64 vs scipy


def test_as_matrix_matches_scipy(x64):
    np.testing.assert_allclose(rj.as_matrix(jnp.asarray(Q)), _scipy(Q).as_matrix(), atol=1e-12)


def test_as_matrix_of_non_unit_quaternion_is_a_rotation(x64):
    q = jnp.asarray(Q) * 3.7
    np.testing.assert_allclose(rj.as_matrix(q), _scipy(Q).as_matrix(), atol=1e-12)
    np.testing.assert_array_equal(rj.as_matrix(jnp.zeros(4)), np.eye(3))


def test_from_matrix_matches_scipy(x64):
    m = _scipy(Q).as_matrix()
    got = rj.from_matrix(jnp.asarray(m))
    assert quat_err(got, Q) < 1e-12
    assert quat_err(got, from_xyzw(Rotation.from_matrix(m).as_quat())) < 1e-12


def test_from_matrix_every_branch(dtype):
    # Rotations that make each of w, x, y, z the largest component pick each branch.
    eye = np.eye(4)
    rng = np.random.default_rng(5)
    q = unit(eye[None] * 3 + 0.3 * rng.normal(size=(50, 4, 4))).reshape(-1, 4)
    q = np.concatenate([q, quats(seed=6)])
    m = jnp.asarray(_scipy(q).as_matrix(), dtype)
    assert quat_err(rj.from_matrix(m), q) < 4 * TOL[_name(dtype)]


def test_rotvec_matches_scipy(x64):
    np.testing.assert_allclose(rj.as_rotvec(jnp.asarray(Q)), _scipy(Q).as_rotvec(), atol=1e-12)
    r = _scipy(Q).as_rotvec()
    r = np.concatenate([r, r * 3.0, r * 30.0])  # any length, past π and 2π
    want = from_xyzw(Rotation.from_rotvec(r).as_quat())
    np.testing.assert_allclose(rj.from_rotvec(jnp.asarray(r)), want, atol=1e-12)
    assert rj.log is rj.as_rotvec and rj.exp is rj.from_rotvec


def test_as_rotvec_range_and_tie_at_pi(x64):
    r = np.asarray(rj.as_rotvec(jnp.asarray(Q)))
    assert np.all(np.linalg.norm(r, axis=-1) <= np.pi + 1e-15)
    half_turns = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -0.6, -0.8], [0.0, 0.0, 0.0, -1]])
    got = np.asarray(rj.as_rotvec(jnp.asarray(half_turns)))
    np.testing.assert_allclose(got, _scipy(half_turns).as_rotvec(), atol=1e-15)
    np.testing.assert_allclose(got, np.pi * np.array([[1, 0, 0], [0, 0.6, 0.8], [0, 0, 1]]))


def test_axis_angle(x64):
    axis, ang = rj.as_axis_angle(jnp.asarray(Q))
    r = _scipy(Q).as_rotvec()
    np.testing.assert_allclose(axis * ang[..., None], r, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(axis, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(ang, _scipy(Q).magnitude(), atol=1e-12)
    back = rj.from_axis_angle(axis, ang)
    assert quat_err(back, Q) < 1e-12
    # the identity: axis x by convention; a zero axis reads as x
    a0, t0 = rj.as_axis_angle(jnp.asarray([1.0, 0, 0, 0]))
    np.testing.assert_array_equal(a0, [1.0, 0, 0])
    assert float(t0) == 0.0
    np.testing.assert_allclose(rj.from_axis_angle(jnp.zeros(3), 0.5), Q[:0].sum(0) + [
        np.cos(0.25), np.sin(0.25), 0, 0])
    # unnormalized axes, broadcast angles
    q = rj.from_axis_angle(jnp.asarray([[0.0, 0.0, 2.0]]), jnp.asarray([0.1, 0.2, 0.3]))
    assert q.shape == (3, 4)
    np.testing.assert_allclose(q[:, 3], np.sin(np.array([0.05, 0.1, 0.15])), atol=1e-15)


@pytest.mark.parametrize("seq", ALL_SEQS)
def test_euler_matches_scipy(x64, seq):
    rs = _scipy(Q)
    want = rs.as_euler(seq, suppress_warnings=True)
    got = np.asarray(rj.as_euler(jnp.asarray(Q), seq))
    # Away from gimbal lock the angles agree to 1e-12.
    mid = want[:, 1] if seq[0].lower() == seq[2].lower() else want[:, 1] + np.pi / 2
    regular = (np.abs(mid) > 1e-6) & (np.abs(mid - np.pi) > 1e-6)
    assert regular.sum() > len(Q) // 2
    err = np.abs(got - want)
    err = np.minimum(err, 2 * np.pi - err)  # ±π are the same angle
    assert np.max(err[regular]) < 1e-12
    # Everywhere, including gimbal lock, the rotation round-trips.
    assert rot_dist(rj.from_euler(seq, jnp.asarray(got)), Q) < 1e-9
    # from_euler matches scipy
    angles = np.random.default_rng(3).uniform(-np.pi, np.pi, size=(64, 3))
    want_q = from_xyzw(Rotation.from_euler(seq, angles).as_quat())
    assert quat_err(rj.from_euler(seq, jnp.asarray(angles)), want_q) < 1e-12


@pytest.mark.parametrize("seq", ["xyz", "ZYX", "zxz", "YXY"])
def test_euler_gimbal_lock_follows_scipy(x64, seq):
    symmetric = seq[0].lower() == seq[2].lower()
    mids = [0.0, np.pi] if symmetric else [np.pi / 2, -np.pi / 2]
    angles = np.array([[0.4, m, -0.9] for m in mids] + [[-2.5, m, 1.3] for m in mids])
    rot = Rotation.from_euler(seq, angles)
    with pytest.warns(UserWarning, match="Gimbal"):
        want = rot.as_euler(seq)
    got = np.asarray(rj.as_euler(jnp.asarray(from_xyzw(rot.as_quat())), seq))
    np.testing.assert_allclose(got, want, atol=1e-9)
    np.testing.assert_array_equal(got[:, 2], 0.0)  # the third angle is set to 0
    assert rot_dist(rj.from_euler(seq, jnp.asarray(got)), from_xyzw(rot.as_quat())) < 1e-9


def test_6d(dtype):
    q = jnp.asarray(Q, dtype)
    x = rj.as_6d(q)
    m = np.asarray(rj.as_matrix(q))
    np.testing.assert_allclose(x[..., :3], m[..., :, 0], atol=1e-7)
    np.testing.assert_allclose(x[..., 3:], m[..., :, 1], atol=1e-7)
    assert quat_err(rj.from_6d(x), Q) < 4 * TOL[_name(dtype)]
    # Gram–Schmidt of a perturbed, scaled input gives the nearest-in-GS-sense rotation
    noisy = 2.5 * x + 0.01 * jnp.asarray(np.random.default_rng(0).normal(size=x.shape), dtype)
    mm = np.asarray(rj.as_matrix(rj.from_6d(noisy)), float)
    np.testing.assert_allclose(mm @ np.swapaxes(mm, -1, -2), np.broadcast_to(np.eye(3), mm.shape),
                               atol=10 * TOL[_name(dtype)])
    np.testing.assert_allclose(mm[..., :, 0], unit(np.asarray(noisy[..., :3], float)),
                               atol=10 * TOL[_name(dtype)])
    # degenerate input stays finite and is a rotation
    bad = jnp.asarray([[0.0] * 6, [1.0, 0, 0, 2.0, 0, 0], [0, 0, 0, 0, 1.0, 0]], dtype)
    out = rj.from_6d(bad)
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-6)


def test_xyzw_interop(x64):
    q = jnp.asarray(Q)
    np.testing.assert_array_equal(rj.as_xyzw(q), to_xyzw(Q))
    np.testing.assert_array_equal(rj.from_xyzw(rj.as_xyzw(q)), Q)
    np.testing.assert_allclose(
        _scipy(Q).as_matrix(), Rotation.from_quat(np.asarray(rj.as_xyzw(q))).as_matrix()
    )


# ---------------------------------------------------------------- float32 round trips


def test_round_trips_float32():
    q = jnp.asarray(Q, jnp.float32)
    q64 = np.asarray(q, float)
    assert rot_dist(rj.exp(rj.log(q)), q64) < 2e-6
    assert rot_dist(rj.from_matrix(rj.as_matrix(q)), q64) < 2e-6
    for seq in ["xyz", "ZYX", "zxz"]:
        assert rot_dist(rj.from_euler(seq, rj.as_euler(q, seq)), q64) < 4e-6
    # against scipy on the same float32 inputs
    np.testing.assert_allclose(rj.as_matrix(q), _scipy(q64).as_matrix(), atol=4e-7)
    np.testing.assert_allclose(rj.as_rotvec(q), _scipy(q64).as_rotvec(), atol=2e-6)


# ------------------------------------------------------------------ property tests


@given(rotations)
def test_property_round_trips(q):
    with jax.enable_x64(True):
        qj = jnp.asarray(q)
        assert quat_err(rj.exp(rj.log(qj)), q) < 1e-14
        assert quat_err(rj.from_matrix(rj.as_matrix(qj)), q) < 1e-14
        assert quat_err(rj.from_6d(rj.as_6d(qj)), q) < 1e-14
        np.testing.assert_allclose(rj.log(qj), _scipy(q).as_rotvec(), atol=1e-12)
        np.testing.assert_allclose(rj.as_matrix(qj), _scipy(q).as_matrix(), atol=1e-12)


@given(rotations, st.sampled_from(ALL_SEQS))
def test_property_euler_round_trip(q, seq):
    with jax.enable_x64(True):
        e = rj.as_euler(jnp.asarray(q), seq)
        assert rot_dist(rj.from_euler(seq, e), q) < 1e-9
        e = np.asarray(e)
        assert np.all(np.abs(e) <= np.pi + 1e-12)


@given(st.tuples(*[st.floats(-1, 1)] * 3), st.one_of(st.just(0.0), st.floats(-12, 0.49)))
def test_property_log_inverts_exp(axis, u):
    with jax.enable_x64(True):
        a = np.asarray(axis)
        if np.linalg.norm(a) < 1e-3:
            a = np.array([0.0, 0.0, 1.0])
        r = unit(a) * (0.0 if u == 0.0 else 10.0**u)  # |r| < π
        np.testing.assert_allclose(rj.log(rj.exp(jnp.asarray(r))), r, atol=1e-14)


# ----------------------------------------------------- modified Rodrigues parameters


def _mrp_inputs() -> np.ndarray:
    """MRPs inside, on and outside the unit ball (shadows), up to 1e20."""
    rng = np.random.default_rng(12)
    scale = np.array([1e-9, 0.1, 1.0, 10.0, 1e6, 1e20]).repeat(20)[:, None]
    return np.concatenate([rng.normal(size=(120, 3)) * scale, np.eye(3), np.zeros((1, 3))])


def test_mrp_matches_scipy(dtype):
    q = jnp.asarray(Q, dtype)
    p = rj.as_mrp(q)
    assert p.dtype == dtype and p.shape == (len(Q), 3)
    np.testing.assert_allclose(p, _scipy(Q).as_mrp(), atol=4 * TOL[_name(dtype)])
    assert float(jnp.max(jnp.linalg.norm(p, axis=-1))) <= 1 + 4 * TOL[_name(dtype)]
    m = _mrp_inputs()
    got = rj.from_mrp(jnp.asarray(m, dtype))
    assert got.dtype == dtype and bool(jnp.all(jnp.isfinite(got)))
    want = from_xyzw(Rotation.from_mrp(m).as_quat(canonical=False))  # scipy's signs too
    np.testing.assert_allclose(got, want, atol=4 * TOL[_name(dtype)])
    # round trip, and the rotation of a shadow MRP is the same
    assert rot_dist(rj.from_mrp(p), Q) < 8 * TOL[_name(dtype)]
    mj = jnp.asarray(m[20:100], dtype)  # |p| from 0.1 to 10
    shadow = -mj / jnp.sum(mj * mj, -1, keepdims=True)
    assert rot_dist(rj.from_mrp(shadow), rj.from_mrp(mj)) < 8 * TOL[_name(dtype)]


def test_mrp_half_turns_scale_and_zero(x64):
    # at w = 0 exactly, q as given (scipy's rule): q and −q give p and −p, |p| = 1
    half = jnp.asarray([[0.0, 1.0, 0.0, 0.0], [0.0, -0.6, 0.0, 0.8]])
    np.testing.assert_array_equal(rj.as_mrp(half), [[1.0, 0, 0], [-0.6, 0, 0.8]])
    np.testing.assert_array_equal(rj.as_mrp(-half), -rj.as_mrp(half))
    np.testing.assert_allclose(rj.as_mrp(half), _scipy(half).as_mrp(), atol=1e-15)
    q = jnp.asarray(Q)
    np.testing.assert_allclose(rj.as_mrp(3.0 * q), rj.as_mrp(q), atol=1e-15)
    np.testing.assert_array_equal(rj.as_mrp(jnp.zeros(4)), 0.0)


@given(rotations)
def test_property_mrp_is_tan_quarter_angle(q):
    with jax.enable_x64(True):
        qj = jnp.asarray(q)
        p = rj.as_mrp(qj)
        theta = float(rj.angle(qj))
        assert abs(float(jnp.linalg.norm(p)) - np.tan(theta / 4)) < 1e-15
        assert float(rj.distance(rj.from_mrp(p), qj)) < 1e-12


def test_mrp_bad_input():
    with pytest.raises(ValueError, match="p: expected shape"):
        rj.from_mrp(jnp.zeros((2, 4)))
    with pytest.raises(TypeError, match="p"):
        rj.from_mrp("mrp")
    with pytest.raises(ValueError, match="q: expected shape"):
        rj.as_mrp(jnp.zeros((2, 3)))


# ---------------------------------------------------------------------------- 9D


def _projection(m: np.ndarray) -> np.ndarray:
    """The special orthogonal projection by numpy's SVD (float64)."""
    u, _, vt = np.linalg.svd(m)
    u[..., :, 2] *= np.linalg.det(u @ vt)[..., None]
    return u @ vt


def _nine_d_inputs() -> np.ndarray:
    rng = np.random.default_rng(13)
    r = np.asarray(rj.as_matrix(jnp.asarray(quats(seed=14, n=20))))
    return np.concatenate([
        rng.normal(size=(100, 3, 3)),  # both signs of det
        r * rng.uniform(0.1, 10, size=(len(r), 1, 1)),  # multiples of rotations, det > 0
        r + 1e-3 * rng.normal(size=r.shape),  # near rotations
        np.eye(3)[None] * np.array([1.0, 1e3, 1e-3])[:, None, None],
    ])


def test_from_9d_is_the_svd_projection(dtype):
    m = _nine_d_inputs()
    q = rj.from_9d(jnp.asarray(m, dtype))
    assert q.dtype == dtype and q.shape == (len(m), 4)
    tol = 1e-12 if dtype == jnp.float64 else 5e-5
    np.testing.assert_allclose(rj.as_matrix(q), _projection(m), atol=tol)
    # as_9d is the matrix, and the round trip keeps the rotation
    qs = jnp.asarray(Q, dtype)
    np.testing.assert_array_equal(rj.as_9d(qs), rj.as_matrix(qs))
    assert rot_dist(rj.from_9d(rj.as_9d(qs)), Q) < 8 * TOL[_name(dtype)]


@jax.jit
def _nine_d_derivatives(m):
    c = jnp.arange(1.0, 10.0, dtype=m.dtype).reshape(3, 3)

    def f(a):
        return jnp.sum(rj.as_9d(rj.from_9d(a)) * c)

    return (jax.vmap(jax.grad(f))(m), jax.vmap(jax.hessian(f))(m),
            jax.vmap(jax.jacfwd(rj.from_9d))(m), jax.vmap(jax.jacrev(rj.from_9d))(m))


def test_from_9d_derivatives_at_degenerate_inputs(dtype, debug_nans):
    """Coinciding singular values (I, 2I, rotations), vanishing ones (0, rank 1 and 2),
    σ₂ = σ₃ with det < 0: every derivative finite; zero where the projection is not
    unique (the zero matrix, rank 1)."""
    r = np.asarray(rj.as_matrix(jnp.asarray(quats(seed=15, n=2)[:6])))
    m = jnp.asarray(np.concatenate([
        np.stack([np.eye(3), 2 * np.eye(3), np.zeros((3, 3)), np.diag([1.0, 0, 0]),
                  np.diag([1.0, 1, 0]), np.diag([2.0, 1, -1]), np.diag([3.0, 1, 1e-9])]),
        r]), dtype)
    grad, hess, jf, jr = _nine_d_derivatives(m)
    for d in (grad, hess, jf, jr):
        assert bool(jnp.all(jnp.isfinite(d)))
    np.testing.assert_allclose(jf, jr, atol=1e-5 if dtype == jnp.float32 else 1e-12)
    np.testing.assert_array_equal(grad[2:4], 0.0)


def test_from_9d_derivatives_match_finite_differences(x64):
    rng = np.random.default_rng(16)
    m = jnp.asarray(np.concatenate([rng.normal(size=(6, 3, 3)), np.eye(3)[None]]))
    grad, hess, _, _ = _nine_d_derivatives(m)
    c = jnp.arange(1.0, 10.0).reshape(3, 3)

    def f(a):
        return jnp.sum(rj.as_9d(rj.from_9d(a)) * c, axis=(-1, -2))

    v = jnp.asarray(rng.normal(size=m.shape))
    h = 1e-6
    fd = (f(m + h * v) - f(m - h * v)) / (2 * h)
    np.testing.assert_allclose(jnp.sum(grad * v, axis=(-1, -2)), fd, rtol=1e-6, atol=1e-8)
    g = jax.vmap(jax.grad(lambda a: jnp.sum(rj.as_9d(rj.from_9d(a)) * c)))
    fd2 = (g(m + h * v) - g(m - h * v)) / (2 * h)
    np.testing.assert_allclose(jnp.einsum("nijkl,nkl->nij", hess, v), fd2, atol=1e-6)


def test_from_9d_bad_input():
    with pytest.raises(ValueError, match="m"):
        rj.from_9d(jnp.zeros((2, 3, 4)))
    with pytest.raises(TypeError, match="m"):
        rj.from_9d("matrix")


# --------------------------------------------------------------------------- 10D


def _ten_d_inputs() -> np.ndarray:
    rng = np.random.default_rng(17)
    q = quats(seed=18, n=10)
    near = np.asarray(rj.as_10d(jnp.asarray(q))) + 1e-3 * rng.normal(size=(len(q), 10))
    return np.concatenate([rng.normal(size=(100, 10)), near])


def test_from_10d_is_the_smallest_eigenvector(dtype):
    a = _ten_d_inputs()
    q = rj.from_10d(jnp.asarray(a, dtype))
    assert q.dtype == dtype and q.shape == (len(a), 4)
    m = np.asarray(rj.conversions._symmetric4(jnp.asarray(a)))
    np.testing.assert_array_equal(m, np.swapaxes(m, -1, -2))
    _, v = np.linalg.eigh(m)
    tol = 1e-12 if dtype == jnp.float64 else 1e-4
    np.testing.assert_allclose(np.abs(np.sum(np.asarray(q, float) * v[..., :, 0], -1)), 1.0,
                               atol=tol)
    assert bool(jnp.all(q[..., 0] >= 0))
    qs = jnp.asarray(Q, dtype)
    assert rot_dist(rj.from_10d(rj.as_10d(qs)), Q) < 16 * TOL[_name(dtype)]


@jax.jit
def _ten_d_derivatives(a):
    c = jnp.arange(1.0, 5.0, dtype=a.dtype)

    def f(x):
        return jnp.sum(rj.from_10d(x) * c)

    return (jax.vmap(jax.grad(f))(a), jax.vmap(jax.hessian(f))(a),
            jax.vmap(jax.jacfwd(rj.from_10d))(a), jax.vmap(jax.jacrev(rj.from_10d))(a))


def test_from_10d_derivatives_at_degenerate_inputs(dtype, debug_nans):
    """A = 0 and A = I (every eigenvalue repeated), as_10d of the identity, of a half turn
    (w = 0) and of rotations near π, and random inputs: every derivative finite; zero
    where the smallest eigenvalue is repeated."""
    specials = jnp.asarray(quats(seed=19, n=2)[-13:])
    a = jnp.concatenate([
        jnp.zeros((1, 10)), jnp.asarray([[1.0, 0, 0, 0, 1, 0, 0, 1, 0, 1]]),
        rj.as_10d(specials), jnp.asarray(np.random.default_rng(20).normal(size=(4, 10)))
    ]).astype(dtype)
    grad, hess, jf, jr = _ten_d_derivatives(a)
    for d in (grad, hess, jf, jr):
        assert bool(jnp.all(jnp.isfinite(d)))
    np.testing.assert_allclose(jf, jr, atol=1e-5 if dtype == jnp.float32 else 1e-12)
    np.testing.assert_array_equal(grad[:2], 0.0)


def test_from_10d_derivatives_match_finite_differences(x64):
    rng = np.random.default_rng(21)
    a = jnp.asarray(rng.normal(size=(12, 10)))
    a = a[np.abs(np.asarray(rj.from_10d(a))[:, 0]) > 0.1]  # away from the w = 0 sign switch
    grad, hess, _, _ = _ten_d_derivatives(a)
    c = jnp.arange(1.0, 5.0)
    f = lambda x: jnp.sum(rj.from_10d(x) * c, -1)  # noqa: E731
    v = jnp.asarray(rng.normal(size=a.shape))
    h = 1e-6
    np.testing.assert_allclose(jnp.sum(grad * v, -1), (f(a + h * v) - f(a - h * v)) / (2 * h),
                               rtol=1e-6, atol=1e-8)
    g = jax.vmap(jax.grad(lambda x: jnp.sum(rj.from_10d(x) * c)))
    np.testing.assert_allclose(jnp.einsum("nij,nj->ni", hess, v),
                               (g(a + h * v) - g(a - h * v)) / (2 * h), atol=1e-6)


def test_from_10d_bad_input():
    with pytest.raises(ValueError, match="a: expected shape"):
        rj.from_10d(jnp.zeros((2, 9)))
    with pytest.raises(TypeError, match="a"):
        rj.from_10d("ten")


def test_degrees_flags_match_scipy(dtype):
    """``degrees=True`` on the Euler and rotation-vector conversions, as scipy's flag."""
    q = jnp.asarray(Q[:200], dtype)
    r = _scipy(Q[:200])
    tol = 180 / np.pi * 8 * TOL[_name(dtype)]
    for seq in ("xyz", "ZXZ"):
        deg = rj.as_euler(q, seq, degrees=True)
        assert deg.dtype == dtype
        # compare as rotations (angles wrap at ±180°), and the values where scipy's agree
        back = rj.from_euler(seq, deg, degrees=True)
        assert rot_dist(back, Q[:200]) < 16 * TOL[_name(dtype)]
        np.testing.assert_allclose(rj.as_euler(q, seq) * (180 / np.pi), deg, rtol=1e-6)
        angles = np.random.default_rng(3).uniform(-170, 170, size=(50, 3))
        want = from_xyzw(Rotation.from_euler(seq, angles, degrees=True).as_quat())
        assert quat_err(rj.from_euler(seq, jnp.asarray(angles, dtype), degrees=True),
                        want) < 8 * TOL[_name(dtype)]
    rv = rj.as_rotvec(q, degrees=True)
    assert rv.dtype == dtype
    np.testing.assert_allclose(rv, r.as_rotvec(degrees=True), atol=tol)
    assert rot_dist(rj.from_rotvec(rv, degrees=True), Q[:200]) < 8 * TOL[_name(dtype)]


# -------------------------------------------------------------------------- Davenport


def _davenport_axes(seed: int) -> np.ndarray:
    """Three random axes, the second orthogonal to the other two (scipy's condition)."""
    rng = np.random.default_rng(seed)
    n1 = unit(rng.normal(size=3))
    n2 = rng.normal(size=3)
    n2 = unit(n2 - (n2 @ n1) * n1)
    n3 = rng.normal(size=3)
    n3 = unit(n3 - (n3 @ n2) * n2)
    return np.stack([n1, n2, n3])


_E = np.eye(3)
DAVENPORT_AXES = [_davenport_axes(s) for s in range(4)] + [
    _E, _E[[0, 2, 1]], _E[[2, 0, 2]], np.stack([_E[0], _E[1], -_E[0]])]


@pytest.mark.parametrize("order", ["extrinsic", "intrinsic"])
def test_davenport_matches_scipy(x64, order):
    """Random axes (both signs of λ, the angle from the first axis to the third), the
    coordinate axes (Euler angles), a proper sequence and n₃ = −n₁: angles within 1e-12 of
    scipy away from gimbal lock, the rotation round-trips everywhere (the shells and gimbal
    lock included), and from_davenport is scipy's. For n₃ = −n₁ scipy's extrinsic range
    differs (the docstring): compared as rotations there."""
    q = jnp.asarray(Q)
    rs = _scipy(Q)
    for k, ax in enumerate(DAVENPORT_AXES):
        want = rs.as_davenport(ax, order, suppress_warnings=True)
        got = np.asarray(rj.as_davenport(q, ax, order))
        # gimbal lock: the middle angle at either end of its interval of length π, where
        # |sin(θ₂ ± λ)| = 0 (scipy locks within 1e-7, rotjax within 16 eps)
        lam = abs(np.arctan2(np.cross(ax[0], ax[2]) @ ax[1], ax[0] @ ax[2]))
        ends = np.minimum(np.abs(np.sin(want[:, 1] + lam)), np.abs(np.sin(want[:, 1] - lam)))
        regular = ends > 1e-6
        assert regular.sum() > len(Q) // 2
        err = np.abs(got - want)
        err = np.minimum(err, 2 * np.pi - err)
        if not (order == "extrinsic" and k == len(DAVENPORT_AXES) - 1):
            assert np.max(err[regular]) < 1e-12, (k, order)
        assert rot_dist(rj.from_davenport(ax, order, jnp.asarray(got)), Q) < 1e-9
        angles = np.random.default_rng(k).uniform(-np.pi, np.pi, size=(32, 3))
        want_q = from_xyzw(Rotation.from_davenport(ax, order, angles).as_quat())
        assert quat_err(rj.from_davenport(ax, order, jnp.asarray(angles)), want_q) < 1e-12
    # coordinate axes are Euler angles
    seq = "xyz" if order == "extrinsic" else "XYZ"
    diff = np.asarray(rj.as_davenport(q, _E, order) - rj.as_euler(q, seq))
    assert np.max(np.abs(np.remainder(diff + np.pi, 2 * np.pi) - np.pi)) < 1e-12  # ±π alike


def test_davenport_one_and_two_axes_degrees_and_dtypes(dtype):
    ax = DAVENPORT_AXES[0]
    a = np.random.default_rng(5).uniform(-3, 3, size=(16, 3))
    for k in (1, 2):
        want = from_xyzw(Rotation.from_davenport(ax[:k], "intrinsic", a[:, :k]).as_quat())
        got = rj.from_davenport(ax[:k], "intrinsic", jnp.asarray(a[:, :k], dtype))
        assert got.dtype == dtype and quat_err(got, want) < 8 * TOL[_name(dtype)]
    got = rj.from_davenport(ax[0], "extrinsic", jnp.asarray(a[:, :1], dtype))  # (3,) axis
    want = from_xyzw(Rotation.from_rotvec(a[:, :1] * ax[0]).as_quat())
    assert quat_err(got, want) < 8 * TOL[_name(dtype)]
    q = jnp.asarray(Q[:64], dtype)
    deg = rj.as_davenport(q, ax, "extrinsic", degrees=True)
    assert deg.dtype == dtype
    np.testing.assert_allclose(deg, rj.as_davenport(q, ax, "extrinsic") * (180 / np.pi),
                               rtol=1e-6)
    back = rj.from_davenport(ax, "extrinsic", deg, degrees=True)
    assert rot_dist(back, Q[:64]) < 16 * TOL[_name(dtype)]
    # scaled axes are normalized
    assert rot_dist(rj.from_davenport(3 * ax, "extrinsic", deg, degrees=True), Q[:64]) < (
        16 * TOL[_name(dtype)])


def test_davenport_bad_input():
    ax = DAVENPORT_AXES[0]
    q = jnp.asarray(Q[:4])
    with pytest.raises(ValueError, match="^axes: expected the second axis orthogonal"):
        rj.as_davenport(q, np.ones((3, 3)), "extrinsic")
    with pytest.raises(ValueError, match=r"^axes: expected shape \(3, 3\)"):
        rj.as_davenport(q, ax[:2], "extrinsic")
    with pytest.raises(ValueError, match=r"^axes: expected shape \(1 or 2 or 3, 3\)"):
        rj.from_davenport(np.ones((4, 3)), "extrinsic", np.zeros((2, 4)))
    with pytest.raises(ValueError, match="^axes: expected finite, non-zero axes"):
        rj.from_davenport(np.zeros(3), "extrinsic", np.zeros((2, 1)))
    with pytest.raises(ValueError, match="^order: expected 'extrinsic' or 'intrinsic'"):
        rj.as_davenport(q, ax, "e")
    with pytest.raises(ValueError, match="^angles: expected shape"):
        rj.from_davenport(ax, "extrinsic", np.zeros((2, 2)))
    with pytest.raises(TypeError, match="the arguments may be swapped"):
        rj.from_davenport(ax, "extrinsic", "xyz")
    with pytest.raises(TypeError, match="^axes: expected concrete axes"):
        jax.jit(lambda a: rj.as_davenport(q, a, "extrinsic"))(jnp.asarray(ax))


@given(rotations, st.integers(0, len(DAVENPORT_AXES) - 1),
       st.sampled_from(["extrinsic", "intrinsic"]))
def test_property_davenport_round_trip(q, k, order):
    """Over the shells near 0 and π (the ``rotations`` strategy): the angles reproduce
    the rotation, the first and third lie in [−π, π] and the second in an interval of
    length π."""
    ax = DAVENPORT_AXES[k]
    with jax.enable_x64(True):
        a = rj.as_davenport(jnp.asarray(q), ax, order)
        assert rot_dist(rj.from_davenport(ax, order, a), q) < 1e-9
        a = np.asarray(a)
        assert abs(a[0]) <= np.pi + 1e-12 and abs(a[2]) <= np.pi + 1e-12
        lam = abs(np.arctan2(np.cross(ax[0], ax[2]) @ ax[1], ax[0] @ ax[2]))
        assert -lam - 1e-12 <= a[1] <= np.pi - lam + 1e-12 or (
            lam - np.pi - 1e-12 <= a[1] <= lam + 1e-12)
