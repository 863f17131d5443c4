r"""Rigid transforms as unit dual quaternions.

A dual quaternion ``q̂ = r + ε d`` is a pair of quaternions joined by a dual unit ``ε``
that commutes with everything and has ``ε² = 0``: Clifford's biquaternions ("Preliminary
sketch of biquaternions", Proc. London Math. Soc. 4, 1873, pp. 381–395), which Study
made the algebra of rigid motions ("Von den Bewegungen und Umlegungen", Math. Ann. 39,
1891). rotjax keeps one as an ``(..., 8)`` array: the real part ``r = (w, x, y, z)``,
then the dual part ``d = (w, x, y, z)``. Both are scalar first and use the Hamilton
product (docs/conventions.md). Leading dimensions broadcast, and results keep the inputs'
dtype.

The algebra follows from ``ε² = 0``::

    product      (a_r + ε a_d) ⊗ (b_r + ε b_d) = a_r ⊗ b_r + ε (a_r ⊗ b_d + a_d ⊗ b_r)
    conjugate    q̂* = r* + ε d*            (the quaternion conjugate of both parts)
    norm         q̂ ⊗ q̂* = |r|² + ε 2 (r·d)  (a dual number)
    unit         |r| = 1 and r·d = 0        (then q̂⁻¹ = q̂*)

**The rigid transform** ``x ↦ rotate(q, x) + t`` (the rotation first, then the
translation; rotations are active, as in :func:`rotjax.rotate`) is the unit dual
quaternion with::

    r = q,   d = ½ (0, t) ⊗ q,   so that   t = 2 vec(d ⊗ r*).

The product composes transforms: ``multiply(a, b)`` applies ``b`` first, then ``a``, and
``as_matrix(multiply(a, b)) == as_matrix(a) @ as_matrix(b)``. ``q̂`` and ``−q̂`` are the
same transform (the double cover of SO(3), carried over).

**Non-unit input.** The functions that read a transform off a dual quaternion
(:func:`as_rigid`, :func:`as_matrix`, :func:`transform`) use the rotation ``r/|r|`` and
the translation ``t = 2 vec(d ⊗ r*)/|r|²``, the transform of :func:`normalize`'s result.
That pair does not change when ``q̂`` is multiplied by a dual number ``ρ₀ + ε ρ₁`` with
``ρ₀ ≠ 0``. A zero real part reads as the identity. The constructors return unit dual quaternions
(:func:`from_rigid` normalizes ``q``), and so do :func:`normalize`, :func:`blend` and
:func:`sclerp`. :func:`multiply`, :func:`conjugate` and :func:`inverse` are plain algebra
and return what the algebra gives.

**ScLERP** (:func:`sclerp`), ``q̂0 ⊗ (q̂0* ⊗ q̂1)^τ``, is evaluated through the exponential
map of SE(3). This is a derivation, checked in tests/test_dualquat.py. Write the relative
transform ``q̂0* ⊗ q̂1`` as ``(r, ½ (0, t) ⊗ r)``, with rotation vector ``ω = log r``
(``θ = |ω| ∈ [0, π]`` after the shortest-path flip). It is the exponential of the twist
``(ω, v)`` with ``v = J_l(ω)⁻¹ t``, where ``J_l`` is the left Jacobian of SO(3)
(:mod:`rotjax.so3`); the translation of ``exp(ω, v)`` is ``J_l(ω) v``. Its ``τ``-th power
is the exponential of ``τ (ω, v)``::

    (q̂0* ⊗ q̂1)^τ = (exp(τω), ½ (0, t_τ) ⊗ exp(τω)),   t_τ = J_l(τω) τ v.

``J_l`` fixes the axis ``n = ω/θ``, so the translation along the axis, ``t·n``, scales by
``τ``, and so does the angle ``θ``. The screw axis, a line in space, is the same for every
``τ``: on a screw motion the formula is exact. ``J_l`` and ``J_l⁻¹`` are
``I + a K + b K²`` with ``K = hat(ω)``. Near ``θ = 0`` their coefficients switch to
Taylor series behind the "double where" (:mod:`rotjax._lie`), so pure translations
(``θ = 0``, where ``t_τ = τ t``) and identical inputs have finite values and gradients.

The array work of :func:`blend` and :func:`sclerp` is one jitted implementation each, so
that eager calls compile once per shape. Every function works under ``jit``, ``vmap`` and
``grad``. Errors name the argument, what it got and what was expected. Wrong trailing
shapes, batch shapes that do not broadcast, and bad weights or axes raise ValueError, also
under ``jit`` (shapes are static). Non-numeric input raises TypeError. Non-finite entries
raise ValueError on concrete (non-traced) inputs. Under ``jit`` the values cannot be
checked, and :func:`rotjax.checking` adds the finiteness check at run time instead.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from rotjax import conversions
from rotjax._arrays import (
    Array,
    ArrayLike,
    as_float_array,
    broadcast_batch,
    check_finite,
    check_last,
    compiled,
    cross3,
    promote,
    safe_div,
    split3,
    stack,
)
from rotjax._dtypes import accept_sixteen_bit
from rotjax._lie import _coefficients, _exp, _log
from rotjax._quat import _conj, _dot, _mul, _normalize, _rigid_rows, _rotate
from rotjax._sequence import Layout, check_sequence

__all__ = [
    "from_rigid",
    "as_rigid",
    "from_matrix",
    "as_matrix",
    "multiply",
    "conjugate",
    "inverse",
    "normalize",
    "transform",
    "blend",
    "sclerp",
]

_DQ = "a dual quaternion: real part (w, x, y, z), then dual part (w, x, y, z)"


# ------------------------------------------------------------------ input handling


def _check_dq(dq: ArrayLike, name: str) -> Array:
    dq = check_last(dq, 8, name, _DQ)
    check_finite(dq, name)
    return dq


def _check_vec(v: ArrayLike, n: int, name: str, what: str) -> Array:
    v = check_last(v, n, name, what)
    check_finite(v, name)
    return v


# ------------------------------------------------------------------ kernels (private)


def _parts(dq: Array) -> tuple[Array, Array]:
    """``(real, dual)``, each ``(..., 4)``. One split, whose transpose (in a gradient) is
    one concatenate."""
    real, dual = jnp.split(dq, 2, axis=-1)
    return real, dual


def _join(real: Array, dual: Array) -> Array:
    real, dual = jnp.broadcast_arrays(real, dual)
    return jnp.concatenate([real, dual], axis=-1)


def _pure(v: Array) -> Array:
    """The pure quaternion ``(0, v)`` of ``v (..., 3)``."""
    x, y, z = split3(v)
    return stack(jnp.zeros_like(x), x, y, z)


def _from_rigid(q: Array, t: Array) -> Array:
    r = _normalize(q)
    return _join(r, 0.5 * _mul(_pure(t), r))


def _unit_real(real: Array) -> tuple[Array, Array]:
    """``(u, 1/|r|)``: ``u = r/|r|`` (:func:`rotjax.normalize`'s rule, so that 0 maps to
    the identity), and ``1/|r|`` with ``|r| = u·r``, which is 0 where ``r = 0``."""
    u = _normalize(real)
    return u, safe_div(jnp.ones_like(real[..., 0]), _dot(u, real))


def _rigid(dq: Array) -> tuple[Array, Array]:
    """``(u, t)``: rotation ``u = r/|r|`` and translation ``t = 2 vec(d ⊗ r*)/|r|²``,
    computed as ``(2/|r|) vec((d/|r|) ⊗ u*)`` (module docstring, "non-unit input")."""
    real, dual = _parts(dq)
    u, inv = _unit_real(real)
    t = (2.0 * inv)[..., None] * _mul(dual, _conj(u))[..., 1:]
    return u, t


def _normalize_dq(dq: Array) -> Array:
    # q̂/‖q̂‖ with the dual norm ‖q̂‖ = |r| + ε (r·d)/|r|: (r + εd)(1/|r| − ε (r·d)/|r|³)
    # = u + ε (d/|r| − u (u·d/|r|)), with u = r/|r|.
    real, dual = _parts(dq)
    u, inv = _unit_real(real)
    d = dual * inv[..., None]
    return _join(u, d - u * _dot(u, d)[..., None])


def _mul_dq(a: Array, b: Array) -> Array:
    ar, ad = _parts(a)
    br, bd = _parts(b)
    return _join(_mul(ar, br), _mul(ar, bd) + _mul(ad, br))


def _conj_dq(dq: Array) -> Array:
    real, dual = _parts(dq)
    return _join(_conj(real), _conj(dual))


def _inverse_dq(dq: Array) -> Array:
    # (r + εd)⁻¹ = r⁻¹ − ε r⁻¹ ⊗ d ⊗ r⁻¹, with r⁻¹ = r*/|r|² (0 where r = 0).
    real, dual = _parts(dq)
    ri = _conj(real) * safe_div(jnp.ones_like(real[..., 0]), _dot(real, real))[..., None]
    return _join(ri, -_mul(ri, _mul(dual, ri)))


def _jacobian_apply(omega: Array, a: Array, b: Array, v: Array) -> Array:
    """``(I + a K + b K²) v`` with ``K = hat(ω)``, as ``v + a ω × v + b ω × (ω × v)``."""
    k = cross3(omega, v)
    return v + a[..., None] * k + b[..., None] * cross3(omega, k)


# ---------------------------------------------------------------------- conversions


def from_rigid(q: ArrayLike, t: ArrayLike) -> Array:
    """The unit dual quaternion ``(..., 8)`` of the rigid transform ``x ↦ rotate(q, x) + t``.

    The real part is ``q/|q|``, normalized like :func:`rotjax.normalize` (the zero
    quaternion becomes the identity). The dual part is ``½ (0, t) ⊗ q/|q|``, so the
    result is always unit. Shapes: ``q (..., 4)``, a rotation; ``t (..., 3)``, a
    translation. Their batch shapes broadcast.
    """
    q = _check_vec(q, 4, "q", "a rotation quaternion (w, x, y, z)")
    t = _check_vec(t, 3, "t", "a translation")
    broadcast_batch(("q", q.shape[:-1]), ("t", t.shape[:-1]))
    q, t = promote(q, t)
    return compiled(_from_rigid)(q, t)


def as_rigid(dq: ArrayLike) -> tuple[Array, Array]:
    """``(q (..., 4), t (..., 3))``: the rotation and translation of ``dq (..., 8)``, with
    ``dq`` the transform ``x ↦ rotate(q, x) + t``.

    ``q = r/|r|`` and ``t = 2 vec(d ⊗ r*)/|r|²``. For a unit dual quaternion this is
    ``t = 2 vec(d ⊗ r*)``. For any other one it is the transform of :func:`normalize`'s
    result, because the real part is normalized first. A zero real part gives the
    identity rotation and ``t = 0``. ``q`` keeps the sign of ``r`` (it is not
    canonicalized).
    """
    return compiled(_rigid)(_check_dq(dq, "dq"))


def from_matrix(m: ArrayLike) -> Array:
    """The unit dual quaternion ``(..., 8)`` of a rigid 4×4 matrix ``m (..., 4, 4)``,
    ``[[R, t], [0, 0, 0, 1]]``.

    ``R`` goes through :func:`rotjax.from_matrix` (Shepperd's method) and the result is
    normalized. A block that is not a rotation gives a nearby rotation, as that function
    does. The last row is not read. Inverse of :func:`as_matrix` (up to the sign of the
    dual quaternion).
    """
    m = as_float_array(m, "m")
    if m.ndim < 2 or m.shape[-2:] != (4, 4):
        raise ValueError(
            f"m: expected shape (..., 4, 4) (rigid transform matrices [[R, t], [0, 1]]), "
            f"got shape {m.shape}"
        )
    check_finite(m, "m")
    return compiled(_from_matrix_dq)(m)


def _from_matrix_dq(m: Array) -> Array:
    return _from_rigid(conversions.from_matrix(m[..., :3, :3]), m[..., :3, 3])


def as_matrix(dq: ArrayLike) -> Array:
    """The rigid 4×4 matrices ``(..., 4, 4)`` ``[[R, t], [0, 0, 0, 1]]`` of ``dq (..., 8)``.

    ``R = rotjax.as_matrix(q)`` and ``t``, with ``(q, t) = as_rigid(dq)`` (non-unit ``dq``
    is read as in :func:`as_rigid`). So ``as_matrix(dq) @ [x, 1] == [transform(dq, x), 1]``.
    """
    return compiled(_as_matrix_dq)(_check_dq(dq, "dq"))


def _as_matrix_dq(dq: Array) -> Array:
    u, t = _rigid(dq)
    top = _rigid_rows(u, t)
    bottom = jnp.broadcast_to(jnp.asarray([0.0, 0.0, 0.0, 1.0], top.dtype), top.shape[:-2] + (1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


# -------------------------------------------------------------------------- algebra


def multiply(a: ArrayLike, b: ArrayLike) -> Array:
    """The dual quaternion product ``a ⊗ b``: the transform that applies ``b`` first,
    then ``a``.

    ``(a_r ⊗ b_r, a_r ⊗ b_d + a_d ⊗ b_r)``. Shapes ``(..., 8)`` broadcast to ``(..., 8)``.
    ``as_matrix(multiply(a, b)) == as_matrix(a) @ as_matrix(b)``. A product of unit dual
    quaternions is unit up to rounding; :func:`normalize` removes the drift of a long
    chain.
    """
    a = _check_dq(a, "a")
    b = _check_dq(b, "b")
    broadcast_batch(("a", a.shape[:-1]), ("b", b.shape[:-1]))
    a, b = promote(a, b)
    return compiled(_mul_dq)(a, b)


def conjugate(dq: ArrayLike) -> Array:
    """``r* + ε d*``: the quaternion conjugate of both parts, shape ``(..., 8)``.

    For a unit dual quaternion this is the inverse (:func:`inverse`). Of the three
    conjugations of dual quaternions, this is the one with ``q̂ ⊗ q̂* = |r|² + ε 2 (r·d)``.
    The other two also negate ``ε`` (``r − ε d`` and ``r* − ε d*``).
    """
    return compiled(_conj_dq)(_check_dq(dq, "dq"))


def inverse(dq: ArrayLike) -> Array:
    """The inverse rigid transform: ``q̂⁻¹ = r⁻¹ − ε r⁻¹ ⊗ d ⊗ r⁻¹`` with ``r⁻¹ = r*/|r|²``.

    It is the multiplicative inverse, so ``multiply(dq, inverse(dq))`` is the identity
    ``(1, 0, 0, 0, 0, 0, 0, 0)`` for any ``dq`` with a non-zero real part. For a unit
    ``dq`` it equals :func:`conjugate`. The transform of :func:`as_rigid` is always the
    inverse of ``dq``'s. A zero real part (not invertible) maps to zeros, which is finite,
    not NaN. Shape ``(..., 8)``.
    """
    return compiled(_inverse_dq)(_check_dq(dq, "dq"))


def normalize(dq: ArrayLike) -> Array:
    """The unit dual quaternion ``(..., 8)`` of the same rigid transform: division by
    the dual norm.

    With ``u = r/|r|``::

        normalize(r + ε d) = (r + ε d) / ‖r + ε d‖,   ‖r + ε d‖ = |r| + ε (r·d)/|r|
                           = u + ε (d/|r| − u (u·d)/|r|)

    (the dual-number norm and normalization of Kavan, Collins, Žára, O'Sullivan,
    "Geometric skinning with approximate dual quaternion blending", ACM TOG 27(4), 2008,
    the step that ends their DLB; ``1/(ρ₀ + ε ρ₁) = 1/ρ₀ − ε ρ₁/ρ₀²``). The real part
    becomes the nearest unit quaternion, ``r/|r|``. The dual part becomes ``d/|r|`` with
    its component along ``u`` removed, its orthogonal projection onto ``u·d = 0``.
    Multiplying ``dq`` by any dual number with a non-zero real part does not change the
    result (up to sign), and neither does it change the transform of :func:`as_rigid`.
    This is not the Euclidean-nearest point of R⁸. For ``r·d = 0``, that point is
    ``u + ε d``, whose translation is ``|r|`` times the one ``dq`` represents. A zero
    real part gives the identity, finite with zero derivatives, as
    :func:`rotjax.normalize` does.
    """
    return compiled(_normalize_dq)(_check_dq(dq, "dq"))


def transform(dq: ArrayLike, points: ArrayLike) -> Array:
    """Apply rigid transforms to points: ``rotate(q, x) + t`` with ``(q, t) = as_rigid(dq)``.

    Shapes: ``dq (..., 8)`` and ``points (..., 3)``. Their batch shapes broadcast, and the
    result is ``(..., 3)``. This equals the 4×4 matrix of :func:`as_matrix` applied to
    ``[x, 1]``. A non-unit ``dq`` is read as in :func:`as_rigid`.
    """
    dq = _check_dq(dq, "dq")
    points = _check_vec(points, 3, "points", "points x, y, z")
    broadcast_batch(("dq", dq.shape[:-1]), ("points", points.shape[:-1]))
    dq, points = promote(dq, points)
    return compiled(_transform)(dq, points)


def _transform(dq: Array, points: Array) -> Array:
    u, t = _rigid(dq)
    return _rotate(u, points) + t


# ---------------------------------------------------------------------------- blend


def _check_blend(dqs: ArrayLike, weights: ArrayLike, axis: int) -> tuple[Array, Array, Layout]:
    """:func:`rotjax._sequence.check_sequence` for ``dqs (..., N, 8)``, and finite values
    (on concrete input)."""
    dqs, w, layout = check_sequence(dqs, weights, axis, 8, "dqs", "dual quaternion")
    check_finite(dqs, "dqs")
    check_finite(w, "weights")
    return dqs, w, layout


def blend(dqs: ArrayLike, weights: ArrayLike, axis: int = -2) -> Array:
    """Dual quaternion linear blending (DLB): the normalized, hemisphere-aligned,
    weighted sum of rigid transforms.

    From Kavan, Collins, Žára, O'Sullivan, "Geometric skinning with approximate dual
    quaternion blending", ACM TOG 27(4), 2008::

        DLB(w; q̂_1, …, q̂_N) = Σ w_i s_i q̂_i / ‖Σ w_i s_i q̂_i‖

    where ``‖·‖`` is the dual norm of :func:`normalize`. Each input is normalized first
    (:func:`normalize`), so only the transforms matter. Then it is aligned to one
    hemisphere: ``s_i = −1`` where its real part has a negative dot product with the
    first input's real part (along ``axis``), else ``+1``, and the sign flips both parts.
    Without the flip, ``q̂`` and ``−q̂``, which are the same transform, would cancel. The
    flip makes the blend of a transform with its sign-flipped copy that transform. The
    result is always unit (``|r| = 1``, ``r·d = 0``). A single input with weight 1 gives
    it back, normalized. An aligned sum with a zero real part, for example all weights 0,
    gives the identity.

    The weights need not sum to 1: a positive scale does not change the result. They
    should be positive, as skinning weights are. The real part is
    :func:`rotjax.blend_nlerp` of the real parts, with the first input's real part as the
    reference (the two differ only at an exact tie, a dot product of 0). For two inputs,
    then, the rotation follows :func:`sclerp`'s path at nlerp's speed, while the
    translation only approximates ScLERP's. The equal-weight midpoint is exact, and
    equals ``sclerp(a, b, 0.5)``, because the dual normalization of ``1 + x̂`` is the
    square root of a unit ``x̂``. Reordering
    the inputs changes only the reference. When every pair of inputs is within one
    hemisphere (nearby transforms, the usual case), the result is the same up to its
    overall sign. The derivative is that of the normalized sum: the alignment signs are
    piecewise constant, so no derivative flows through them.

    Shapes: ``dqs (..., N, 8)`` with the sequence along ``axis`` (default ``-2``, the
    axis before the components). ``weights`` is one weight per input, a shape that
    broadcasts against ``dqs.shape[:-1]``; extra leading dimensions add batch dimensions,
    as in :func:`rotjax.blend_nlerp`. The result is ``(..., 8)``, the broadcast batch
    without the sequence axis.
    """
    dqs, w, layout = _check_blend(dqs, weights, axis)
    return _blend_impl(dqs, w, layout)


@functools.partial(jax.jit, static_argnames="layout")
def _blend_impl(dqs: Array, w: Array, layout: Layout) -> Array:
    ax, shape = layout
    dqs, w = promote(dqs, w)
    dqs = jnp.moveaxis(jnp.broadcast_to(dqs, shape + (8,)), ax - 1, -2)
    w = jnp.moveaxis(jnp.broadcast_to(w, shape), ax, -1)
    dqs = _normalize_dq(dqs)
    real, _ = _parts(dqs)
    sign = jnp.where(_dot(real, real[..., :1, :]) < 0, -1.0, 1.0).astype(dqs.dtype)
    total = jnp.sum((w * sign)[..., None] * dqs, axis=-2)
    return _normalize_dq(total)


# --------------------------------------------------------------------------- sclerp


def sclerp(dq0: ArrayLike, dq1: ArrayLike, t: ArrayLike) -> Array:
    """Screw linear interpolation (ScLERP) of rigid transforms, ``(..., 8)``.

    ``ScLERP(τ) = q̂0 ⊗ (q̂0* ⊗ q̂1)^τ`` (Kavan, Collins, Žára, O'Sullivan, "Geometric
    skinning with approximate dual quaternion blending", ACM TOG 27(4), 2008; the dual
    quaternion form of Shoemake's slerp). It is the motion along the one screw that takes
    ``dq0`` to ``dq1``: a constant-speed rotation about a fixed line in space, combined
    with a constant-speed translation along it. Both the rotation angle and the
    translation along the axis scale by ``τ``, so on a screw motion the result is exact.
    The power is evaluated in closed form through the exponential map of SE(3) (module
    docstring).

    The inputs need not be unit: ``dq0`` is normalized (:func:`normalize`), and ``dq1``
    only enters through its transform (as in :func:`as_rigid`), so the result is always a
    unit dual quaternion. Shortest path: ``dq1`` is replaced by ``−dq1`` where the real
    parts have a negative dot product, so the relative rotation angle is in ``[0, π]``
    and the result at ``t = 1`` may be ``−dq1``. ``t = 0`` gives ``dq0``. ``t`` outside ``[0, 1]``
    extrapolates along the same screw.

    Finite values and gradients (with respect to ``t`` and both inputs) everywhere. That
    includes pure translations (relative rotation angle 0, where the Jacobian
    coefficients use their Taylor series behind a "double where", and the motion is the
    lerp of the translations), identical inputs, and relative angles at and near π.
    Exactly at π the rotation's direction is the tie rule of :func:`rotjax.as_rotvec`.

    Shapes: ``dq0, dq1 (..., 8)`` and ``t (...)``. All three broadcast element-wise (``t``
    adds no axis).
    """
    dq0 = _check_dq(dq0, "dq0")
    dq1 = _check_dq(dq1, "dq1")
    t = as_float_array(t, "t")
    check_finite(t, "t")
    broadcast_batch(("dq0", dq0.shape[:-1]), ("dq1", dq1.shape[:-1]), ("t", t.shape))
    dq0, dq1, t = promote(dq0, dq1, t)
    return _sclerp_impl(dq0, dq1, t)


@jax.jit
def _sclerp_impl(dq0: Array, dq1: Array, t: Array) -> Array:
    # Only dq0 is normalized: with a unit q̂0, q̂0* ⊗ dq1 = (r, d) is the relative
    # transform up to a dual-number factor, which neither its rotation vector ω = log r
    # nor its translation t = 2 vec(d ⊗ r*)/|r|² depends on ("non-unit input" in the
    # module docstring). Neither depends on the sign of (r, d) either, so _log may flip r
    # at a tie (w = 0).
    a_r, a_d = _parts(_normalize_dq(dq0))
    b_r, b_d = _parts(dq1)
    s = jnp.where(_dot(a_r, b_r) < 0, -1.0, 1.0).astype(a_r.dtype)[..., None]
    b_r, b_d = s * b_r, s * b_d
    ac = _conj(a_r)
    r = _mul(ac, b_r)
    d = _mul(ac, b_d) + _mul(_conj(a_d), b_r)
    scale = safe_div(jnp.full_like(r[..., 0], 2.0), _dot(r, r))
    trans = scale[..., None] * _mul(d, _conj(r))[..., 1:]
    omega = _log(r)
    # The twist (ω, v), v = J_l(ω)⁻¹ t, scaled by τ, and its exponential.
    ai, bi, _ = _coefficients(omega, inverse=True)
    v = _jacobian_apply(omega, ai, bi, trans)
    tau = t[..., None]
    omega_t = tau * omega
    af, bf, _ = _coefficients(omega_t, inverse=False)
    trans_t = tau * _jacobian_apply(omega_t, af, bf, v)
    r_t = _exp(omega_t)
    d_t = 0.5 * _mul(_pure(trans_t), r_t)
    return _join(_mul(a_r, r_t), _mul(a_r, d_t) + _mul(a_d, r_t))


# bfloat16 and float16 compute in float32 (rotjax._dtypes)
accept_sixteen_bit(globals(), __all__)
