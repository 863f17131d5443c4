"""Quaternion-linear Catmull–Rom splines (the production method the seed's §6 describes:
"treat quaternions as linear")."""

from __future__ import annotations

import jax.numpy as jnp

from rotjax._arrays import Array
from rotjax.spline._base import AbstractQuaternionCubic

__all__ = ["CatmullRom"]


def catmull_rom_slopes(times: Array, keys: Array) -> Array:
    """Knot tangents ``(..., K, n)`` from the actual spacing: at an interior knot the
    derivative of the parabola through the three neighbouring keys,
    ``m_i = (h_i d_{i−1} + h_{i−1} d_i) / (h_{i−1} + h_i)`` with ``d_i = (y_{i+1} − y_i)/h_i``
    (second-order accurate on any spacing; the uniform Catmull–Rom tangent
    ``(y_{i+1} − y_{i−1}) / 2h`` when ``h_{i−1} = h_i``), and one-sided ``d_0``, ``d_{K−2}``
    at the ends."""
    h = jnp.diff(times)
    d = jnp.diff(keys, axis=-2) / h[:, None]
    if keys.shape[-2] == 2:
        return jnp.concatenate([d, d], axis=-2)
    h0, h1 = h[:-1, None], h[1:, None]
    inner = (h1 * d[..., :-1, :] + h0 * d[..., 1:, :]) / (h0 + h1)
    return jnp.concatenate([d[..., :1, :], inner, d[..., -1:, :]], axis=-2)


class CatmullRom(AbstractQuaternionCubic):
    """Quaternion-linear Catmull–Rom spline: keys unflipped (consecutive dots ``>= 0``),
    a cubic Hermite interpolant on R⁴ with the tangents of :func:`catmull_rom_slopes`,
    normalized.

    ``CatmullRom(times (K,), keys (..., K, 4))``, ``K >= 2`` (two keys give nlerp).
    Interpolating; the R⁴ curve is C¹, so the rotation and its angular velocity are
    continuous at the knots (the angular acceleration is not). Cost per sample: one cubic
    on R⁴ and a normalization. Differentiable in ``keys`` and ``times``.
    """

    continuity = 1
    key_support = 4

    @staticmethod
    def tangents(times: Array, keys: Array) -> Array:
        return catmull_rom_slopes(times, keys)
