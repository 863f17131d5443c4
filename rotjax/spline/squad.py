"""Shoemake's squad, with inner control points for non-uniform knots."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rotjax._arrays import Array, ArrayLike, cross3
from rotjax._kinematics import exp_rates
from rotjax._lie import _coefficients, _curvature, _exp, _log, _right_jacobian_apply, _slopes
from rotjax._neighbors import _unflip
from rotjax._quat import _conj, _mul, _rotate
from rotjax.spline._base import AbstractSpline, check_knots, keyed_exp

__all__ = ["Squad"]


_barrier = jax.lax.optimization_barrier


def _scale(v: Array, s: Array) -> Array:
    return v * s[:, None]


class Squad(AbstractSpline):
    """Spherical quadrangle interpolation (Shoemake, "Animating rotation with quaternion
    curves", SIGGRAPH 1985; squad form from Shoemake's 1987 course notes):

        squad(u) = slerp(slerp(q_i, q_{i+1}, u), slerp(s_i, s_{i+1}, u), 2u(1 − u))

    on segment ``i`` with ``u = (t − t_i)/h_i``, every slerp written ``a ⊗ exp(u log(a* ⊗ b))``
    (rotation vectors, so that ``u`` outside ``[0, 1]`` extrapolates along the same arcs).

    Inner points for any spacing (a derivation, not Shoemake's uniform rule). With
    ``L_i = log(q_i* ⊗ q_{i+1})`` and ``s_j = q_j ⊗ exp(a_j)``, the weight ``2u(1 − u)``
    vanishes at both ends, so the body velocity at ``u = 0`` is ``(L_i + 2 a_i)/h_i`` and at
    ``u = 1`` is ``(L_i − 2 a_{i+1})/h_i`` exactly (the slerp ``q_i exp(u L_i)`` has the
    constant body velocity ``L_i``). Equal velocities on both sides of knot ``j`` give

        a_j = (h_j L_{j−1} − h_{j−1} L_j) / (2 (h_{j−1} + h_j)),

    which for ``h_{j−1} = h_j`` is Shoemake's ``a_j = −(log(q_j* q_{j+1}) + log(q_j* q_{j−1}))/4``
    (in rotation-vector units; his quaternion logs are half of these). At the ends
    ``a_0 = a_{K−1} = 0``. The keys are unflipped first, so each ``L_i`` is the short arc.

    ``Squad(times (K,), keys (..., K, 4))``, ``K >= 2``. Interpolating, with continuous
    angular velocity at the knots (the angular acceleration jumps). ``inner (..., K, 4)``
    holds the ``s_j``. Cost per sample: three ``exp`` and one ``log``.
    """

    continuity = 1
    key_support = 4

    times: Array
    keys: Array
    inner: Array
    arcs: Array
    inner_arcs: Array

    def __init__(self, times: ArrayLike, keys: ArrayLike):
        times, keys = check_knots(times, keys)
        self.times = times
        self.keys, self.inner, self.arcs, self.inner_arcs = _fit(times, keys)

    def _outer(self, idx: Array, u: Array) -> tuple[Array, Array, Array]:
        """``(a, d, arcs)``: the outer slerp ``a = q_i ⊗ exp(u L_i)``, ``d = a* ⊗ b`` with
        ``b = s_i ⊗ exp(u M_i)``, and ``arcs (..., T, 2, 3)`` the ``L_i`` and ``M_i``."""
        q = jnp.take(self.keys, idx, axis=-2)
        s = jnp.take(self.inner, idx, axis=-2)
        # The two outer slerps' exponentials in one call (as CumulativeBSpline's three):
        # one copy of the exponential's code in the program instead of two. The
        # exponentials, ``a`` and ``d`` pass optimization barriers (materialized once):
        # fused into their consumers, each component of a product recomputed them (300
        # tracks × 100 keys at 1 000 times, float32, alternated in one process: 55–72 ms a
        # call without the barriers, 25–32 ms with them and :func:`keyed_exp`).
        arcs = jnp.stack([jnp.take(self.arcs, idx, axis=-2),
                          jnp.take(self.inner_arcs, idx, axis=-2)], axis=-2)  # (..., T, 2, 3)
        e = _barrier(_exp(arcs * u[:, None, None]))
        a = _barrier(_mul(q, e[..., 0, :]))
        return a, _barrier(_mul(_conj(a), _mul(s, e[..., 1, :]))), arcs

    def _segment(self, idx: Array, t: Array) -> Array:
        u = self._local(idx, t)
        a, d, _ = self._outer(idx, u)
        w = 2.0 * u * (1.0 - u)
        return keyed_exp(a, _scale(_log(d), w))

    def _segment_rates(self, idx: Array, t: Array) -> tuple[Array, Array, Array]:
        """Closed form, a derivation. With ``u̇ = 1/h_i``, ``a = q_i ⊗ exp(u L_i)`` and
        ``b = s_i ⊗ exp(u M_i)`` (``M_i = log(s_i* ⊗ s_{i+1})``) turn at the constant body
        rates ``ω_a = L_i u̇`` and ``ω_b = M_i u̇``; ``d = a* ⊗ b`` at ``ω_d = ω_b − R(d)ᵀ
        ω_a``, whose derivative (``d/dt R(d)ᵀ = −[ω_d]× R(d)ᵀ``) is ``ω̇_d = ω_d × ω_b``. For
        ``ℓ = log d``, ``ω_d = J_r(ℓ) ℓ̇`` gives ``ℓ̇ = J_r(ℓ)⁻¹ ω_d`` and ``ℓ̈ = J_r(ℓ)⁻¹
        (ω̇_d − (∂J_r(ℓ)[ℓ̇]) ℓ̇)``. The curve is ``a ⊗ c``, ``c = exp(r)``, ``r = g ℓ``,
        ``g = 2u(1 − u)``, so ``ṙ = ġ ℓ + g ℓ̇``, ``r̈ = g̈ ℓ + 2 ġ ℓ̇ + g ℓ̈``, ``(ω_c,
        ω̇_c)`` by :func:`rotjax._kinematics.exp_rates`, and ``ω = R(c)ᵀ ω_a + ω_c``,
        ``ω̇ = ω̇_c − ω_c × R(c)ᵀ ω_a``. Valid where ``log d`` is continuous (``d`` away
        from a half turn)."""
        u, rate = self._local(idx, t), self._local_rate(idx)
        a, d, arcs = self._outer(idx, u)
        wa, wb = arcs[..., 0, :] * rate[:, None], arcs[..., 1, :] * rate[:, None]
        wd = wb - _rotate(_conj(d), wa)
        ell = _log(d)
        inv = _coefficients(ell, True)
        ld = _right_jacobian_apply(ell, wd, coefficients=inv)
        ldd = _right_jacobian_apply(ell, cross3(wd, wb) - _curvature(ell, ld, _slopes(ell)),
                                    coefficients=inv)
        g, gd, gdd = 2.0 * u * (1.0 - u), (2.0 - 4.0 * u) * rate, -4.0 * rate * rate
        g, gd, gdd = g[:, None], gd[:, None], gdd[:, None]
        r = g * ell
        wc, ac = exp_rates(r, gd * ell + g * ld, gdd * ell + 2.0 * gd * ld + g * ldd)
        c = _exp(r)
        back = _rotate(_conj(c), wa)
        return _mul(a, c), back + wc, ac - cross3(wc, back)


@jax.jit
def _fit(times: Array, keys: Array) -> tuple[Array, Array, Array, Array]:
    """The unflipped keys, the inner points and the arcs between keys and between inner
    points (one compilation per shape)."""
    keys = _unflip(keys)
    h = jnp.diff(times)
    arcs = _log(_mul(_conj(keys[..., :-1, :]), keys[..., 1:, :]))  # L_i (..., K−1, 3)
    h0, h1 = h[:-1, None], h[1:, None]
    a = (h1 * arcs[..., :-1, :] - h0 * arcs[..., 1:, :]) / (2.0 * (h0 + h1))
    zero = jnp.zeros_like(arcs[..., :1, :])
    a = jnp.concatenate([zero, a, zero], axis=-2)
    inner = _mul(keys, _exp(a))
    return keys, inner, arcs, _log(_mul(_conj(inner[..., :-1, :]), inner[..., 1:, :]))
