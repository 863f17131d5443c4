"""Piecewise slerp: scipy's ``Slerp`` over a sequence of keys."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rotjax._arrays import Array, ArrayLike
from rotjax._lie import _log
from rotjax._neighbors import _unflip
from rotjax._quat import _conj, _mul
from rotjax.spline._base import AbstractSpline, check_knots, keyed_exp

__all__ = ["Slerp"]


class Slerp(AbstractSpline):
    """Spherical linear interpolation between consecutive keys (Shoemake, "Animating
    rotation with quaternion curves", SIGGRAPH 1985), the simplest rotation spline and
    scipy's ``Slerp(times, rotations)``:

        q(t) = q_i ⊗ exp(u L_i),   L_i = log(q_i* ⊗ q_{i+1}),   u = (t − t_i)/h_i

    on segment ``i`` (rotation vectors; ``u`` outside ``[0, 1]`` extrapolates along the
    end arcs, where scipy raises). The keys are unflipped first, so each segment is the
    short arc. Each segment is a geodesic at constant angular velocity ``L_i/h_i`` (body
    frame), so ``ω̇ = 0`` inside segments and ``ω`` jumps at every interior knot where the
    arcs differ: the curve is continuous, its velocity is not (``continuity = 0``), and its
    torque energy ``∫|ω̇|²`` is infinite (impulses at the knots; ``rotjax audit`` says ∞).

    ``Slerp(times (K,), keys (..., K, 4))``, ``K >= 2``. Interpolating. Cost per sample:
    one ``exp`` and one product.
    """

    continuity = 0
    key_support = 2

    times: Array
    keys: Array
    arcs: Array

    def __init__(self, times: ArrayLike, keys: ArrayLike):
        times, keys = check_knots(times, keys)
        self.times = times
        self.keys, self.arcs = _fit(keys)

    @classmethod
    def first_key(cls, segment: Array, num_keys: int) -> Array:
        """Segment ``i`` depends on keys ``i`` and ``i + 1``."""
        return jnp.clip(segment, 0, num_keys - 2)

    def _segment(self, idx: Array, t: Array) -> Array:
        u = self._local(idx, t)
        q = jnp.take(self.keys, idx, axis=-2)
        return keyed_exp(q, jnp.take(self.arcs, idx, axis=-2) * u[:, None])

    def _segment_rates(self, idx: Array, t: Array) -> tuple[Array, Array, Array]:
        """Closed form: ``ω_b = L_i/h_i`` on the segment, ``ω̇_b = 0``."""
        omega = jnp.take(self.arcs, idx, axis=-2) * self._local_rate(idx)[:, None]
        return self._segment(idx, t), omega, jnp.zeros_like(omega)


@jax.jit
def _fit(keys: Array) -> tuple[Array, Array]:
    """The unflipped keys and the arcs ``L_i`` between them (one compilation per shape)."""
    keys = _unflip(keys)
    return keys, _log(_mul(_conj(keys[..., :-1, :]), keys[..., 1:, :]))
