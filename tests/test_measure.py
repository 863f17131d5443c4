"""rotjax.measure: analytic cases, frames, finite differences, deviation, energy,
commutativity, batching and bad input."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _cases import unit

import rotjax as rj
from rotjax import measure as m

# numpy keys: converted inside each test, so they are float64 where x64 is on
Q0 = unit(np.array([0.9, 0.1, -0.3, 0.2]))
Q1 = unit(np.array([0.2, 0.7, 0.4, -0.5]))


def _slerp_curve(t):
    return rj.slerp(jnp.asarray(Q0), jnp.asarray(Q1), t)


def test_slerp_body_velocity_is_log(dtype):
    q0, q1 = jnp.asarray(Q0, dtype), jnp.asarray(Q1, dtype)
    want = rj.log(rj.multiply(rj.conjugate(q0), q1))
    tol = 2e-5 if dtype == jnp.float32 else 1e-12
    for t in (0.0, 0.3, 0.77, 1.0):
        w = m.angular_velocity(lambda s: rj.slerp(q0, q1, s), jnp.asarray(t, dtype))
        assert w.dtype == dtype
        np.testing.assert_allclose(w, want, atol=tol)


def test_nlerp_speed_ratio(x64):
    phi = np.arccos(abs(float(np.dot(Q0, Q1))))
    q0, q1 = jnp.asarray(Q0), jnp.asarray(Q1)
    sp = m.speed_profile(lambda s: rj.nlerp(q0, q1, s), jnp.asarray([0.0, 0.5]))
    np.testing.assert_allclose(sp[1] / sp[0], 1 / np.cos(phi / 2) ** 2, rtol=1e-12)
    np.testing.assert_allclose(sp[0], 2 * np.sin(phi), rtol=1e-12)


def test_single_axis_quadratic(x64):
    n = jnp.asarray(unit(np.array([0.3, -0.4, 0.8])))
    a, b = 0.7, -0.4

    def curve(t):
        return rj.exp((a * t * t + b * t) * n)

    for t in (0.0, 0.25, 0.9):
        np.testing.assert_allclose(m.angular_velocity(curve, t), (2 * a * t + b) * n, atol=1e-13)
        np.testing.assert_allclose(m.angular_acceleration(curve, t), 2 * a * n, atol=1e-12)
        np.testing.assert_allclose(
            m.angular_acceleration(curve, t, "space"), 2 * a * n, atol=1e-12
        )
    np.testing.assert_allclose(m.torque_energy(curve), 4 * a * a, rtol=1e-12)
    np.testing.assert_allclose(m.torque_energy(curve, 0.0, 2.0, n=64), 8 * a * a, rtol=1e-12)


def _wiggle(t):
    r = jnp.stack([jnp.sin(2 * t), 0.5 * t * t, jnp.cos(3 * t) - 1.0]) * 0.8
    return rj.multiply(jnp.asarray(Q0), rj.exp(r))


def test_space_is_rotated_body(x64):
    for t in (0.1, 0.6):
        q = _wiggle(jnp.asarray(t))
        R = rj.as_matrix(q)
        wb = m.angular_velocity(_wiggle, t)
        ws = m.angular_velocity(_wiggle, t, frame="space")
        np.testing.assert_allclose(ws, R @ wb, atol=1e-13)
        ab = m.angular_acceleration(_wiggle, t)
        as_ = m.angular_acceleration(_wiggle, t, frame="space")
        np.testing.assert_allclose(as_, R @ ab, atol=1e-12)


def test_autodiff_matches_finite_differences(x64):
    h = 1e-5
    for t in (0.2, 0.7):
        q = _wiggle(jnp.asarray(t))
        qdot = (_wiggle(jnp.asarray(t + h)) - _wiggle(jnp.asarray(t - h))) / (2 * h)
        wb = 2 * rj.multiply(rj.conjugate(q), qdot)[1:]
        np.testing.assert_allclose(m.angular_velocity(_wiggle, t), wb, atol=1e-9)
        wdot = (m.angular_velocity(_wiggle, t + h) - m.angular_velocity(_wiggle, t - h)) / (2 * h)
        np.testing.assert_allclose(m.angular_acceleration(_wiggle, t), wdot, atol=1e-8)


def test_geodesic_deviation(x64):
    dev = m.geodesic_deviation(_slerp_curve)
    assert float(dev.max_angle) < 1e-12 and abs(float(dev.length_ratio) - 1) < 1e-12
    q0, q1 = jnp.asarray(Q0), jnp.asarray(Q1)
    dev = m.geodesic_deviation(lambda s: rj.nlerp(q0, q1, s))
    assert float(dev.max_angle) < 1e-12 and abs(float(dev.length_ratio) - 1) < 1e-9
    r0, r1 = rj.log(q0), rj.log(q1)
    dev = m.geodesic_deviation(lambda s: rj.expmap_lerp(r0, r1, s))
    assert float(dev.max_angle) > 1e-3 and float(dev.length_ratio) > 1 + 1e-6
    # back a third of the way first (slerp at 3s² − 2s ∈ [−1/3, 1]), then to the end: 5/3
    dev = m.geodesic_deviation(lambda s: rj.slerp(q0, q1, 3 * s * s - 2 * s), n=1026)
    np.testing.assert_allclose(dev.length_ratio, 5 / 3, rtol=1e-6)
    # and it leaves the arc by a third of the distance (at t = −1/3, s = 1/3, a node)
    np.testing.assert_allclose(dev.max_angle, float(rj.distance(q0, q1)) / 3, rtol=1e-9)
    # a loop that ends where it starts: distance 0, length > 0
    loop = m.geodesic_deviation(lambda s: rj.exp(jnp.stack([4 * s * (1 - s), 0 * s, 0 * s])))
    assert np.isinf(float(loop.length_ratio))
    still = m.geodesic_deviation(lambda s: q0 + 0.0 * s)
    assert float(still.length_ratio) == 1.0 and float(still.max_angle) < 1e-12


def test_distance_to_arc_beyond_the_ends(x64):
    """Points past the ends are measured to the nearest end, with either sign."""
    from rotjax.measure import _distance_to_arc

    a = rj.identity((), jnp.float64)
    b = rj.exp(jnp.asarray([0.5, 0.0, 0.0]))
    p = rj.exp(jnp.asarray([1.2, 0.0, 0.0]))  # on the circle, 0.7 past b
    np.testing.assert_allclose(_distance_to_arc(p, a, b), 0.7, atol=1e-12)
    np.testing.assert_allclose(_distance_to_arc(-p, a, -b), 0.7, atol=1e-12)
    off = rj.exp(jnp.asarray([0.25, 0.3, 0.0]))
    d = float(_distance_to_arc(off, a, b))
    brute = float(jnp.min(rj.distance(off, rj.slerp(a, b, jnp.linspace(0, 1, 2001)))))
    assert abs(d - brute) < 1e-6


def test_commutativity_error():
    qs = rj.random(jax.random.key(0), (4,))
    w = jnp.asarray([0.1, 0.2, 0.3, 0.4])
    assert float(m.commutativity_error(rj.blend_nlerp, qs, w)) < 1e-6

    def chain(qs, w):  # successive slerps: order-dependent
        acc, tot = qs[..., 0, :], w[..., 0]
        for k in range(1, qs.shape[-2]):
            tot = tot + w[..., k]
            acc = rj.slerp(acc, qs[..., k, :], w[..., k] / tot)
        return acc

    assert float(m.commutativity_error(chain, qs, w)) > 1e-3


def test_batched_curves_and_vmap(x64):
    q0 = rj.random(jax.random.key(1), (5,), jnp.float64)
    q1 = rj.random(jax.random.key(2), (5,), jnp.float64)

    def curve(t):
        return rj.slerp(q0, q1, t)

    w = m.angular_velocity(curve, 0.4)
    assert w.shape == (5, 3)
    np.testing.assert_allclose(w, rj.log(rj.multiply(rj.conjugate(q0), q1)), atol=1e-12)
    assert m.speed_profile(curve, jnp.linspace(0, 1, 7)).shape == (5, 7)
    dev = m.geodesic_deviation(curve, n=16)
    assert dev.max_angle.shape == (5,)
    # vmap over the keys of a curve, under jit
    energy = jax.jit(jax.vmap(lambda a, b: m.torque_energy(lambda t: rj.nlerp(a, b, t), n=32)))
    e = energy(q0, q1)
    assert e.shape == (5,) and np.all(np.asarray(e) > 0)


def test_bad_input():
    with pytest.raises(ValueError, match="^frame: expected 'body' or 'space'"):
        m.angular_velocity(_slerp_curve, 0.5, frame="world")
    with pytest.raises(ValueError, match="^t: expected a scalar"):
        m.angular_velocity(_slerp_curve, jnp.zeros(3))
    with pytest.raises(ValueError, match="^n: expected an even number"):
        m.torque_energy(_slerp_curve, n=7)
    with pytest.raises(ValueError, match="^ts: expected shape"):
        m.speed_profile(_slerp_curve, jnp.zeros((2, 2)))
    with pytest.raises(ValueError, match="^weights: expected shape"):
        m.commutativity_error(rj.blend_nlerp, jnp.zeros((3, 4)), jnp.ones(4))


def test_gradients_of_a_curve_at_rest(x64, debug_nans):
    """A curve that does not move (speed 0, a degenerate arc) still has finite gradients
    with respect to its keys."""
    q = jnp.asarray(Q0)
    # jitted: one compile each, where the eager gradient compiled every primitive
    sp = jax.jit(jax.grad(
        lambda a: m.speed_profile(lambda t: rj.slerp(a, q, t), jnp.asarray([0.5])).sum()))
    assert np.all(np.isfinite(np.asarray(sp(q))))
    dev = jax.jit(jax.grad(
        lambda a: m.geodesic_deviation(lambda t: rj.slerp(a, q, t), n=8).max_angle))
    assert np.all(np.isfinite(np.asarray(dev(q))))


def test_float32_curve_stays_float32(x64):
    q0, q1 = jnp.asarray(Q0, jnp.float32), jnp.asarray(Q1, jnp.float32)

    def curve(t):
        return rj.slerp(q0, q1, t)

    assert m.geodesic_deviation(curve, n=8).max_angle.dtype == jnp.float32
    assert m.torque_energy(curve, n=8).dtype == jnp.float32
    assert m.speed_profile(curve, jnp.linspace(0, 1, 3, dtype=jnp.float32)).dtype == jnp.float32


def test_a_spline_is_measured_by_one_compiled_program(x64):
    """On an ``equinox.Module`` curve (a spline), ``geodesic_deviation``,
    ``speed_profile`` and ``torque_energy`` run jitted (its arrays traced): the same
    numbers as the op-by-op path that a plain callable takes, and a second spline of the
    same class and shapes compiles nothing."""
    from jax import monitoring

    from rotjax import spline as sp

    # shapes no other test uses, so that no earlier call has compiled these programs
    times = np.array([0.0, 0.7, 1.5, 2.0, 3.1, 3.4])
    a = sp.CatmullRom(times, rj.random(jax.random.key(0), (3, 6)))
    b = sp.CatmullRom(times, rj.random(jax.random.key(1), (3, 6)))
    ts = jnp.linspace(0.0, 3.4, 31)
    compiles = []

    def count(event, duration, **kwargs):
        if event.endswith("backend_compile_duration"):
            compiles.append(kwargs.get("fun_name"))

    monitoring.register_event_duration_secs_listener(count)
    try:
        got = (m.geodesic_deviation(a, 0.2, 2.9, n=62), m.speed_profile(a, ts),
               m.torque_energy(a, 0.2, 2.9, n=62))
        first = list(compiles)
        del compiles[:]
        m.geodesic_deviation(b, 0.2, 2.9, n=62)
        m.speed_profile(b, ts)
        m.torque_energy(b, 0.2, 2.9, n=62)
    finally:
        monitoring.unregister_event_duration_listener(count)
    for name in ("jit(_geodesic_deviation)", "jit(_speed_profile)", "jit(_torque_energy)"):
        assert name in first, first
    assert compiles == [], compiles
    plain = (m.geodesic_deviation(lambda t: a(t), 0.2, 2.9, n=62),  # a closure: op by op
             m.speed_profile(lambda t: a(t), ts))
    # the energy against Simpson's rule written out on the spline's own accelerations (a
    # closure's energy, op by op through two nested jvps, took about 8 s here)
    nodes = np.linspace(0.2, 2.9, 63)
    simpson = np.ones(63)
    simpson[1:-1:2], simpson[2:-1:2] = 4.0, 2.0
    acc = np.asarray(a.angular_acceleration(jnp.asarray(nodes)))  # (3, 63, 3)
    np.testing.assert_allclose(got[2], np.sum(acc**2, -1) @ simpson * (2.7 / 62 / 3),
                               rtol=1e-12)
    got = got[:2]
    for g, p in zip(jax.tree.leaves(got), jax.tree.leaves(plain), strict=True):
        np.testing.assert_allclose(g, p, rtol=1e-13)
