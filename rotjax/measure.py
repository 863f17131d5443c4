"""Instruments: properties of rotation curves measured by autodiff.

A *curve* is any callable ``t -> (..., 4)`` of a scalar ``t`` returning unit quaternions
(a lambda, a function, or an ``equinox.Module`` such as a spline, which can then be
passed through ``jax.jit`` as an argument). Derivatives come from ``jax.jvp`` (forward
mode, one pass per order), so they are exact up to rounding, and everything is jit-able
and vmaps over batches of curves.

Called outside ``jit`` on a curve that is an ``equinox.Module`` (every spline),
:func:`geodesic_deviation`, :func:`speed_profile` and :func:`torque_energy` run as one
compiled program (``equinox.filter_jit``, the module's arrays traced, so a new curve of
the same class and shapes reuses it). On any other callable they run op by op, as JAX runs an eager
``vmap``: each primitive compiled on its own (a CatmullRom spline's first
``geodesic_deviation`` took 99 compiles and 5.0 s that way), but the arrays a closure
captures are never baked into a program as constants. Jit the caller to compile either
kind once.

Definitions (docs/conventions.md): body angular velocity ``ω_b = 2 vec(q* ⊗ q̇)``, space
angular velocity ``ω_s = 2 vec(q̇ ⊗ q*) = R(q) ω_b``, in radians per unit of ``t``;
angular acceleration is the derivative of the same vector. Since
``d/dt (R ω_b) = R (ω_b × ω_b + ω̇_b) = R ω̇_b``, the two accelerations are related by
``R`` as well, and ``|ω̇|`` does not depend on the frame.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rotjax._arrays import Array, ArrayLike, as_float_array, safe_atan2, safe_sqrt, split3
from rotjax._kinematics import _check_frame, _q_and_omega, rates, velocity
from rotjax._quat import _distance, _dot, _normalize

__all__ = [
    "angular_velocity",
    "angular_acceleration",
    "speed_profile",
    "geodesic_deviation",
    "GeodesicDeviation",
    "torque_energy",
    "commutativity_error",
]

Curve = Callable[[Array], Array]


def _scalar_t(t: ArrayLike) -> Array:
    t = as_float_array(t, "t")
    if t.ndim != 0:
        raise ValueError(f"t: expected a scalar, got shape {t.shape} (vmap over t instead)")
    return t


def angular_velocity(curve: Curve, t: ArrayLike, frame: str = "body") -> Array:
    """``ω(t)`` ``(..., 3)`` of ``curve`` at scalar ``t``: ``2 vec(q* ⊗ q̇)`` (body) or
    ``2 vec(q̇ ⊗ q*)`` (space), with ``q̇`` from ``jax.jvp``."""
    _check_frame(frame)
    return velocity(curve, _scalar_t(t), frame)


def angular_acceleration(curve: Curve, t: ArrayLike, frame: str = "body") -> Array:
    """``ω̇(t)`` ``(..., 3)``: the ``t``-derivative of :func:`angular_velocity` (nested
    ``jax.jvp``). ``ω̇_space = R(q) ω̇_body``."""
    _check_frame(frame)
    return rates(curve, _scalar_t(t), frame)[2]


def _norm3(v: Array) -> Array:
    x, y, z = split3(v)
    return safe_sqrt(x * x + y * y + z * z)  # finite gradients for a curve at rest


def speed_profile(curve: Curve, ts: ArrayLike) -> Array:
    """Angular speed ``|ω(t)|`` at each ``t`` of ``ts (T,)``, shape ``(..., T)``."""
    ts = as_float_array(ts, "ts")
    if ts.ndim != 1:
        raise ValueError(f"ts: expected shape (T,), got shape {ts.shape}")
    if isinstance(curve, eqx.Module):  # a spline: one compiled program (module docstring)
        return _speed_profile_jit(curve, ts)
    return _speed_profile(curve, ts)


def _speed_profile(curve: Curve, ts: Array) -> Array:
    w = jax.vmap(lambda s: velocity(curve, s, "body"))(ts)  # (T, ..., 3)
    return jnp.moveaxis(_norm3(w), 0, -1)


_speed_profile_jit = eqx.filter_jit(_speed_profile)


def _simpson_weights(
    n: int, t0: Array, t1: Array, curve: Curve | None = None
) -> tuple[Array, Array]:
    """Nodes and weights of composite Simpson's rule with ``n`` (even) intervals, in the
    dtype of ``curve``'s output when given (so a float32 curve stays float32 under x64)."""
    if n < 2 or n % 2:
        raise ValueError(f"n: expected an even number of intervals >= 2, got {n}")
    ts = jnp.linspace(t0, t1, n + 1)
    if curve is not None:
        ts = ts.astype(jax.eval_shape(curve, t0).dtype)
    w = np.ones(n + 1)
    w[1:-1:2] = 4.0
    w[2:-1:2] = 2.0
    return ts, jnp.asarray(w / 3.0, ts.dtype) * (t1 - t0) / n


