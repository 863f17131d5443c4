r"""Two-key interpolants: slerp, nlerp, onlerp, the exact retiming, and exp-map lerps.

All take unit quaternions ``q0, q1 (..., 4)`` (or rotation vectors ``(..., 3)``) and ``t``,
which broadcasts element-wise against the leading dimensions (it adds no axis). ``t = 0``
gives ``q0`` and ``t = 1`` gives ``q1`` as rotations; ``shortest=True`` (the default)
first replaces ``q1`` by ``−q1`` when ``q0·q1 < 0`` (the seed's §7 neighborhood), so the
result at ``t = 1`` may be ``−q1``. ``shortest=False`` keeps the double cover: the path
follows the quaternions as given on S³, so one segment may turn the body by up to 2π
(joints whose range exceeds π).

**slerp without trigonometry.** With the 4D angle ``φ = acos(q0·q1)``, ``h = φ/2`` and
``σ = 2t − 1``, slerp is a rotation by ``σh`` in the plane of the orthonormal pair
``M = (q0 + q1)/(2 cos h)``, ``D = (q1 − q0)/(2 sin h)``::

    slerp(t) = cos(σh) M + sin(σh) D
             ∝ (1 − τ²)(q0 + q1) + 2κ cos h (q1 − q0),   τ = tan(σh/2) = κ sin h

(the half-angle tangent substitution ``cos = (1 − τ²)/(1 + τ²)``, ``sin = 2τ/(1 + τ²)``;
the common factors drop out in the final normalization). With ``T = tan(h/2) =
sin h/(1 + cos h)``, ``τ = tan(σ·atan T)``, so ``κ = σ·A(T²)·P(σ²T²A²)/(1 + cos h)``
where ``A(u) = atan(√u)/√u`` and ``P(v) = tan(√v)/√v`` are short near-minimax polynomials
on ``u ≤ tan²(π/8)`` and ``v ≤ (π/8)²`` (:mod:`rotjax._fits`). Only ``cos h =
√((1 + q0·q1)/2)`` and ``sin² h = (1 − q0·q1)/2`` enter, so there is no ``acos``, no
``sin`` and no division by ``sin φ``: the same expression is exact and smooth at
``q0 = ±q1``. For ``shortest=False`` (4D angles up to π) the arc is first split at its
midpoint ``M = (q0 + q1)/|q0 + q1|`` and the short formula runs on the half that holds
``t`` (keys ``q0, M`` or ``M, q1``, 4D angle ≤ π/2, with ``cos h`` of the half taken from
``|q0 + q1|/2``, which is exact for nearly opposite keys by Sterbenz's lemma).

**Normalization in closed form** (``shortest=True``). For unit keys ``|q0 + q1| = 2 cos h``,
``|q1 − q0| = 2 sin h`` and ``(q0 + q1)·(q1 − q0) = 0``; with ``u = T²``, ``cos h =
(1 − u)/(1 + u)`` and ``sin h = 2T/(1 + u)`` the norm of the combination above is
``2(1 − u)(1 + τ²)/(1 + u)``. slerp scales by its reciprocal (Newton's iteration for
``1/x`` from a start read off the bits of ``x``), then takes one Newton step for ``1/√n²``
on the norm that the keys as given produce, which corrects their rounding away from unit
to second order. So no square root or division runs over the pairs in the loop that
writes the output: XLA:CPU computes each of those in a pass of its own and writes it out
(``benchmarks/interpolants.py`` at 10⁶ pairs: slerp took 1.8–2.4× nlerp's time normalized
by the norm of the sum, 1.4× normalized in closed form).

The exact retiming follows from the same coefficients: ``nlerp((1 − t') q0 + t' q1) =
slerp(t)`` for ``t' = ½(1 + 2κ cos h/(1 − τ²))`` (seed §7: correct the speed, not the
path).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from rotjax import _fits
from rotjax._arrays import (
    Array,
    ArrayLike,
    as_float_array,
    broadcast_batch,
    check_last,
    compiled,
    promote,
    safe_sqrt,
    split3,
    split4,
    stack,
)
from rotjax._dtypes import accept_sixteen_bit
from rotjax._lie import _exp, _log
from rotjax._quat import _dot, _normalize
from rotjax.conversions import as_mrp, from_mrp
from rotjax.counterexamples import alexa_neighbors
from rotjax.neighborhood import expmap_neighbors

__all__ = ["slerp", "nlerp", "onlerp", "nlerp_retime", "expmap_lerp", "log_lerp", "mrp_lerp"]

NEIGHBORHOODS = ("shortest", "none", "alexa")


def _poly(coeffs: tuple[float, ...], x: Array) -> Array:
    """Horner evaluation, coefficients in increasing powers."""
    acc = jnp.full_like(x, coeffs[-1])
    for c in reversed(coeffs[:-1]):
        acc = acc * x + c
    return acc


def _prepare(q0: ArrayLike, q1: ArrayLike, t: ArrayLike):
    q0 = check_last(q0, 4, "q0")
    q1 = check_last(q1, 4, "q1")
    t = as_float_array(t, "t")
    broadcast_batch(("q0", q0.shape[:-1]), ("q1", q1.shape[:-1]), ("t", t.shape))
    q0, q1, t = promote(q0, q1, t)
    return q0, q1, t


def _hemisphere(q0: Array, q1: Array, shortest: bool) -> tuple[Array, Array]:
    """``(s, s·(q0·q1))``: the sign ``s = ±1`` that puts ``s·q1`` in ``q0``'s hemisphere
    (always +1 for ``shortest=False``). Callers fold ``s`` into the weight of ``q1``
    rather than flipping ``q1``: measured, the flipped copy made XLA:CPU's fused nlerp
    2-3x slower."""
    d = _dot(q0, q1)
    if not shortest:
        return jnp.ones_like(d), d
    s = jnp.where(d < 0, -1.0, 1.0).astype(d.dtype)
    return s, d * s


def _half_angle(d: Array, t: Array) -> tuple[Array, Array, Array]:
    """``(σ, u, ap)`` for keys with ``d = a·b ≥ 0``: ``σ = 2t − 1``, ``u = T² = tan²(h/2)``
    and ``ap = atan(T)/T · tan(x)/x`` with ``x = σ atan(T)``, so that ``τ = σT·ap``."""
    f32 = jnp.finfo(d.dtype).bits <= 32
    atan_c = _fits.ATAN_F32 if f32 else _fits.ATAN_F64
    tan_c = _fits.TAN_F32 if f32 else _fits.TAN_F64
    sigma = 2.0 * t - 1.0
    opc = 1.0 + jnp.sqrt(0.5 * (1.0 + d))  # 1 + cos h
    # T² = tan²(h/2) = sin²h/(1 + cos h)² ≤ tan²(π/8). Each sqrt and divide has one
    # user, so XLA:CPU fuses it rather than writing an (N,) array out (measured by
    # benchmarks/interpolants.py: 5 kernels → 3).
    u = (0.5 * (1.0 - d)) * (1.0 / (opc * opc))
    ap = _poly(atan_c, u)  # atan(T)/T
    ap = ap * _poly(tan_c, sigma * sigma * u * ap * ap)  # times tan(x)/x, x = σ atan(T)
    return sigma, u, ap


def _slerp_coefficients(d: Array, t: Array) -> tuple[Array, Array]:
    """``(α, β)`` with ``slerp(a, b, t) ∝ α (a + b) + β (b − a)`` for keys with
    ``d = a·b ≥ 0`` (4D angle ≤ π/2; the module docstring derives it)."""
    sigma, u, ap = _half_angle(d, t)
    # τ = tan(σh/2) = σ T·ap, so α = 1 − τ² = 1 − σ²u·ap², and β = 2κ cos h = σ(1 − u)·ap
    # by cos h = (1 − u)/(1 + u) and 1/(1 + cos h) = (1 + u)/2.
    return 1.0 - sigma * sigma * u * ap * ap, sigma * (1.0 - u) * ap


def _reciprocal(x: Array) -> Array:
    """``1/x`` for finite ``x > 0`` by multiplies alone: a start within 5.1% from the bits
    of ``x`` (its exponent negated: the well-known fast reciprocal), then Newton's
    ``y ← y(2 − xy)``, which squares the relative error, to rounding (its derivative too).

    XLA:CPU computes a division over the pairs in a loop of its own and writes it out,
    rather than repeat it for each of the four output components; this keeps slerp's
    normalization in the loop that writes the output."""
    dtype = x.dtype
    if jnp.finfo(dtype).bits < 32:
        x = x.astype(jnp.float32)
    f64 = jnp.finfo(x.dtype).bits == 64
    ints, magic = (jnp.int64, 0x7FDE623822FC16E6) if f64 else (jnp.int32, 0x7EF311C3)
    bits = jax.lax.bitcast_convert_type(jax.lax.stop_gradient(x), ints)
    y = jax.lax.bitcast_convert_type(jnp.asarray(magic, ints) - bits, x.dtype)
    # relative error 5.1e-2 → 2.6e-3 → 6.5e-6 → 4.2e-11 → 1.8e-21: four steps for float32
    # and five for float64 leave the value and the derivative at rounding level.
    for _ in range(5 if f64 else 4):
        y = y * (2.0 - x * y)
    return y.astype(dtype)


def _slerp_unit(d: Array, t: Array) -> tuple[Array, Array, Array]:
    """``(α, β, g)`` with ``slerp(a, b, t) = g·(α (a + b) + β (b − a))`` for unit keys with
    ``d = a·b ≥ 0``: the coefficients of :func:`_slerp_coefficients` and the normalization
    ``g`` in closed form (module docstring)."""
    sigma, u, ap = _half_angle(d, t)
    tau2 = sigma * sigma * u * ap * ap
    # |α(a + b) + β(b − a)| = 2(1 − u)(1 + τ²)/(1 + u), at least 1.66 in the denominator
    # for t ∈ [−1, 2]; the floor only keeps keys far from unit finite.
    den = jnp.maximum(2.0 * (1.0 - u) * (1.0 + tau2), 0.5)
    return 1.0 - tau2, sigma * (1.0 - u) * ap, (1.0 + u) * _reciprocal(den)


def _unit_interval(t: Array) -> tuple[Array, Array]:
    """``(k, f)`` with ``t = k + f``, ``k ∈ {−1, 0, 1}`` and ``f ∈ [0, 1]`` for
    ``t ∈ [−1, 2]``: extrapolation reuses the formula on the neighbouring arcs."""
    k = jnp.clip(jnp.floor(t), -1.0, 1.0)
    k = jnp.where(t == 1.0, 0.0, k)  # keep t = 1 on the arc [q0, q1]
    return k, t - k


def _pair_weights(k: Array, wa: Array, wb: Array, d: Array) -> tuple[Array, Array]:
    """Weights on ``(q0, q1)`` of ``wa·a + wb·b`` for the arc ``(a, b)`` number ``k``:
    ``(q0, q1)`` for ``k = 0``, ``(q1, q2)`` for ``k = 1`` and ``(q₋₁, q0)`` for ``k = −1``,
    where ``q2 = 2d q1 − q0`` and ``q₋₁ = 2d q0 − q1`` continue the great circle at the
    same spacing (``d = q0·q1``: the Chebyshev recurrence of ``cos kφ``)."""
    a0 = jnp.where(k > 0, -wb, jnp.where(k < 0, wb + 2.0 * d * wa, wa))
    a1 = jnp.where(k > 0, wa + 2.0 * d * wb, jnp.where(k < 0, -wa, wb))
    return a0, a1


def _long_halves(q0: Array, q1: Array, t: Array):
    """For ``shortest=False``: the half arc holding ``t``, as ``(a, b, t_half, d_half,
    m_scale)`` with ``M = (q0 + q1)·m_scale`` and ``d_half = a·b = |q0 + q1|/2``."""
    s = q0 + q1
    sw, sx, sy, sz = split4(s)
    n2 = sw * sw + sx * sx + sy * sy + sz * sz
    d_half = 0.5 * safe_sqrt(n2)  # cos(φ/2) ≥ 0
    zero = n2 == 0
    m_scale = jnp.where(zero, 0.0, 1.0 / jnp.sqrt(jnp.where(zero, 1.0, n2)))
    m = s * m_scale[..., None]
    first = (t <= 0.5)[..., None]
    a = jnp.where(first, q0, m)
    b = jnp.where(first, m, q1)
    t_half = jnp.where(t <= 0.5, 2.0 * t, 2.0 * t - 1.0)
    return a, b, t_half, d_half, m_scale


def _combine(q0: Array, q1: Array, a0: Array, a1: Array) -> Array:
    return _normalize(a0[..., None] * q0 + a1[..., None] * q1)


def _combine_weights(q0: Array, q1: Array, a0: Array, a1: Array) -> Array:
    """``normalize(a0 q0 + a1 q1)`` with the norm from the weights,
    ``a0²|q0|² + a1²|q1|² + 2 a0 a1 (q0·q1)``: one fused pass over the output instead of
    writing the unnormalized sum out first. For ``d = q0·q1`` near −1 with weights of
    equal sign the norm cancels: use :func:`_combine` there."""
    n0, n1, d = _dot(q0, q0), _dot(q1, q1), _dot(q0, q1)
    n2 = a0 * a0 * n0 + a1 * a1 * n1 + 2.0 * a0 * a1 * d
    pos = n2 > 0
    inv = jnp.where(pos, jax.lax.rsqrt(jnp.where(pos, n2, 1.0)), 0.0)
    w0 = jnp.where(pos, a0 * inv, 1.0)  # a zero combination gives q0, never NaN
    return w0[..., None] * q0 + (a1 * inv)[..., None] * q1


def slerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike, shortest: bool = True) -> Array:
    """Spherical linear interpolation (Shoemake 1985), ``(..., 4)``.

    ``q0 (q0* q1)^t``: the geodesic at constant angular speed. Evaluated without
    trigonometric calls (module docstring): in float32 within 1e-6 per component of the
    float64 result for ``t ∈ [0, 1]`` (``shortest=True``, and ``shortest=False`` for 4D
    angles up to π − 1e-3), in float64 within about 1e-14. Finite values and gradients
    everywhere, including ``q0 = ±q1`` and keys a half turn apart.

    With ``shortest=True`` the keys are taken as unit: the result is normalized in closed
    form (module docstring), which corrects keys a rounding away from unit, not keys far
    from it.

    ``t`` outside ``[0, 1]`` extrapolates along the same great circle at the same speed,
    exactly for ``t ∈ [−1, 2]`` (the formula runs on the neighbouring arcs
    ``[q₋₁, q0]`` and ``[q1, q2]``); beyond that the point stays on the circle but the
    polynomials leave their range and the speed drifts. With ``shortest=False``, keys with 4D angle
    near π (``q1 ≈ −q0``) make the long great circle ill-conditioned: the plane of
    ``q0, q1`` is then undefined, and at exactly ``q1 = −q0`` the result is the identity.
    """
    return _slerp(*_prepare(q0, q1, t), bool(shortest))


@functools.partial(jax.jit, static_argnames="shortest")
def _slerp(q0: Array, q1: Array, t: Array, shortest: bool) -> Array:
    k, f = _unit_interval(t)
    if shortest:
        # Normalized in closed form, then one Newton step for 1/√n² on the keys as given
        # (n² ≈ 1: their rounding away from unit is corrected to second order), with no
        # square root and no division over the pairs: XLA:CPU computes all of it in the
        # loop that writes the output, after the one that writes T² out.
        s, d = _hemisphere(q0, q1, shortest)
        alpha, beta, g = _slerp_unit(d, f)
        a0, a1 = _pair_weights(k, alpha - beta, alpha + beta, d)
        w0, w1 = a0 * g, a1 * (s * g)
        n2 = w0 * w0 * _dot(q0, q0) + w1 * w1 * _dot(q1, q1) + 2.0 * w0 * w1 * _dot(q0, q1)
        c = jnp.clip(1.5 - 0.5 * n2, 0.5, 1.5)  # the clip bounds the step for keys far from unit
        return (w0 * c)[..., None] * q0 + (w1 * c)[..., None] * q1
    # The arc k as vectors (its keys continue the circle, see _pair_weights), then halves.
    d = _dot(q0, q1)
    kk = k[..., None]
    ak = jnp.where(kk > 0, q1, jnp.where(kk < 0, 2.0 * d[..., None] * q0 - q1, q0))
    bk = jnp.where(kk > 0, 2.0 * d[..., None] * q1 - q0, jnp.where(kk < 0, q0, q1))
    a, b, th, dh, _ = _long_halves(ak, bk, f)
    alpha, beta = _slerp_coefficients(dh, th)
    return _combine(a, b, alpha - beta, alpha + beta)


def nlerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike, shortest: bool = True) -> Array:
    """Normalized linear interpolation ``normalize((1 − t) q0 + t q1)``, ``(..., 4)``.

    Follows the same geodesic as slerp ("torque-minimal path") at a speed that varies:
    fastest at ``t = ½``, by ``1/cos²(φ/2)`` for the 4D angle φ. Commutative as a blend.
    The seed's §2 and §7 ("Casey's lerp"), with the dot-sign neighborhood.
    """
    return _nlerp(*_prepare(q0, q1, t), bool(shortest))


@functools.partial(jax.jit, static_argnames="shortest")
def _nlerp(q0: Array, q1: Array, t: Array, shortest: bool) -> Array:
    s, _ = _hemisphere(q0, q1, shortest)
    if not shortest:  # q0·q1 may be near −1: normalize the sum itself
        return _combine(q0, q1, 1.0 - t, t)
    return _combine_weights(q0, q1, 1.0 - t, t * s)


def nlerp_retime(q0: ArrayLike, q1: ArrayLike, t: ArrayLike, shortest: bool = True) -> Array:
    """The exact speed correction ``t'`` with ``nlerp(q0, q1, t') == slerp(q0, q1, t)``.

    ``t' = ½ + ½·tan((2t − 1)h)/tan(h)`` with ``h = φ/2`` (the derivation in the module
    docstring), evaluated by the same trigonometry-free coefficients as :func:`slerp`;
    shape: ``t`` broadcast with the batch shape. With ``shortest=False`` and keys nearly
    opposite (``φ → π``) the ratio is 0/0-like and ill-conditioned, as is the long great
    circle itself.
    """
    return _nlerp_retime(*_prepare(q0, q1, t), bool(shortest))


@functools.partial(jax.jit, static_argnames="shortest")
def _nlerp_retime(q0: Array, q1: Array, t: Array, shortest: bool) -> Array:
    k, f = _unit_interval(t)
    if shortest:
        _, d = _hemisphere(q0, q1, shortest)
        alpha, beta = _slerp_coefficients(d, f)
        wa, wb = alpha - beta, alpha + beta
    else:
        # On the half arc, slerp ∝ (α − β) a + (α + β) b with M = (q0 + q1)·m_scale
        # (|a_k + b_k| = |q0 + q1| on every arc k); expand M into the arc's keys.
        d = _dot(q0, q1)
        _, _, th, dh, m_scale = _long_halves(q0, q1, f)
        alpha, beta = _slerp_coefficients(dh, th)
        ha, hb = alpha - beta, alpha + beta
        first = f <= 0.5
        wa = jnp.where(first, ha + hb * m_scale, ha * m_scale)
        wb = jnp.where(first, hb * m_scale, ha * m_scale + hb)
    a0, a1 = _pair_weights(k, wa, wb, d)
    den = a0 + a1
    zero = den == 0
    return jnp.where(zero, t, a1 / jnp.where(zero, 1.0, den))


def _onlerp_t(t: Array, d: Array) -> Array:
    a = _poly(_fits.ONLERP_A, d)
    b = _poly(_fits.ONLERP_B, d)
    s = t - 0.5
    return t + t * s * (t - 1.0) * (a * s * s + b)


def onlerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike, shortest: bool = True) -> Array:
    """nlerp with an approximate speed correction of ``t``, ``(..., 4)``.

    ``t' = t + t(t − ½)(t − 1)(A(d)(t − ½)² + B(d))`` with ``d = q0·q1`` after the
    neighborhood flip: Kapoulkine's best form ("Approximating slerp", 2015), with ``A``
    and ``B`` refit in :mod:`rotjax._fits`. With ``shortest=True`` the result is within
    5.1e-4 rad (rotation angle) of slerp over the full range and 1.0e-4 rad for keys up
    to 90° apart (measured in the tests; plain nlerp: 0.142 rad). With ``shortest=False``
    and ``d < 0`` the correction is extrapolated beyond its fit and nlerp itself slows
    down sharply near the antipode: the error grows with the 4D angle (measured: 5.1e-4
    rad up to 90°, 2.2e-2 at 120°, 0.27 at 150°, 1.6 at 174°): use slerp there.
    """
    return _onlerp(*_prepare(q0, q1, t), bool(shortest))


@functools.partial(jax.jit, static_argnames="shortest")
def _onlerp(q0: Array, q1: Array, t: Array, shortest: bool) -> Array:
    s, d = _hemisphere(q0, q1, shortest)
    tc = _onlerp_t(t, d)
    if not shortest:
        return _combine(q0, q1, 1.0 - tc, tc)
    return _combine_weights(q0, q1, 1.0 - tc, tc * s)


def expmap_lerp(r0: ArrayLike, r1: ArrayLike, t: ArrayLike) -> Array:
    """``exp((1 − t) r0 + t r1)`` for rotation vectors ``(..., 3)``, as quaternions
    ``(..., 4)``: linear interpolation of exponential maps (Alexa 2002; the seed's §2–§5).

    The rotation vectors are used as given (no neighborhood handling: see
    :func:`log_lerp` and :func:`rotjax.expmap_neighbors`). Commutative as a blend; not
    geodesic unless ``r0 ∥ r1``; its angular speed ``|J_r(r) ṙ|`` varies unless
    ``r0 ∥ r1`` (docs/seed-claims.md, claim 1).
    """
    r0 = check_last(r0, 3, "r0")
    r1 = check_last(r1, 3, "r1")
    t = as_float_array(t, "t")
    broadcast_batch(("r0", r0.shape[:-1]), ("r1", r1.shape[:-1]), ("t", t.shape))
    return _expmap_lerp(*promote(r0, r1, t))


@jax.jit
def _expmap_lerp(r0: Array, r1: Array, t: Array) -> Array:
    # Component-wise: the (..., 3) lerp stays inside the fused exp (one pass less).
    u = 1.0 - t
    return _exp(stack(*(u * a + t * b for a, b in zip(split3(r0), split3(r1), strict=True))))


def log_lerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike, neighborhood: str = "shortest") -> Array:
    """Quaternions → logs → neighborhood rule → lerp → exp, ``(..., 4)``.

    ``neighborhood``: ``"shortest"`` (the seed's Appendix B operator,
    :func:`rotjax.expmap_neighbors`), ``"none"`` (the logs as returned by
    :func:`rotjax.log`, ``θ ∈ [0, π]``) or ``"alexa"`` (Alexa's per-component rule,
    :func:`rotjax.counterexamples.alexa_neighbors`, kept to show its failure).
    """
    if neighborhood not in NEIGHBORHOODS:
        raise ValueError(
            f"neighborhood: expected one of {', '.join(map(repr, NEIGHBORHOODS))}, "
            f"got {neighborhood!r}"
        )
    return compiled(_log_lerp, ("neighborhood",))(*_prepare(q0, q1, t),
                                                 neighborhood=neighborhood)


def _log_lerp(q0: Array, q1: Array, t: Array, neighborhood: str) -> Array:
    r0, r1 = _log(q0), _log(q1)
    if neighborhood == "shortest":
        r0, r1 = expmap_neighbors(r0, r1)
    elif neighborhood == "alexa":
        r0, r1 = alexa_neighbors(r0, r1)
    tt = t[..., None]
    return _exp((1.0 - tt) * r0 + tt * r1)


def mrp_lerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike) -> Array:
    """Linear interpolation of modified Rodrigues parameters (:func:`rotjax.as_mrp`),
    ``(..., 4)``: ``from_mrp((1 − t) p0 + t p1)``.

    ``p0 = as_mrp(q0)`` is the shorter MRP of ``q0`` (``|p0| ≤ 1``); ``p1`` is whichever
    of ``q1``'s pair, ``a = as_mrp(q1)`` or its shadow ``−a/|a|²`` (the MRP of ``−q1``),
    lies closer to ``p0``: the shadow-set neighbourhood rule (Schaub and Junkins,
    "Analytical mechanics of space systems", §3.8), the MRP counterpart of
    :func:`log_lerp`'s ``"shortest"``. Comparing ``|s − p0|² < |a − p0|²`` times
    ``|a|² > 0`` gives the division-free test ``1 + 2 a·p0 (1 + |a|²) < |a|⁴``, never true
    for ``|a|² ≪ 1`` (a shadow far away). The path through MRP space is a straight line
    and ``from_mrp`` is rational, so it is smooth everywhere, but neither geodesic nor
    constant speed unless ``p0 ∥ p1`` (``rotjax audit`` measures both). ``t = 0`` gives
    ``q0`` and ``t = 1`` ``q1`` as rotations, with the signs that ``from_mrp`` gives
    (``w ≥ 0`` at ``t = 0``).
    """
    return compiled(_mrp_lerp)(*_prepare(q0, q1, t))


def _mrp_lerp(q0: Array, q1: Array, t: Array) -> Array:
    p0, a = as_mrp(q0), as_mrp(q1)
    (px, py, pz), (ax, ay, az) = split3(p0), split3(a)
    aa = ax * ax + ay * ay + az * az
    ap = ax * px + ay * py + az * pz
    shadow = 1.0 + 2.0 * ap * (1.0 + aa) < aa * aa
    k = jnp.where(shadow, -1.0 / jnp.where(shadow, aa, 1.0), 1.0)
    u = 1.0 - t
    return from_mrp(stack(u * px + t * k * ax, u * py + t * k * ay, u * pz + t * k * az))


# bfloat16 and float16 compute in float32 (rotjax._dtypes)
accept_sixteen_bit(globals(), __all__)
