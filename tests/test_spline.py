"""Rotation splines (rotjax.spline): interpolation, continuity at every knot (values,
angular velocity, angular acceleration), independent references (scipy's RotationSpline,
CubicSpline, CubicHermiteSpline and BSpline, a Rotation-based squad), the end conditions,
batching, jit and gradients, and bad input."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _cases import from_xyzw, quat_err, rot_dist, to_xyzw, unit
from scipy.interpolate import BSpline, CubicHermiteSpline, CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline
from scipy.spatial.transform import Slerp as ScipySlerp

import rotjax as rj
from rotjax import _data, measure
from rotjax.spline import (
    SPLINES,
    C2Spline,
    CatmullRom,
    CumulativeBSpline,
    ExpMapSpline,
    QuaternionCubic,
    Slerp,
    Squad,
)
from rotjax.spline._cubic import hermite
from rotjax.spline.c2 import _curvature, _geometry, _solve

CLASSES = list(SPLINES)
INTERPOLATING = [cls for cls in SPLINES if cls.interpolating]
C2_CLASSES = [cls for cls in SPLINES if cls.continuity == 2]
# Built under one jit per class (options static), shared by every test of a shape/dtype.
BUILD = {cls: eqx.filter_jit(cls) for cls in CLASSES}
K = 7


def _name(dtype) -> str:
    return jnp.dtype(dtype).name


def track(seed: int = 0, k: int = K, step: float = 0.9, spread: float = 4.0, batch=()):
    """Non-uniform times (segment lengths spread by up to ``spread``×) and keys a random
    walk with steps of about ``step`` rad, random signs (so the preamble matters)."""
    rng = np.random.default_rng(seed)
    h = rng.uniform(1.0, spread, k - 1)
    times = np.concatenate([[0.0], np.cumsum(h / h.mean())]) - 0.5
    steps = unit(rng.normal(size=batch + (k - 1, 3))) * rng.uniform(0.3, 1.0, batch + (k - 1, 1))
    q = [unit(rng.normal(size=batch + (4,)))]
    for i in range(k - 1):  # float64 keys whatever the test's dtype
        q.append(_data.qmul(q[-1], _data.qexp(step * steps[..., i, :])))
    keys = np.stack(q, axis=-2) * rng.choice([-1.0, 1.0], size=batch + (k, 1))
    return times, keys


def build(cls, times, keys, dtype, **kw):
    return BUILD[cls](jnp.asarray(times, dtype), jnp.asarray(keys, dtype), **kw)


def knots_of(spline) -> jax.Array:
    """Every breakpoint: evaluations at these share one compilation per type and dtype."""
    return spline.breaks


def limits(spline, order: int) -> tuple[np.ndarray, np.ndarray]:
    b = knots_of(spline)
    return (np.asarray(spline.one_sided(b, "left", order), float),
            np.asarray(spline.one_sided(b, "right", order), float))


def jumps(spline, order: int) -> float:
    """Largest difference of the left and right limits at the interior breakpoints."""
    left, right = limits(spline, order)
    return float(np.max(np.abs(left[1:-1] - right[1:-1])))


def scale(spline, order: int) -> float:
    """The size of ω (order 1) or ω̇ (order 2) at the knots, for relative tolerances."""
    return max(1.0, float(np.max(np.abs(limits(spline, order)[1]))))


# ------------------------------------------------ interpolation and continuity, per class


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_interpolation_and_continuity(cls, dtype):
    """Interpolating splines pass through the keys (the cumulative B-spline through the
    first and last only); values are continuous at every interior breakpoint for all, ω
    for all but piecewise slerp (whose ω does jump, and whose ω̇ is 0 inside segments);
    ω̇ for the C² ones, and for the C¹ ones it does jump (so the check can fail)."""
    times, keys = track(1)
    s = build(cls, times, keys, dtype)
    tol = {"float32": 2e-6, "float64": 1e-12}[_name(dtype)]
    rel = {"float32": 3e-5, "float64": 1e-11}[_name(dtype)]
    q = s(knots_of(s))
    assert q.dtype == dtype and q.shape == (len(knots_of(s)), 4)
    if cls is CumulativeBSpline:
        assert rot_dist(q[jnp.asarray([0, -1])], keys[[0, -1]]) < 10 * tol
        inner = np.asarray(s(jnp.asarray(times, dtype)))[1:-1]
        assert rot_dist(inner, keys[1:-1]) > 1e-2  # approximating
    else:
        assert rot_dist(q, keys) < 10 * tol
    assert np.allclose(np.linalg.norm(np.asarray(q, float), axis=-1), 1.0, atol=10 * tol)
    assert jumps(s, 0) < rel
    if cls.continuity == 0:  # piecewise slerp: ω jumps, ω̇ is 0 inside the segments
        assert jumps(s, 1) > 1e-2 * scale(s, 1)
        inside = 0.5 * (knots_of(s)[1:] + knots_of(s)[:-1])
        assert float(jnp.max(jnp.abs(s.angular_acceleration(inside)))) < rel * scale(s, 1)
        return
    assert jumps(s, 1) < rel * scale(s, 1)
    a_jump = jumps(s, 2)
    if cls in C2_CLASSES:
        assert a_jump < 3 * rel * scale(s, 2)
    else:
        assert a_jump > 1e-2 * scale(s, 2)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_derivatives_agree_with_measure(cls, x64):
    """The spline's own ω and ω̇ (both frames) equal rotjax.measure's on the spline as a
    curve, at a knot, inside a segment and in both extrapolation ranges."""
    times, keys = track(1)
    s = build(cls, times, keys, jnp.float64)
    b = knots_of(s)
    ts = jnp.concatenate([b[:1] - 0.2, b[1:2], 0.5 * (b[2:3] + b[3:4]), b[-1:] + 0.1])
    ts = jnp.concatenate([ts, b[len(ts):]])  # the breakpoints' count: shared compilation
    for frame in ("body", "space"):
        w = s.angular_velocity(ts, frame)
        a = s.angular_acceleration(ts, frame)
        for i in range(4):
            wm = measure.angular_velocity(s, ts[i], frame)
            am = measure.angular_acceleration(s, ts[i], frame)
            assert float(jnp.max(jnp.abs(w[i] - wm))) < 1e-12 * scale(s, 1)
            assert float(jnp.max(jnp.abs(a[i] - am))) < 1e-12 * scale(s, 2)
    # ω_space = R ω_body
    wb, ws = s.angular_velocity(ts), s.angular_velocity(ts, "space")
    assert float(jnp.max(jnp.abs(rj.rotate(s(ts), wb) - ws))) < 1e-12 * scale(s, 1)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_at_one_time_per_track(cls, x64):
    """``at(t)`` with one time per track (broadcasting against the batch, extrapolation
    included) equals the spline's own evaluation of each track at its time, for every
    class (each declares which of its fields are per track); for one class also
    ``angular_velocity_at`` (both frames), ``angular_acceleration_at``, ``at`` under an
    outer ``jit`` and its derivative in ``t`` (the same generic code for every class)."""
    times, keys = track(2, batch=(3, 2))
    s = build(cls, times, keys, jnp.float64)
    assert s.batch_shape == (3, 2)
    rng = np.random.default_rng(5)
    t = jnp.asarray(rng.uniform(times[0] - 0.3, times[-1] + 0.3, (3, 2)))
    i, j = np.meshgrid(np.arange(3), np.arange(2), indexing="ij")
    k = np.arange(6).reshape(3, 2)

    def own(values):  # track (i, j) at its own time t[i, j] (column k of the (6,) times)
        return np.asarray(values)[i, j, k]

    flat = t.reshape(-1)
    np.testing.assert_allclose(s.at(t), own(s(flat)), atol=1e-14)
    # one time for every track, or one per row, broadcasts
    np.testing.assert_allclose(s.at(t[0, 0]), s.at(jnp.full((3, 2), t[0, 0])), atol=0)
    np.testing.assert_allclose(s.at(t[:, :1]), s.at(jnp.broadcast_to(t[:, :1], (3, 2))),
                               atol=0)
    with pytest.raises(ValueError, match=r"^t: expected a shape that broadcasts to the tracks"):
        s.at(jnp.zeros(4))
    if cls is not C2Spline:
        return
    for frame in ("body", "space"):
        np.testing.assert_allclose(s.angular_velocity_at(t, frame),
                                   own(s.angular_velocity(flat, frame)), atol=1e-12)
    np.testing.assert_allclose(s.angular_acceleration_at(t), own(s.angular_acceleration(flat)),
                               atol=1e-11 * scale(s, 2))
    at = eqx.filter_jit(lambda sp, t: sp.at(t))
    np.testing.assert_allclose(at(s, t), s.at(t), atol=1e-14)
    dq = jax.jacfwd(lambda u: s.at(u)[0, 0])(t[0, 0])
    w = s.angular_velocity_at(t)[0, 0]
    np.testing.assert_allclose(2 * np.asarray(rj.multiply(rj.conjugate(s.at(t)[0, 0]), dq))[1:],
                               w, atol=1e-10)


def _uniform_tangents(keys):
    """The uniform Catmull–Rom tangents ``(y_{i+1} − y_{i−1}) / 2``, per unit of knot index."""
    d = np.diff(keys, axis=-2)
    return np.concatenate([d[:1], (d[:-1] + d[1:]) / 2, d[-1:]])


def test_uniform_formulas_are_not_c1_on_uneven_knots(x64):
    """The non-uniform formulas matter: Catmull–Rom with uniform (index-spaced) tangents and
    squad with Shoemake's uniform inner points, on the same uneven knots, jump in ω."""
    times, keys = track(1)
    cr = build(CatmullRom, times, keys, jnp.float64)
    k = np.asarray(cr.keys)
    m = _uniform_tangents(k)
    h = np.diff(times)
    # index tangents used as if they were time tangents of each segment (h m / h_i)
    coeffs = hermite(k[:-1], k[1:], m[:-1] / h[:, None], m[1:] / h[:, None], jnp.asarray(h))
    cr_uniform = eqx.tree_at(lambda s: s.coeffs, cr, coeffs)
    assert jumps(cr, 1) < 1e-10
    assert jumps(cr_uniform, 1) > 1e-2

    sq = build(Squad, times, keys, jnp.float64)
    q = np.asarray(sq.keys)
    arcs = np.asarray(sq.arcs)
    a = np.concatenate([np.zeros((1, 3)), (arcs[:-1] - arcs[1:]) / 4, np.zeros((1, 3))])
    inner = rj.multiply(q, rj.from_rotvec(a))
    inner_arcs = rj.as_rotvec(rj.multiply(rj.conjugate(inner[:-1]), inner[1:]))
    sq_uniform = eqx.tree_at(lambda s: (s.inner, s.inner_arcs), sq, (inner, inner_arcs))
    assert jumps(sq, 1) < 1e-10
    assert jumps(sq_uniform, 1) > 1e-2


