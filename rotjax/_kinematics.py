"""Angular velocity and acceleration kernels, implemented once for :mod:`rotjax.measure`
and the splines (private).

Body angular velocity ``ω_b = 2 vec(q* ⊗ q̇)``, space ``ω_s = 2 vec(q̇ ⊗ q*) = R(q) ω_b``
(docs/conventions.md). :func:`velocity` and :func:`rates` (``(q, ω, ω̇)``) differentiate any curve
``t ↦ (..., 4)`` by ``jax.jvp`` with a tangent of ones, one forward pass per order: at a
scalar ``t``, or at all times of an array ``t`` at once when each output depends on its
own time only (a spline). ``ω̇_s = R ω̇_b`` since
``d/dt (R ω_b) = R (ω_b × ω_b + ω̇_b)``.

:func:`normalized_rates` and :func:`exp_rates` are the closed forms of ``(ω_b, ω̇_b)``
for the two curve shapes most splines are made of, ``p(t)/|p(t)|`` and ``q₀ ⊗ exp(r(t))``,
given the derivatives of ``p`` or ``r`` (each spline class composes them in its
``_segment_rates``): the same values as the nested forward passes, in
a program 0.3 to 0.8 of their size (which every further derivative, such as
:func:`rotjax.fit.fit_spline`'s linearization of its gyro and smoothing terms,
differentiates again).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from rotjax._arrays import Array
from rotjax._lie import _coefficients, _curvature, _right_jacobian_apply, _slopes
from rotjax._quat import _conj, _dot, _mul

FRAMES = ("body", "space")


def _check_frame(frame: object) -> None:
    """Raise ValueError unless ``frame`` is ``"body"`` or ``"space"``."""
    if frame not in FRAMES:
        raise ValueError(f"frame: expected 'body' or 'space', got {frame!r}")


def _omega(q: Array, qdot: Array, frame: str) -> Array:
    prod = _mul(_conj(q), qdot) if frame == "body" else _mul(qdot, _conj(q))
    return 2.0 * prod[..., 1:]


def _q_and_omega(curve: Callable[[Array], Array], t: Array, frame: str) -> tuple[Array, Array]:
    q, qdot = jax.jvp(curve, (t,), (jnp.ones_like(t),))
    return q, _omega(q, qdot, frame)


def velocity(curve: Callable[[Array], Array], t: Array, frame: str = "body") -> Array:
    """``ω`` of ``curve`` at ``t`` (one forward pass; a tangent of ones, so for an array
    ``t`` the curve's outputs must depend on their own time only)."""
    return _q_and_omega(curve, t, frame)[1]


def rates(
    curve: Callable[[Array], Array], t: Array, frame: str = "body"
) -> tuple[Array, Array, Array]:
    """``(q, ω, ω̇)`` of ``curve`` at ``t`` in ``frame``, by two nested forward passes (the
    same condition on an array ``t`` as :func:`velocity`)."""
    (q, w), (_, wdot) = jax.jvp(
        lambda s: _q_and_omega(curve, s, frame), (t,), (jnp.ones_like(t),)
    )
    return q, w, wdot


def normalized_rates(p: Array, pd: Array, pdd: Array) -> tuple[Array, Array]:
    """Body ``(ω, ω̇)`` of ``q = p/|p|`` from ``p, ṗ, p̈ (..., 4)``. A derivation: ``q̇ =
    ṗ/|p| − p (d|p|/dt)/|p|²``, and ``q* ⊗ p = |p|`` is real, so ``ω = 2 vec(q* ⊗ q̇) =
    2 vec(p* ⊗ ṗ)/|p|²``; differentiating, ``ṗ* ⊗ ṗ = |ṗ|²`` is real too, so ``ω̇ =
    2 vec(p* ⊗ p̈)/|p|² − ω · 2(p·ṗ)/|p|²``. Both are 0 where ``p = 0`` (as the derivative
    of :func:`rotjax._quat._normalize` there)."""
    n2 = _dot(p, p)
    ok = n2 > 0
    inv = jnp.where(ok, 1.0 / jnp.where(ok, n2, 1.0), 0.0)[..., None]
    pc = _conj(p)
    omega = 2.0 * _mul(pc, pd)[..., 1:] * inv
    return omega, 2.0 * _mul(pc, pdd)[..., 1:] * inv - omega * (2.0 * _dot(p, pd)[..., None] * inv)


def exp_rates(r: Array, rd: Array, rdd: Array) -> tuple[Array, Array]:
    """Body ``(ω, ω̇)`` of ``q = q₀ ⊗ exp(r)`` (``q₀`` constant) from ``r, ṙ, r̈ (..., 3)``:
    ``ω = J_r(r) ṙ`` (:func:`rotjax._lie._right_jacobian_apply`) and
    ``ω̇ = J_r(r) r̈ + (∂J_r(r)[ṙ]) ṙ`` (:func:`rotjax._lie._curvature`)."""
    c = _coefficients(r, False)
    return (_right_jacobian_apply(r, rd, coefficients=c),
            _right_jacobian_apply(r, rdd, coefficients=c) + _curvature(r, rd, _slopes(r)))
