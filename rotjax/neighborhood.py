"""Neighborhood operators: choosing among the representatives of a rotation.

A rotation has two unit quaternions, ``q`` and ``−q``, and infinitely many rotation
vectors, ``n(θ + 2πk)``. Interpolating or blending between representatives picks a path;
these operators pick the representatives (the seed's "neighborhood preamble", §5, §7 and
Appendix B).
"""

from __future__ import annotations

import jax.numpy as jnp

from rotjax._arrays import Array, ArrayLike, broadcast_batch, check_last, split4

__all__ = ["align"]


def _align(q: Array, ref: Array) -> Array:
    qw, qx, qy, qz = split4(q)
    rw, rx, ry, rz = split4(ref)
    d = qw * rw + qx * rx + qy * ry + qz * rz
    return q * jnp.where(d < 0, -1.0, 1.0).astype(q.dtype)[..., None]


def align(q: ArrayLike, ref: ArrayLike) -> Array:
    """``q`` or ``−q``, whichever lies in ``ref``'s hemisphere (``dot(result, ref) >= 0``;
    a tie, ``dot = 0``, keeps ``q``). Shapes ``(..., 4)`` broadcast to ``(..., 4)``.

    The sign flip is piecewise constant, so the derivative is that of ``±q``.
    """
    q = check_last(q, 4, "q")
    ref = check_last(ref, 4, "ref")
    broadcast_batch(("q", q.shape[:-1]), ("ref", ref.shape[:-1]))
    return _align(q, ref)
