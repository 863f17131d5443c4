"""Two-key interpolants: slerp against scipy and a float64 reference, the exact retiming,
onlerp's error, exp-map lerps, neighborhoods, gradients at equal and opposite keys."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _cases import from_xyzw, quat_err, quat_from_axis_angle, to_xyzw, unit
from scipy.spatial.transform import Rotation, Slerp

import rotjax as rj
from rotjax import _fits
from rotjax.interpolate import (
    expmap_lerp,
    log_lerp,
    mrp_lerp,
    nlerp,
    nlerp_retime,
    onlerp,
    slerp,
)

RNG = np.random.default_rng(42)


def _pairs(n: int, phi_max: float, seed: int = 0):
    """Unit quaternion pairs with 4D angles spread over [0, phi_max] (log-spaced near 0
    and near phi_max too), and t in [0, 1]."""
    rng = np.random.default_rng(seed)
    q0 = unit(rng.normal(size=(n, 4)))
    perp = unit(rng.normal(size=(n, 4)))
    perp = unit(perp - np.sum(perp * q0, -1, keepdims=True) * q0)
    k = n // 4
    phi = np.concatenate(
        [
            rng.uniform(0, phi_max, n - 2 * k),
            10.0 ** rng.uniform(-8, 0, k),
            phi_max - 10.0 ** rng.uniform(-8, -0.5, k),
        ]
    )
    phi[:3] = [0.0, phi_max, phi_max / 2]
    q1 = np.cos(phi)[:, None] * q0 + np.sin(phi)[:, None] * perp
    t = rng.uniform(0, 1, n)
    t[:6] = [0.0, 1.0, 0.5, 0.0, 1.0, 0.5]
    return q0, q1, t


def _reference(q0, q1, t, shortest=True):
    """float64 slerp of the given (not renormalized) keys: φ = 2·atan2(|q1 − q0|,
    |q1 + q0|), sin((1 − t)φ)/sin φ · q0 + sin(tφ)/sin φ · q1, then normalized (near
    φ = π the keys' rounding to float32 moves the norm of that combination by up to
    3e-5, so only its direction is a meaningful reference)."""
    q0, q1, t = (np.asarray(a, float) for a in (q0, q1, t))
    if shortest:
        q1 = q1 * np.where(np.sum(q0 * q1, -1) < 0, -1.0, 1.0)[:, None]
    phi = 2 * np.arctan2(np.linalg.norm(q1 - q0, axis=-1), np.linalg.norm(q1 + q0, axis=-1))
    sp = np.sin(phi)
    small = sp < 1e-12
    a = np.where(small, 1 - t, np.sin((1 - t) * phi) / np.where(small, 1, sp))
    b = np.where(small, t, np.sin(t * phi) / np.where(small, 1, sp))
    out = a[:, None] * q0 + b[:, None] * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


_slerp = jax.jit(slerp, static_argnums=3)
_retime = jax.jit(nlerp_retime, static_argnums=3)
_nlerp = jax.jit(nlerp, static_argnums=3)
_onlerp = jax.jit(onlerp, static_argnums=3)


def _row_err(got, want):
    """Per row, the largest component error after matching the quaternion sign."""
    got = np.asarray(got, float)
    s = np.where(np.sum(got * want, -1, keepdims=True) < 0, -1.0, 1.0)
    return np.max(np.abs(got * s - want), axis=-1)


def _max_component_err(got, want):
    return float(np.max(_row_err(got, want)))


def test_slerp_matches_scipy(x64):
    q0, q1, t = _pairs(400, np.pi, seed=1)  # any pair: scipy takes the shortest path
    r0, r1 = Rotation.from_quat(to_xyzw(q0)), Rotation.from_quat(to_xyzw(q1))
    step = Rotation.from_rotvec(t[:, None] * (r0.inv() * r1).as_rotvec())
    want = from_xyzw((r0 * step).as_quat())
    got = slerp(jnp.asarray(q0), jnp.asarray(q1), jnp.asarray(t))
    assert quat_err(got, want) < 1e-12
    for i in range(4):  # scipy's Slerp class, several t per pair
        ts = np.linspace(0, 1, 9)
        sl = Slerp([0.0, 1.0], Rotation.from_quat(to_xyzw(np.stack([q0[i], q1[i]]))))
        got = slerp(jnp.asarray(q0[i]), jnp.asarray(q1[i]), jnp.asarray(ts))
        assert got.shape == (9, 4)
        assert quat_err(got, from_xyzw(sl(ts).as_quat())) < 1e-12


@pytest.mark.parametrize("shortest, phi_max", [(True, np.pi), (False, np.pi - 1e-3)])
def test_slerp_float32_within_1e6_of_float64(shortest, phi_max):
    q0, q1, t = _pairs(50_000, phi_max, seed=2)
    a = [jnp.asarray(x, jnp.float32) for x in (q0, q1, t)]
    got = _slerp(*a, shortest)
    assert got.dtype == jnp.float32
    q0c, q1c, tc = (np.asarray(x, float) for x in a)
    want = _reference(q0c, q1c, tc, shortest=shortest)
    # Keys a half turn apart (q0·q1 ≈ 0) have two shortest paths; which one a rounding of
    # the dot product picks is arbitrary, so those pairs are compared with either.
    tie = np.abs(np.sum(q0c * q1c, -1)) < 1e-6 if shortest else np.zeros(len(tc), bool)
    assert _max_component_err(got[~tie], want[~tie]) < 1e-6
    if tie.any():
        g = np.asarray(got[tie], float)
        errs = [_row_err(g, _reference(q0c[tie], s * q1c[tie], tc[tie], False)) for s in (1, -1)]
        assert np.max(np.minimum(*errs)) < 1e-6


@pytest.mark.parametrize("shortest", [True, False])
def test_slerp_float64(x64, shortest):
    q0, q1, t = _pairs(20_000, np.pi - 1e-3, seed=3)
    got = _slerp(jnp.asarray(q0), jnp.asarray(q1), jnp.asarray(t), shortest)
    assert _max_component_err(got, _reference(q0, q1, t, shortest)) < 1e-12


def test_slerp_is_constant_speed_geodesic(x64):
    q0, q1, _ = _pairs(50, np.pi / 2, seed=4)
    ts = np.linspace(0, 1, 11)
    pts = slerp(jnp.asarray(q0)[:, None], jnp.asarray(q1)[:, None], jnp.asarray(ts))
    total = np.asarray(rj.distance(jnp.asarray(q0), jnp.asarray(q1)))
    for i, ti in enumerate(ts):
        np.testing.assert_allclose(rj.distance(jnp.asarray(q0), pts[:, i]), ti * total, atol=1e-12)


@pytest.mark.parametrize("shortest", [True, False])
@pytest.mark.parametrize("t", [-1.0, -0.5, 1.5, 2.0])
def test_slerp_extrapolates_along_the_circle(x64, shortest, t):
    q0, q1, _ = _pairs(500, np.pi / 2 if shortest else np.pi - 0.1, seed=5)
    # Keys at least 1e-3 apart: the reference's circle (q1 − d q0, normalized) is
    # ill-conditioned for nearly equal keys.
    keep = np.sum(q0 * q1, -1) < np.cos(1e-3)
    q0, q1 = q0[keep], q1[keep]
    d = np.sum(q0 * q1, -1)
    phi = np.arccos(np.clip(d, -1, 1))
    perp = unit(q1 - d[:, None] * q0)
    want = np.cos(t * phi)[:, None] * q0 + np.sin(t * phi)[:, None] * perp
    got = slerp(jnp.asarray(q0), jnp.asarray(q1), jnp.full(len(q0), t), shortest)
    assert float(jnp.max(rj.distance(got, jnp.asarray(want)))) < 1e-12


def test_slerp_endpoints_and_flip(dtype):
    q0 = rj.random(jax.random.key(0), (64,), dtype)
    q1 = rj.random(jax.random.key(1), (64,), dtype)
    tol = 1e-6 if dtype == jnp.float32 else 4e-14
    assert quat_err(slerp(q0, q1, 0.0), np.asarray(q0)) < tol
    assert quat_err(slerp(q0, q1, 1.0), np.asarray(q1)) < tol
    np.testing.assert_allclose(slerp(q0, q1, 0.0, shortest=False), q0, atol=tol)
    np.testing.assert_allclose(slerp(q0, q1, 1.0, shortest=False), q1, atol=tol)
    # shortest: the rotation at t = 1 is q1's, the path the short one
    mid = slerp(q0, q1, 0.5)
    assert np.all(np.asarray(rj.distance(q0, mid)) <= np.pi / 2 + 1e-6)


def test_equal_and_opposite_keys(dtype):
    q = rj.random(jax.random.key(3), (8,), dtype)
    t = jnp.linspace(0, 1, 8, dtype=dtype)
    for fn in (slerp, nlerp, onlerp):
        np.testing.assert_allclose(fn(q, q, t), q, atol=1e-6)
        np.testing.assert_allclose(jnp.abs(fn(q, -q, t)), jnp.abs(q), atol=1e-6)
    np.testing.assert_allclose(nlerp_retime(q, q, t), t, atol=1e-6)


def _grad_cases(dtype):
    q0 = unit(np.array([0.3, -0.2, 0.9, 0.1]))
    half_turn = np.array([-q0[1], q0[0], -q0[3], q0[2]])  # q0·q1 = 0: rotations π apart
    near = unit(q0 + 1e-4 * np.array([0.1, 0.7, -0.2, 0.3]))
    pairs = [(q0, q0), (q0, -q0), (q0, half_turn), (q0, near), (q0, -near)]
    return [(jnp.asarray(a, dtype), jnp.asarray(b, dtype)) for a, b in pairs]


@pytest.mark.parametrize(
    "name", ["slerp", "slerp_long", "nlerp", "onlerp", "retime", "log_lerp", "mrp_lerp"]
)
def test_gradients_finite_at_equal_and_opposite_keys(name, dtype, debug_nans):
    fn = {
        "slerp": lambda a, b, t: slerp(a, b, t),
        "slerp_long": lambda a, b, t: slerp(a, b, t, shortest=False),
        "nlerp": lambda a, b, t: nlerp(a, b, t),
        "onlerp": lambda a, b, t: onlerp(a, b, t),
        "retime": lambda a, b, t: nlerp_retime(a, b, t)[..., None],
        "log_lerp": lambda a, b, t: log_lerp(a, b, t),
        "mrp_lerp": lambda a, b, t: mrp_lerp(a, b, t),
    }[name]
    c = jnp.asarray([0.3, -0.5, 0.7, 0.2], dtype)

    @jax.jit
    def derivs(a, b, t):
        g = jax.grad(lambda a, b, t: jnp.sum(fn(a, b, t) * c), argnums=(0, 1, 2))(a, b, t)
        j = jax.jacfwd(fn, argnums=(0, 1, 2))(a, b, t)
        return g, j

    for a, b in _grad_cases(dtype):
        for t in (0.0, 0.3, 0.5, 1.0):
            out = derivs(a, b, jnp.asarray(t, dtype))
            for leaf in jax.tree_util.tree_leaves(out):
                assert np.all(np.isfinite(np.asarray(leaf))), (name, a, b, t)


def test_slerp_gradient_matches_finite_differences(x64):
    q0, q1, t = _pairs(6, np.pi / 2, seed=6)
    q0, q1, t = q0[3:], q1[3:], t[3:]

    def f(x):
        return slerp(x[:4], x[4:8], x[8]).ravel()

    for i in range(len(t)):
        x = jnp.asarray(np.concatenate([q0[i], q1[i], [t[i]]]))
        jac = jax.jacfwd(f)(x)
        h = 1e-6
        fd = jnp.stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in jnp.eye(9)], -1)
        np.testing.assert_allclose(jac, fd, atol=1e-7)


@pytest.mark.parametrize("shortest", [True, False])
def test_retime_makes_nlerp_slerp(dtype, shortest):
    q0, q1, t = _pairs(5000, np.pi / 2 if shortest else np.pi - 0.05, seed=7)
    t[-31:] = np.linspace(-1, 2, 31)  # extrapolation too
    a = [jnp.asarray(x, dtype) for x in (q0, q1, t)]
    tr = _retime(*a, shortest)
    got = _nlerp(a[0], a[1], tr, shortest)
    # float32 with shortest=False: near the antipode the retiming is ill-conditioned (the
    # long circle's midpoint is a 0/0), 3.7e-6 measured at 4D angles up to π − 0.05.
    tol = {(True, 4): 1.5e-6, (False, 4): 5e-6}.get((shortest, a[0].dtype.itemsize), 1e-12)
    assert _max_component_err(got, np.asarray(_slerp(*a, shortest), float)) < tol
    np.testing.assert_allclose(_retime(a[0], a[1], jnp.zeros_like(a[2]), shortest), 0.0, atol=tol)
    np.testing.assert_allclose(_retime(a[0], a[1], jnp.ones_like(a[2]), shortest), 1.0, atol=tol)


def test_retime_closed_form(x64):
    q0, q1, t = _pairs(2000, np.pi / 2, seed=8)
    d = np.abs(np.sum(q0 * q1, -1))
    np.testing.assert_allclose(
        nlerp_retime(jnp.asarray(q0), jnp.asarray(q1), jnp.asarray(t)),
        _fits.exact_retime(t, d),
        atol=1e-12,
    )


def _angle_errors(fn, shortest, phis, ts):
    q0 = unit(RNG.normal(size=(1, 4)))
    perp = unit(RNG.normal(size=(1, 4)))
    perp = unit(perp - np.sum(perp * q0, -1, keepdims=True) * q0)
    q1 = np.cos(phis)[:, None] * q0 + np.sin(phis)[:, None] * perp
    P, T = np.meshgrid(np.arange(len(phis)), ts, indexing="ij")
    a = jnp.asarray(q0.repeat(P.size, 0))
    b = jnp.asarray(q1[P.ravel()])
    tt = jnp.asarray(T.ravel())
    err = rj.distance(fn(a, b, tt, shortest), _slerp(a, b, tt, shortest))
    return np.asarray(err).reshape(P.shape)


def test_onlerp_error_bounds(x64):
    """Full range (4D angles to π/2 with shortest): below 1e-3 rad; keys up to 90° apart
    (4D angle π/4): below 2e-4 rad. Plain nlerp: 0.142 rad (Kapoulkine 2015)."""
    phis = np.linspace(0, np.pi / 2, 181)
    ts = np.linspace(0, 1, 201)
    err = _angle_errors(_onlerp, True, phis, ts)
    assert err.max() < 1e-3
    assert err[phis <= np.pi / 4].max() < 2e-4
    assert 5e-4 < err.max() < 5.2e-4  # the documented figure, 5.1e-4
    plain = _angle_errors(_nlerp, True, phis, ts)
    assert abs(plain.max() - 0.142) < 1e-3
    # shortest=False: documented growth with the 4D angle
    long = _angle_errors(_onlerp, False, np.array([2 * np.pi / 3]), ts)
    assert 1e-2 < long.max() < 3e-2


def test_expmap_lerp(dtype):
    axis = unit(np.array([0.2, -0.4, 0.9]))
    r0, r1 = jnp.asarray(0.3 * axis, dtype), jnp.asarray(2.5 * axis, dtype)
    t = jnp.linspace(0, 1, 5, dtype=dtype)
    got = expmap_lerp(r0, r1, t)
    assert got.shape == (5, 4) and got.dtype == dtype
    # a common axis: the geodesic at constant speed, same as slerp
    want = slerp(rj.exp(r0), rj.exp(r1), t)
    assert quat_err(got, np.asarray(want)) < (1e-6 if dtype == jnp.float32 else 1e-13)
    rr = jnp.asarray(RNG.normal(size=(7, 3)), dtype)
    np.testing.assert_allclose(expmap_lerp(rr, rr[::-1], 0.0), rj.exp(rr), atol=1e-6)


def test_log_lerp_neighborhoods(x64):
    n = unit(np.array([0.6, 0.0, 0.8]))
    q0 = rj.exp(jnp.asarray(3.0 * n))
    q1 = rj.exp(jnp.asarray(-3.0 * n))  # 2π − 6 ≈ 0.28 rad from q0, through θ = π
    t = jnp.linspace(0, 1, 9)
    short = log_lerp(q0, q1, t, "shortest")
    assert quat_err(short, np.asarray(slerp(q0, q1, t))) < 1e-12
    none = log_lerp(q0, q1, t, "none")
    np.testing.assert_allclose(none, expmap_lerp(rj.log(q0), rj.log(q1), t), atol=1e-15)
    assert float(rj.distance(none[4], short[4])) > 2.0  # "none" goes the long way round
    alexa = log_lerp(q0, q1, t, "alexa")
    assert alexa.shape == (9, 4)
    assert np.all(np.isfinite(alexa))


def _mrp_lerp_scipy(q0, q1, t):
    """The shadow-set rule by brute force on scipy's MRPs: of ``q1``'s MRP and its shadow,
    the one nearer ``q0``'s; the straight line; scipy's ``from_mrp``."""
    p0 = Rotation.from_quat(to_xyzw(q0)).as_mrp()
    a = Rotation.from_quat(to_xyzw(q1)).as_mrp()
    aa = np.sum(a * a, -1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        shadow = -a / aa
    near = np.linalg.norm(shadow - p0, axis=-1) < np.linalg.norm(a - p0, axis=-1)
    p1 = np.where(near[:, None] & (aa > 0), shadow, a)
    p = (1 - t)[:, None] * p0 + t[:, None] * p1
    return from_xyzw(Rotation.from_mrp(p).as_quat())


def test_mrp_lerp_matches_scipy_and_its_neighborhood_rule(dtype):
    """Against the brute-force rule on scipy's MRPs, on random pairs and the shells (the
    identity, near it, near and at half turns, keys a half turn apart), both signs of
    ``q1``; the endpoints; a common axis gives the geodesic, but not at constant speed."""
    q0, q1, t = _pairs(64, np.pi, seed=11)
    ax = unit(np.array([0.2, 0.9, -0.3]))
    shells = [quat_from_axis_angle(ax, a) for a in (0.0, 1e-7, 1e-3, np.pi - 1e-3, np.pi)]
    q0 = np.concatenate([q0, shells, shells])
    q1 = np.concatenate([q1, shells[::-1], [quat_from_axis_angle(-ax, 1.0)] * 5])
    t = np.concatenate([t, np.linspace(0, 1, 10)])
    ref = _mrp_lerp_scipy(q0, q1, t)
    tol = 1e-5 if dtype == jnp.float32 else 1e-12
    for sign in (1.0, -1.0):
        got = mrp_lerp(jnp.asarray(q0, dtype), jnp.asarray(sign * q1, dtype), jnp.asarray(t, dtype))
        assert got.dtype == dtype
        assert quat_err(got, ref) < tol
    ends = [mrp_lerp(jnp.asarray(q0, dtype), jnp.asarray(q1, dtype), k) for k in (0.0, 1.0)]
    assert float(jnp.max(rj.distance(ends[0], jnp.asarray(q0, dtype)))) < 10 * tol
    assert float(jnp.max(rj.distance(ends[1], jnp.asarray(q1, dtype)))) < 10 * tol
    a = rj.from_rotvec(jnp.asarray(0.5 * ax, dtype))
    b = rj.from_rotvec(jnp.asarray(2.9 * ax, dtype))
    mid = mrp_lerp(a, b, 0.5)
    np.testing.assert_allclose(np.asarray(rj.as_rotvec(mid)) @ ax, 4 * np.arctan(
        0.5 * (np.tan(0.5 / 4) + np.tan(2.9 / 4))), rtol=10 * tol)
    assert float(rj.distance(mid, slerp(a, b, 0.5))) > 0.1  # not constant speed


def test_bad_input():
    q = jnp.zeros((3, 4)).at[:, 0].set(1.0)
    with pytest.raises(ValueError, match="^q0 and q1 and t: batch shapes"):
        slerp(q, jnp.ones((2, 4)), 0.5)
    with pytest.raises(ValueError, match="t with batch shape \\(5,\\)"):
        nlerp(q, q, jnp.ones(5))
    with pytest.raises(ValueError, match="^q1: expected shape"):
        onlerp(q, jnp.ones((3, 3)), 0.5)
    with pytest.raises(ValueError, match="^neighborhood: expected one of 'shortest'"):
        log_lerp(q, q, 0.5, neighborhood="nearest")
    with pytest.raises(ValueError, match="^r0: expected shape"):
        expmap_lerp(jnp.ones(4), jnp.ones(3), 0.5)
    with pytest.raises(ValueError, match="^q1: expected shape"):
        mrp_lerp(q, jnp.ones((3, 3)), 0.5)
    with pytest.raises(ValueError, match="^q0 and q1 and t: batch shapes"):
        mrp_lerp(q, jnp.ones((2, 4)), 0.5)


def test_t_broadcasting():
    q0 = rj.random(jax.random.key(0), (5, 1))
    q1 = rj.random(jax.random.key(1), (1, 3))
    assert slerp(q0, q1, 0.5).shape == (5, 3, 4)
    assert slerp(q0[0, 0], q1[0, 0], jnp.linspace(0, 1, 7)).shape == (7, 4)
    assert nlerp_retime(q0, q1, jnp.zeros((5, 3))).shape == (5, 3)


def test_fitted_polynomials_reproduce_their_errors(x64):
    """The stored coefficients of rotjax._fits have the relative errors it states."""
    from rotjax.interpolate import _poly

    u = jnp.linspace(0, np.tan(np.pi / 8) ** 2, 100_001)
    v = jnp.linspace(0, (np.pi / 8) ** 2, 100_001)
    for coeffs, f, x, bound in (
        (_fits.ATAN_F32, _fits.atan_over_t, u, 2e-8),
        (_fits.TAN_F32, _fits.tan_over_x, v, 2e-9),
        (_fits.ATAN_F64, _fits.atan_over_t, u, 3e-14),
        (_fits.TAN_F64, _fits.tan_over_x, v, 3e-14),
    ):
        want = f(np.asarray(x))
        assert np.max(np.abs(np.asarray(_poly(coeffs, x)) / want - 1)) < bound