class GeodesicDeviation(NamedTuple):
    """``max_angle``: the largest rotation angle from a path point to the geodesic arc
    between the path's ends; ``length_ratio``: path length / geodesic distance."""

    max_angle: Array
    length_ratio: Array


def _distance_to_arc(p: Array, qa: Array, qb: Array) -> Array:
    """Rotation angle from ``p`` to the nearest rotation of the geodesic arc ``qa → qb``.

    On S³ the arc is the short great-circle arc from ``qa`` to ``±qb`` (4D angle
    ``Φ ≤ π/2``); with ``e`` the unit tangent at ``qa``, ``p``'s circle angle is
    ``ψ = atan2(p·e, p·qa)``; the nearest arc point is at ``clip(ψ, 0, Φ)``, and for
    ``−p`` (the same rotation) at ``clip(ψ ± π, 0, Φ)``. The smaller geodesic distance
    of the two is returned.
    """
    d = _dot(qa, qb)
    qb = qb * jnp.where(d < 0, -1.0, 1.0)[..., None]
    d = jnp.abs(d)
    u = qb - d[..., None] * qa
    un = safe_sqrt(_dot(u, u))
    degenerate = un < 1e-12
    e = u / jnp.where(degenerate, 1.0, un)[..., None]
    phi = safe_atan2(un, d)
    x, y = _dot(p, qa), _dot(p, e)
    best = None
    for sign in (1.0, -1.0):
        psi = safe_atan2(sign * y, sign * x)
        th = jnp.where(degenerate, 0.0, jnp.clip(psi, 0.0, phi))
        a = jnp.cos(th)[..., None] * qa + jnp.sin(th)[..., None] * e
        dist = _distance(a, p)
        best = dist if best is None else jnp.minimum(best, dist)
    return best


def geodesic_deviation(
    curve: Curve, t0: ArrayLike = 0.0, t1: ArrayLike = 1.0, n: int = 256
) -> GeodesicDeviation:
    """How far ``curve`` on ``[t0, t1]`` strays from the geodesic between its ends.

    ``max_angle`` ``(...)``: the largest rotation angle (SO(3), twice the S³ angle) from
    a path point, at ``n + 1`` evenly spaced ``t``, to the nearest point of the geodesic
    arc between ``curve(t0)`` and ``curve(t1)``. ``length_ratio`` ``(...)``: the path
    length ``∫|ω| dt`` (composite Simpson, ``n`` intervals) over the geodesic distance
    ``distance(curve(t0), curve(t1))``: 1 for a geodesic traversed once; 1 when both are
    0, inf when only the distance is ("0" meaning below 8 eps rad, the rounding of
    ``distance(q, q)``). A two-key path is torque-minimal when it follows
    the geodesic: ``max_angle = 0`` and ``length_ratio = 1``.
    """
    t0 = _scalar_t(t0)
    t1 = _scalar_t(t1)
    ts, w = _simpson_weights(n, t0, t1, curve)
    if isinstance(curve, eqx.Module):  # a spline: one compiled program (module docstring)
        return _geodesic_deviation_jit(curve, ts, w, t0, t1)
    return _geodesic_deviation(curve, ts, w, t0, t1)