# ------------------------------------------------------------------------ references


def sample_times(times) -> np.ndarray:
    """``K`` test times: both extrapolation ranges, segment interiors and a knot."""
    mid = 0.5 * (times[:-1] + times[1:])
    return np.concatenate([[times[0] - 0.3], mid[: K - 3], [times[3], times[-1] + 0.3]])


def test_catmull_rom_matches_scipy_hermite(x64):
    times, keys = track(1)
    s = build(CatmullRom, times, keys, jnp.float64)
    k = np.asarray(s.keys)
    # np.gradient on uneven spacing: the parabola derivative inside, one-sided at the ends
    ref = CubicHermiteSpline(times, k, np.gradient(k, times, axis=0, edge_order=1))
    ts = sample_times(times)
    assert quat_err(s(ts), unit(ref(ts))) < 1e-12


def test_quaternion_cubic_matches_scipy_cubic_spline(x64):
    times, keys = track(1)
    s = build(QuaternionCubic, times, keys, jnp.float64)
    ref = CubicSpline(times, np.asarray(s.keys), bc_type="natural")
    ts = sample_times(times)
    assert quat_err(s(ts), unit(ref(ts))) < 1e-12


def _np_slerp(p, q, u):
    rp = Rotation.from_quat(to_xyzw(p))
    rel = (rp.inv() * Rotation.from_quat(to_xyzw(q))).as_rotvec()
    return from_xyzw((rp * Rotation.from_rotvec(np.asarray(u)[:, None] * rel)).as_quat())


