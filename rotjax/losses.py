"""Losses between rotations for training: :func:`geodesic_loss` and :func:`chordal_loss`.

Both take quaternions ``p, q (..., 4)`` (any non-zero scale, either sign; shapes
broadcast) and return ``(...)`` in their dtype, with finite derivatives everywhere. With
``θ`` the angle of ``p* ⊗ q``:

    geodesic_loss = θ ∈ [0, π]
    chordal_loss  = ‖R_p − R_q‖_F² = 2 tr(I − R_pᵀ R_q) = 8 (1 − (p̂·q̂)²) = 4 (1 − cos θ)

(the chordal distance of Hartley, Trumpf, Dai and Li, "Rotation averaging", IJCV 103,
2013, squared. Derivation: ``‖A − B‖² = tr AᵀA + tr BᵀB − 2 tr AᵀB = 6 − 2 tr R(p* ⊗ q)``,
and ``tr R = 1 + 2 cos θ = 4w² − 1`` with ``w = w(p* ⊗ q) = p̂·q̂``).

Which to pick: the geodesic loss is the angle itself, so its gradient has the same size
(1 per radian) at every error, like an L1 loss: large errors do not dominate and small
ones keep a useful signal. It is a cone at ``θ = 0`` (and at ``π``), where it has no
derivative; where ``p* ⊗ q`` is exactly the identity (or exactly a half turn) it returns
the zero subgradient, as :func:`rotjax.distance` does. Where rounding leaves a vector
part of a few ulps (``p`` equal to ``q`` up to rounding, and even ``p = q``: the
product's rounding left up to 3e-8 in float32 on random unit quaternions), it returns
the gradient of that tiny angle, of the same size as everywhere else: still a
subgradient of the cone, so descent stays stable. The chordal loss is smooth
everywhere: it behaves like ``θ²`` near the target (gradient ``→ 0`` as ``θ → 0``, no
cone; what Gauss–Newton and averaging methods assume) and saturates at ``8`` for
``θ = π`` (gradient 0 there too), so it weights small errors less and never explodes.
"""

from __future__ import annotations

from rotjax._arrays import Array, ArrayLike, check_pair, compiled
from rotjax._dtypes import accept_sixteen_bit
from rotjax._quat import _dot, _normalize
from rotjax.quaternion import distance

__all__ = ["geodesic_loss", "chordal_loss"]


def geodesic_loss(p: ArrayLike, q: ArrayLike) -> Array:
    """The geodesic angle ``θ ∈ [0, π]`` between the rotations ``p`` and ``q`` ``(..., 4)``:
    :func:`rotjax.distance` (``2·atan2(|vec(p* ⊗ q)|, |w(p* ⊗ q)|)``). Gradient of size 1
    per radian wherever ``0 < θ < π``; at ``θ = 0`` and ``θ = π`` (cones) a subgradient, zero
    where ``p* ⊗ q`` is exact (module docstring)."""
    return distance(p, q)


def chordal_loss(p: ArrayLike, q: ArrayLike) -> Array:
    """``‖R_p − R_q‖_F² = 8 (1 − (p̂·q̂)²) = 4 (1 − cos θ)`` ``(...)`` for ``p, q (..., 4)``
    (``p̂ = p/|p|``; a zero quaternion reads as the identity, as in
    :func:`rotjax.normalize`). Smooth everywhere, zero gradient at ``θ = 0`` and ``π``
    (module docstring)."""
    return compiled(_chordal)(*check_pair(p, q, "p", "q", 4, 4))


def _chordal(p: Array, q: Array) -> Array:
    c = _dot(_normalize(p), _normalize(q))
    return 8.0 * (1.0 - c * c)


# bfloat16 and float16 compute in float32 (rotjax._dtypes)
accept_sixteen_bit(globals(), __all__)
