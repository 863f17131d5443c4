"""Exponential-map splines: a Euclidean cubic spline of unwrapped rotation vectors
(Alexa's "plug the transform into Euclidean splines", with the seed's §5 neighborhood
preamble)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rotjax._arrays import Array, ArrayLike
from rotjax._kinematics import exp_rates
from rotjax._lie import _exp, _log
from rotjax._neighbors import _expmap_unwrap
from rotjax.spline._base import AbstractSpline, check_knots, gather, horner, horner_rates
from rotjax.spline._cubic import hermite, slopes

__all__ = ["ExpMapSpline"]


class ExpMapSpline(AbstractSpline):
    """``q(t) = exp(r(t))`` with ``r`` the natural cubic spline of the keys' rotation
    vectors after :func:`rotjax.expmap_unwrap` (consecutive vectors the nearest
    representatives ``n (θ + 2πk)``, so that ``r`` does not jump by 2π).

    ``ExpMapSpline(times (K,), keys (..., K, 4))``, ``K >= 2``. ``r`` is C², and ``exp``
    is smooth, so the rotation, angular velocity and angular acceleration are continuous.
    ``rotvecs (..., K, 3)`` holds the unwrapped vectors. The curve depends on the origin
    of the exponential map (it is not invariant under a common rotation of the keys), and
    its speed varies even between two keys (the seed's §2/§4 claim otherwise; see the
    audit). Differentiable in ``keys`` and ``times``.
    """

    times: Array
    rotvecs: Array
    coeffs: Array

    batch_field = "rotvecs"

    def __init__(self, times: ArrayLike, keys: ArrayLike):
        times, keys = check_knots(times, keys)
        self.times = times
        self.rotvecs, self.coeffs = _fit(times, keys)

    def _segment(self, idx: Array, t: Array) -> Array:
        return _exp(horner(gather(self.coeffs, idx), self._local(idx, t)))

    def _segment_rates(self, idx: Array, t: Array) -> tuple[Array, Array, Array]:
        """Closed form (:func:`rotjax._kinematics.exp_rates` of the cubic ``r``)."""
        r, rd, rdd = horner_rates(gather(self.coeffs, idx), self._local(idx, t),
                                  self._local_rate(idx))
        return (_exp(r), *exp_rates(r, rd, rdd))


@jax.jit
def _fit(times: Array, keys: Array) -> tuple[Array, Array]:
    """The unwrapped rotation vectors and the segments' coefficients (one compilation per
    shape)."""
    r = jnp.moveaxis(_expmap_unwrap(jnp.moveaxis(_log(keys), -2, 0)), 0, -2)
    h = jnp.diff(times)
    m = slopes(h, jnp.diff(r, axis=-2), "natural")
    return r, hermite(r[..., :-1, :], r[..., 1:, :], m[..., :-1, :], m[..., 1:, :], h)