def test_slerp_matches_scipy_slerp(x64):
    """Piecewise slerp is scipy's ``Slerp`` at every time inside the knots (with keys
    given in either sign), the geodesic at constant speed on each segment, and
    extrapolates along the end arcs (where scipy raises)."""
    times, keys = track(1)
    rot = Rotation.from_quat(to_xyzw(keys))
    flipped = keys * np.where(np.arange(len(keys)) % 2, -1.0, 1.0)[:, None]
    s = Slerp(jnp.asarray(times), jnp.asarray(flipped))
    ts = np.linspace(times[0], times[-1], 97)
    want = from_xyzw(ScipySlerp(times, rot)(ts).as_quat())
    assert rot_dist(s(jnp.asarray(ts)), want) < 1e-12
    w = s.angular_velocity(jnp.asarray(ts))
    seg = np.asarray(s.segment_index(jnp.asarray(ts)))
    for i in range(len(times) - 1):
        speed = np.linalg.norm(np.asarray(w)[seg == i], axis=-1)
        assert np.ptp(speed) < 1e-10 * speed.max()
    before = s(jnp.asarray(times[0] - 0.1))
    arc = rj.distance(jnp.asarray(keys[0]), before)
    np.testing.assert_allclose(float(arc), 0.1 * float(np.linalg.norm(w[0])), rtol=1e-10)


