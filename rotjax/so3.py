"""SO(3) Lie-group helpers on rotation vectors ``r = θ n`` of shape ``(..., 3)``.

With ``K = hat(r)`` and ``θ = |r|`` (Rodrigues; e.g. Chirikjian, *Stochastic Models,
Information Theory, and Lie Groups*, vol. 2, 2012, §10.2, or Solà, Deray and Atchuthan,
"A micro Lie theory for state estimation in robotics", 2018, eqs. 143–146)::

    J_l(r)    = I + (1 − cos θ)/θ² K + (θ − sin θ)/θ³ K²
    J_l(r)⁻¹  = I − K/2 + (1/θ² − cot(θ/2)/(2θ)) K²
    J_r(r)    = J_l(−r),   J_r(r)⁻¹ = J_l(−r)⁻¹

so that ``exp(r + δ) ≈ exp(J_l(r) δ) ⊗ exp(r) ≈ exp(r) ⊗ exp(J_r(r) δ)`` and, for a curve
``exp(r(t))``, ``ω_space = J_l(r) ṙ`` and ``ω_body = J_r(r) ṙ``. ``K² = r rᵀ − θ² I`` keeps
everything component-wise. Near θ = 0 the coefficients use their Taylor series in θ²
(double where), so values and all derivatives are finite at the identity.

``J_l`` is singular at θ = 2π k (k ≥ 1), where ``J_l⁻¹`` does not exist; there the
inverse returns large finite values instead of inf (the ``sin(θ/2)`` in ``cot`` is kept
away from 0).
"""

from __future__ import annotations

import jax.numpy as jnp

from rotjax._arrays import (
    Array,
    ArrayLike,
    check_last,
    check_matrix,
    compiled,
    split3,
    stack,
    stack_matrix,
)
from rotjax._dtypes import accept_sixteen_bit
from rotjax._lie import _jacobian

__all__ = [
    "hat",
    "vee",
    "left_jacobian",
    "right_jacobian",
    "left_jacobian_inverse",
    "right_jacobian_inverse",
]


def hat(v: ArrayLike) -> Array:
    """The skew-symmetric matrix ``(..., 3, 3)`` with ``hat(v) @ u == cross(v, u)``."""
    return compiled(_hat)(check_last(v, 3, "v"))


def _hat(v: Array) -> Array:
    x, y, z = split3(v)
    zero = jnp.zeros_like(x)
    return stack_matrix(((zero, -z, y), (z, zero, -x), (-y, x, zero)))


def vee(m: ArrayLike) -> Array:
    """The inverse of :func:`hat`: ``(m21, m02, m10)`` of ``(..., 3, 3)``; for a matrix
    that is not skew-symmetric, the vector of its skew part ``(m − mᵀ)/2``."""
    return compiled(_vee)(check_matrix(m, "m"))


def _vee(m: Array) -> Array:
    return stack(
        0.5 * (m[..., 2, 1] - m[..., 1, 2]),
        0.5 * (m[..., 0, 2] - m[..., 2, 0]),
        0.5 * (m[..., 1, 0] - m[..., 0, 1]),
    )


_JACOBIAN_FLAGS = ("inverse", "sign")


def left_jacobian(r: ArrayLike) -> Array:
    """``J_l(r)`` ``(..., 3, 3)``: ``exp(r + δ) ≈ exp(J_l(r) δ) ⊗ exp(r)``."""
    return compiled(_jacobian, _JACOBIAN_FLAGS)(check_last(r, 3, "r"), inverse=False, sign=1.0)


def right_jacobian(r: ArrayLike) -> Array:
    """``J_r(r) = J_l(−r)`` ``(..., 3, 3)``: ``exp(r + δ) ≈ exp(r) ⊗ exp(J_r(r) δ)``."""
    return compiled(_jacobian, _JACOBIAN_FLAGS)(check_last(r, 3, "r"), inverse=False, sign=-1.0)


def left_jacobian_inverse(r: ArrayLike) -> Array:
    """``J_l(r)⁻¹`` ``(..., 3, 3)``; exact for θ < 2π (see the module docstring)."""
    return compiled(_jacobian, _JACOBIAN_FLAGS)(check_last(r, 3, "r"), inverse=True, sign=1.0)


def right_jacobian_inverse(r: ArrayLike) -> Array:
    """``J_r(r)⁻¹ = J_l(−r)⁻¹`` ``(..., 3, 3)``; exact for θ < 2π."""
    return compiled(_jacobian, _JACOBIAN_FLAGS)(check_last(r, 3, "r"), inverse=True, sign=-1.0)


# bfloat16 and float16 compute in float32 (rotjax._dtypes)
accept_sixteen_bit(globals(), __all__)