def _geodesic_deviation(curve: Curve, ts: Array, w: Array, t0: Array, t1: Array):
    # the points and their speeds from one forward pass (one copy of the curve compiled)
    ps, omega = jax.vmap(lambda s: _q_and_omega(curve, s, "body"))(ts)  # (T, ..., 4 | 3)
    qa, qb = ps[0], ps[-1]
    dev = jax.vmap(lambda p: _distance_to_arc(p, qa, qb))(ps)
    speeds = _norm3(omega)
    length = jnp.tensordot(w, speeds, axes=(0, 0)) * jnp.sign(t1 - t0)
    geo = _distance(qa, qb)
    # "0" within rounding (8 eps rad): conj(q) ⊗ q is not exactly the identity with FMAs.
    tiny = 8.0 * float(jnp.finfo(length.dtype).eps)
    moved = geo > tiny
    ratio = jnp.where(
        moved, length / jnp.where(moved, geo, 1.0), jnp.where(length > tiny, jnp.inf, 1.0)
    )
    return GeodesicDeviation(jnp.max(dev, axis=0), ratio)


_geodesic_deviation_jit = eqx.filter_jit(_geodesic_deviation)


def torque_energy(curve: Curve, t0: ArrayLike = 0.0, t1: ArrayLike = 1.0, n: int = 256) -> Array:
    """``∫_{t0}^{t1} |ω̇(t)|² dt`` ``(...)`` by composite Simpson's rule with ``n`` (even)
    intervals (exact for cubics in ``t``; error ``O(n⁻⁴)`` for smooth integrands: for
    piecewise curves such as splines, put knots on the nodes or raise ``n``). A curve
    with a vectorized ``angular_acceleration(ts)`` method (the splines) is differentiated
    through it, at all nodes at once."""
    t0 = _scalar_t(t0)
    t1 = _scalar_t(t1)
    if isinstance(curve, eqx.Module):  # a spline: one compiled program (module docstring)
        return _torque_energy_jit(curve, t0, t1, n)
    return _torque_energy(curve, t0, t1, n)


def _torque_energy(curve: Curve, t0: Array, t1: Array, n: int) -> Array:
    ts, w = _simpson_weights(n, t0, t1, curve)
    vectorized = getattr(curve, "angular_acceleration", None)
    if callable(vectorized):
        # A spline differentiates all its times in one pass (one compiled function per
        # spline type and shape, shared with its angular_velocity): (..., T, 3).
        acc = jnp.moveaxis(vectorized(ts), -2, 0)
    else:
        acc = jax.vmap(lambda s: angular_acceleration(curve, s))(ts)
    sq = sum(c**2 for c in split3(acc))
    return jnp.tensordot(w, sq, axes=(0, 0))


_torque_energy_jit = eqx.filter_jit(_torque_energy)


def commutativity_error(
    blend: Callable[[Array, Array], Array],
    qs: ArrayLike,
    weights: ArrayLike,
    max_orders: int = 120,
) -> Array:
    """The largest rotation angle between ``blend(qs, weights)`` and the same blend of
    the inputs in another order, ``(...)``.

    ``qs (..., N, 4)`` and ``weights (..., N)``: the orders are permutations of the
    sequence axis (−2 of ``qs``, −1 of ``weights``), applied to both together; all
    ``N!`` of them when ``N! <= max_orders`` (so up to N = 5 by default), otherwise
    ``max_orders`` seeded random ones (and the reversal). Weights are normalized to sum
    1 first (weights summing to 0 are passed as zeros). ``blend`` must accept batched
    inputs (it is vmapped over the orders). 0 for an order-free blend.
    """
    qs = as_float_array(qs, "qs")
    weights = as_float_array(weights, "weights")
    if qs.ndim < 2 or qs.shape[-1] != 4:
        raise ValueError(f"qs: expected shape (..., N, 4), got shape {qs.shape}")
    n = qs.shape[-2]
    if weights.shape[-1:] != (n,):
        raise ValueError(f"weights: expected shape (..., {n}) to match qs, got {weights.shape}")
    total = jnp.sum(weights, axis=-1, keepdims=True)
    weights = jnp.where(total == 0, 0.0, weights / jnp.where(total == 0, 1.0, total))
    if math.factorial(n) <= max_orders:
        perms = np.array(list(itertools.permutations(range(n))))
    else:
        rng = np.random.default_rng(0)
        perms = np.stack([np.arange(n), np.arange(n)[::-1]] +
                         [rng.permutation(n) for _ in range(max_orders - 2)])
    perms = jnp.asarray(perms)
    ref = _normalize(blend(qs, weights))

    def one(p):
        out = _normalize(blend(jnp.take(qs, p, axis=-2), jnp.take(weights, p, axis=-1)))
        return _distance(ref, out)

    return jnp.max(jax.vmap(one)(perms), axis=0)