def test_squad_uniform_matches_shoemake(x64):
    """On uniform knots the inner points are Shoemake's, and the curve is his squad
    (written here with scipy's Rotation)."""
    _, keys = track(1)
    times = np.arange(K, dtype=float) * 0.7
    s = build(Squad, times, keys, jnp.float64)
    q = np.asarray(s.keys)
    r = [Rotation.from_quat(to_xyzw(x)) for x in q]
    inner = [q[0]]
    for j in range(1, K - 1):
        a = -((r[j].inv() * r[j + 1]).as_rotvec() + (r[j].inv() * r[j - 1]).as_rotvec()) / 4
        inner.append(from_xyzw((r[j] * Rotation.from_rotvec(a)).as_quat()))
    inner.append(q[-1])
    inner = np.asarray(inner)
    ts = np.linspace(0.05, times[-1] - 0.05, K)
    i = np.minimum((ts // 0.7).astype(int), K - 2)
    u = ts / 0.7 - i
    a = _np_slerp(q[i], q[i + 1], u)
    b = _np_slerp(inner[i], inner[i + 1], u)
    ref = np.stack([_np_slerp(a[n : n + 1], b[n : n + 1], [2 * u[n] * (1 - u[n])])[0]
                    for n in range(len(ts))])
    assert quat_err(s(ts), ref) < 1e-12


def test_cumulative_matches_bspline_basis(x64):
    """Kim–Kim–Shin's product with cumulative basis functions from scipy's BSpline."""
    times, keys = track(1)
    s = build(CumulativeBSpline, times, keys, jnp.float64)
    q = np.asarray(s.keys)
    knots = np.concatenate([[times[0]] * 4, times[2:-2], [times[-1]] * 4])
    ts = np.linspace(times[0], times[-1], K)
    basis = BSpline.design_matrix(ts, knots, 3).toarray()  # (T, K)
    cum = np.cumsum(basis[:, ::-1], axis=1)[:, ::-1]  # B̃_i = Σ_{l ≥ i} N_l
    w = [(Rotation.from_quat(to_xyzw(q[i - 1])).inv() * Rotation.from_quat(to_xyzw(q[i])))
         .as_rotvec() for i in range(1, K)]
    ref = []
    for n in range(len(ts)):
        r = Rotation.from_quat(to_xyzw(q[0]))
        for i in range(1, K):
            r = r * Rotation.from_rotvec(cum[n, i] * w[i - 1])
        ref.append(from_xyzw(r.as_quat()))
    assert quat_err(s(ts), np.asarray(ref)) < 1e-12


def _clamped_to_chords(times, keys):
    q = np.asarray(rj.unflip(keys))
    d0 = np.asarray(rj.as_rotvec(rj.multiply(rj.conjugate(q[0]), q[1])))
    d1 = np.asarray(rj.as_rotvec(rj.multiply(rj.conjugate(q[-2]), q[-1])))
    return d0 / (times[1] - times[0]), d1 / (times[-1] - times[-2])


def test_c2_matches_scipy_rotation_spline(x64):
    """scipy's RotationSpline fixes the end rates to the end chords' rates ``Δ/h`` (read
    from its source; not natural ends): our clamped C2Spline with those rates is the same
    curve, and scipy's first derivative is our body-frame ω."""
    times, keys = track(1)
    ends = _clamped_to_chords(times, keys)
    s = build(C2Spline, times, keys, jnp.float64, boundary="clamped", end_velocities=ends)
    assert bool(s.converged) and float(s.residual) < 1e-10
    ref = RotationSpline(times, Rotation.from_quat(to_xyzw(keys)))
    ts = sample_times(times)
    assert rot_dist(s(ts), from_xyzw(ref(ts).as_quat())) < 1e-9
    assert np.max(np.abs(np.asarray(s.angular_velocity(ts)) - ref(ts, 1))) < 1e-8


def _jr_series(r):
    """``J_r(r) = I − a K + b K²`` with ``a = Σ (−θ²)^k/(2k+2)!``, ``b = Σ (−θ²)^k/(2k+3)!``
    summed to 40 terms: an independent float64 reference, accurate for all θ < 6."""
    t2 = r @ r
    a = sum((-t2) ** k / float(math.factorial(2 * k + 2)) for k in range(40))
    b = sum((-t2) ** k / float(math.factorial(2 * k + 3)) for k in range(40))
    kr = jnp.asarray([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    return jnp.eye(3) - a * kr + b * (jnp.outer(r, r) - t2 * jnp.eye(3))


@pytest.mark.parametrize("scale", [1e-5, 0.05, 0.3, 1.0, 1.5])
def test_c2_curvature_term_matches_series_autodiff(scale, dtype):
    """The closed form of ``(∂J_r(Δ)[v]) v`` in the C² equations, on both sides of its
    series switch (θ² = 0.05 and 1), against autodiff of :func:`_jr_series` at the same
    (rounded) inputs; ``J_r`` itself checked there too."""
    rng = np.random.default_rng(3)
    dj = jnp.asarray(rng.normal(size=(64, 3)) * scale, dtype)
    vj = jnp.asarray(rng.normal(size=(64, 3)), dtype)
    with jax.enable_x64(True):
        d64, v64 = jnp.asarray(dj, jnp.float64), jnp.asarray(vj, jnp.float64)
        ref = np.asarray(jax.vmap(lambda r, u: jax.jvp(_jr_series, (r,), (u,))[1] @ u)(d64, v64))
        jr_ref = np.asarray(jax.vmap(_jr_series)(d64))
    geo = _geometry(dj)
    got = np.asarray(_curvature(dj, vj, geo[2]), float)
    # The reference's J_r'[v] has O(|v|) entries that cancel in J_r'[v] v: it is good to
    # eps·|v|² absolute, which sets the scale of the tolerance.
    tol = 1e-14 if dtype == jnp.float64 else 1e-6
    scale_v = float(np.max(np.sum(np.asarray(v64) ** 2, -1)))
    np.testing.assert_allclose(got, ref, atol=tol * scale_v, rtol=0)
    np.testing.assert_allclose(np.asarray(geo[1], float), jr_ref, atol=tol, rtol=0)


@pytest.mark.parametrize("boundary", ["natural", "clamped", "periodic"])
def test_c2_single_axis_is_cubic_spline_of_angle(boundary, x64):
    rng = np.random.default_rng(7)
    times = np.cumsum(rng.uniform(0.2, 2.0, K))
    angle = np.cumsum(rng.uniform(-2.5, 2.5, K))
    if boundary == "periodic":
        angle[-1] = angle[0] + 4 * np.pi  # the same rotation after two turns
    axis = unit(np.array([0.3, -0.8, 0.5]))
    keys = rj.from_rotvec(angle[:, None] * axis)
    kw, bc = {}, boundary
    if boundary == "clamped":
        kw = {"end_velocities": (0.7 * axis, -1.3 * axis)}
        bc = ((1, 0.7), (1, -1.3))
    s = build(C2Spline, times, keys, jnp.float64, boundary=boundary, **kw)
    assert bool(s.converged)
    # the cubic spline of the angle, through the increments as the spline sees them
    steps = np.asarray(rj.as_rotvec(rj.multiply(rj.conjugate(s.keys[:-1]), s.keys[1:]))) @ axis
    ref = CubicSpline(times, np.concatenate([[0.0], np.cumsum(steps)]), bc_type=bc,
                      extrapolate=True)  # the end polynomials, also for periodic ends
    ts = sample_times(times)
    w = np.asarray(s.angular_velocity(ts))
    assert np.max(np.abs(w - ref(ts, 1)[:, None] * axis)) < 1e-10
    expect = rj.multiply(np.asarray(s.keys[0]), rj.from_rotvec(ref(ts)[:, None] * axis))
    assert rot_dist(s(ts), expect) < 1e-10


def test_expmap_single_axis_is_cubic_spline_of_unwrapped_angle(x64):
    times = np.arange(K, dtype=float)
    angle = np.cumsum(np.full(K, np.deg2rad(160.0)))  # past π from the second key on
    axis = np.array([0.0, 0.0, 1.0])
    s = build(ExpMapSpline, times, rj.from_rotvec(angle[:, None] * axis), jnp.float64)
    # 160° < π: the first key is taken as given, and the unwrap continues it
    ref = CubicSpline(times, angle, bc_type="natural")
    ts = sample_times(times)
    w = np.asarray(s.angular_velocity(ts))
    assert np.max(np.abs(w[:, 2] - ref(ts, 1))) < 1e-10
    assert np.max(np.abs(w[:, :2])) < 1e-12


# ---------------------------------------------------------------- end conditions, C2


def test_c2_boundaries(x64):
    times, keys = track(1)
    tol = 1e-10
    t_ends = jnp.asarray(times)  # the knots (shared compilation); ends: [0] and [-1]
    nat = build(C2Spline, times, keys, jnp.float64)
    assert bool(nat.converged) and float(nat.residual) < tol * scale(nat, 2)
    a = np.asarray(nat.angular_acceleration(t_ends))
    assert np.max(np.abs(a[[0, -1]])) < tol * scale(nat, 2)

    ws, we = np.array([0.4, -0.2, 1.0]), np.array([-1.0, 0.5, 0.3])
    cl = build(C2Spline, times, keys, jnp.float64, boundary="clamped", end_velocities=(ws, we))
    assert bool(cl.converged)
    w = np.asarray(cl.angular_velocity(t_ends))
    assert np.max(np.abs(w[[0, -1]] - np.stack([ws, we]))) < tol
    assert jumps(cl, 2) < tol * scale(cl, 2)

    pk = np.concatenate([keys[:-1], -keys[:1]])  # last key: the first key's rotation
    per = build(C2Spline, times, pk, jnp.float64, boundary="periodic")
    assert bool(per.converged)
    w = np.asarray(per.angular_velocity(t_ends))
    a = np.asarray(per.angular_acceleration(t_ends))
    assert np.max(np.abs(w[0] - w[-1])) < tol * scale(per, 1)
    assert np.max(np.abs(a[0] - a[-1])) < tol * scale(per, 2)
    assert jumps(per, 2) < tol * scale(per, 2)
    # natural ends are the optimum over end rates: the energy is below both others'
    e = [float(rj.measure.torque_energy(x, times[0], times[-1], n=400)) for x in (nat, cl)]
    assert e[0] < e[1]


def wide_tracks(n: int = 8, lo: float = 150.0, hi: float = 170.0):
    """``n`` seeded tracks of steps ``lo``–``hi``° on one knot vector uneven by 20×."""
    rng = np.random.default_rng(9)
    times = np.concatenate([[0.0], np.cumsum(rng.choice([0.1, 2.0], K - 1))])
    steps = unit(rng.normal(size=(n, K - 1, 3))) * np.deg2rad(rng.uniform(lo, hi, (n, K - 1, 1)))
    q = [np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))]
    for i in range(K - 1):
        q.append(_data.qmul(q[-1], _data.qexp(steps[:, i])))
    return times, np.stack(q, axis=1)


@pytest.mark.parametrize("boundary", ["natural"])
def test_c2_holds_on_wide_uneven_steps(boundary, x64):
    """Steps of 150–170° on spacing uneven by 20×, eight tracks in one batch: plain Newton
    from the Euclidean rates fails on some of them (shown with the solver's first stage),
    and the continuation fallback brings every track to a C² curve through its keys."""
    times, keys = wide_tracks()
    if boundary == "periodic":
        keys[:, -1] = keys[:, 0]
    s = build(C2Spline, times, keys, jnp.float64, boundary=boundary)
    assert np.all(np.asarray(s.converged))
    assert np.all(np.asarray(s.residual) < 1e-9 * scale(s, 2))
    assert jumps(s, 2) < 1e-9 * scale(s, 2)
    assert rot_dist(s(jnp.asarray(times)), keys) < 1e-12
    if boundary == "natural":
        h = jnp.diff(jnp.asarray(times))
        delta = rj.as_rotvec(rj.multiply(rj.conjugate(s.keys[:, :-1]), s.keys[:, 1:]))
        plain = _solve(delta, h, jnp.zeros(delta.shape[:-2] + (2, 3)), "natural", 32)[1]
        assert not np.all(np.asarray(plain))
        # eagerly, only the failing tracks run the fallback (gathered on the host)
        eager = C2Spline(times, keys)
        assert np.all(np.asarray(eager.converged))
        diff = np.max(np.abs(np.asarray(eager.rates) - np.asarray(s.rates)))
        assert diff < 1e-8 * float(np.max(np.abs(np.asarray(s.rates))))


# ---------------------------------------------------------------------- bad input


GOOD_T = np.arange(5.0)
GOOD_K = np.tile([1.0, 0.0, 0.0, 0.0], (5, 1))


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
@pytest.mark.parametrize(
    "times, keys, match",
    [
        (np.array([0.0, 1.0, 1.0, 2.0, 3.0]), GOOD_K, "times: expected strictly increasing"),
        (np.array([0.0, 2.0, 1.0, 3.0, 4.0]), GOOD_K, "times: expected strictly increasing"),
        (np.array([0.0, 1.0, np.nan, 3.0, 4.0]), GOOD_K, "times: expected finite"),
        (np.array([0.0, 1.0, np.inf, 3.0, 4.0]), GOOD_K, "times: expected finite"),
        (GOOD_T[:1], GOOD_K[:1], "keys: expected at least"),
        (GOOD_T[:4], GOOD_K, "times: expected one time per key"),
        (GOOD_T, GOOD_K[:, :3], r"keys: expected shape \(\.\.\., 4\)"),
        (GOOD_T[None], GOOD_K, r"times: expected shape \(K,\)"),
        (GOOD_T, GOOD_K[0], r"keys: expected shape \(\.\.\., K, 4\)"),
        (GOOD_T, np.where(GOOD_K == 1.0, np.nan, GOOD_K), "keys: expected finite"),
    ],
    ids=["repeat", "decrease", "nan", "inf", "one-key", "count", "trailing", "times-2d",
         "keys-1d", "keys-nan"],
)
def test_bad_input_raises(cls, times, keys, match):
    with pytest.raises(ValueError, match=match):
        cls(times, keys)


def test_bad_options_raise():
    with pytest.raises(ValueError, match="keys: expected at least 4"):
        CumulativeBSpline(GOOD_T[:3], GOOD_K[:3])
    with pytest.raises(ValueError, match="boundary: expected one of"):
        C2Spline(GOOD_T, GOOD_K, boundary="not-a-knot")
    with pytest.raises(ValueError, match="end_velocities: expected"):
        C2Spline(GOOD_T, GOOD_K, boundary="clamped")
    with pytest.raises(ValueError, match="end_velocities: only for"):
        C2Spline(GOOD_T, GOOD_K, end_velocities=(np.zeros(3), np.zeros(3)))
    with pytest.raises(ValueError, match=r"end_velocities\[1\]: expected shape"):
        C2Spline(GOOD_T, GOOD_K, boundary="clamped", end_velocities=(np.zeros(3), np.zeros(2)))
    keys = np.asarray(rj.from_rotvec(np.outer(GOOD_T, [0.0, 0.0, 0.5])))
    with pytest.raises(ValueError, match="boundary='periodic' expects the last key"):
        C2Spline(GOOD_T, keys, boundary="periodic")
    s = CatmullRom(GOOD_T, GOOD_K)
    with pytest.raises(ValueError, match="t: expected a scalar or shape"):
        s(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="frame: expected"):
        s.angular_velocity(0.5, frame="world")


def test_cumulative_control_jacobian_matches_forward_mode(x64):
    """``CumulativeBSpline._control_jacobian`` (the body-frame motion of the curve with
    its segment's four control points) against forward mode through the spline, on
    uneven knots with consecutive control points up to about 100° apart: the blocks agree
    and no other control point moves the curve."""
    kt = CumulativeBSpline.times_for(np.array([0.0, 0.4, 1.5, 1.7, 3.0]))
    k = kt.shape[0]
    rng = np.random.default_rng(1)
    keys = [np.asarray(rj.random(jax.random.key(0), ()))]
    for step in rng.normal(size=(k - 1, 3)) * 0.9:
        keys.append(np.asarray(rj.multiply(keys[-1], rj.exp(step))))
    keys = jnp.asarray(np.stack(keys))
    ts = jnp.linspace(0.0, 3.0, 31)
    spline = CumulativeBSpline(kt, keys)
    q0 = spline(ts)
    from rotjax._lie import _exp, _log
    from rotjax._quat import _conj, _mul

    def moved(eps):  # the curve's body-frame motion when q_j -> q_j exp(eps_j)
        return _log(_mul(_conj(q0), CumulativeBSpline(kt, _mul(keys, _exp(eps)))(ts)))

    jac = np.asarray(jax.jit(jax.jacfwd(moved))(jnp.zeros((k, 3))))  # (T, 3, K, 3)
    idx, q, c = spline._control_jacobian(ts)
    np.testing.assert_allclose(np.asarray(q), np.asarray(q0), rtol=0, atol=1e-15)  # rounding
    rows = np.arange(ts.shape[0])
    window = np.stack([jac[rows, :, np.asarray(idx) + a, :] for a in range(4)], axis=1)
    np.testing.assert_allclose(np.asarray(c), window, rtol=1e-10, atol=1e-12)
    assert np.abs(jac).sum() == pytest.approx(np.abs(window).sum(), abs=1e-12)
