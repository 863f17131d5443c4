r"""Alexa's linear combination of whole transforms, and the decomposed alternative.

Alexa, "Linear Combination of Transformations", SIGGRAPH 2002, combines transformation
matrices through the matrix logarithm: ``A ⊕ B = e^{log A + log B}`` and
``λ ⊙ A = e^{λ log A}``, so that any ``⊕_i λ_i ⊙ A_i = exp(Σ λ_i log A_i)`` is defined
(:func:`add`, :func:`scale`, :func:`combine`, :func:`lerp`). Bloom, Blow and Muratori's
critique (docs/seed-claims.md) argues that this is exponential-map interpolation in
disguise (on rotations it *is* ``exp((1 − t) log R0 + t log R1)``: not torque-minimal, not
constant speed, no neighbourhood handling), that the logarithm is expensive and fragile,
and that decomposing a transform into rotation, stretch and translation, each
interpolated in its own space (Shoemake and Duff, "Matrix animation and polar
decomposition", Graphics Interface 1992), is the better engineering
(:func:`polar`, :func:`decomposed_lerp`, :func:`decomposed_combine`). ``rotjax audit``
and ``benchmarks/affine.py`` measure both.

Matrices are ``(..., n, n)`` with n = 3 or 4; a 4×4 affine transform has last row
``0 0 0 1``, and its logarithm then has last row 0 (set exactly). Everything is batched
over leading dimensions and written with element-wise ``jnp`` operations (cofactor
inverses, unrolled products: :mod:`rotjax._matrix`), so that it runs on every backend
(JAX has no matrix logarithm, and ``jax.scipy.linalg.sqrtm``/``schur`` are CPU only).

**Failure and the ``ok`` flag.** A real matrix has a real *principal* logarithm iff it
has no eigenvalue on the closed negative real axis (Higham, *Functions of Matrices*,
2008, Thm. 1.31): a reflection (``det < 0``), a singular matrix, a rotation by exactly π,
or a stretch that flips two axes has none. Every function that takes a logarithm accepts
``return_ok``; with ``True`` it returns ``(value, ok)``, ``ok (...)`` False where no real
principal logarithm exists, where an iteration did not converge within its cap, or where
the logarithm has an eigenvalue within ``eps^{1/4}`` of the branch cut ``|Im λ| = π``
(a rotation part within 1.2e-4 rad of a half turn in float64, 0.019 rad in float32: a
half turn in floating point is within rounding of matrices on either side of the cut,
and the logarithm's error there grows like ``eps/δ``; checked for 3×3 and affine 4×4
input, not for general 4×4), or where the result does not reproduce its matrix
(``‖e^L − m‖₁ > √eps ‖m‖₁``). A failed
entry's logarithm is the zero matrix (so a failed :func:`combine` term acts as the
identity); values are finite either way, and so are derivatives.

**Derivatives.** :func:`logm` and :func:`expm` iterate a data-dependent number of times
(``lax.while_loop``), which reverse-mode autodiff cannot traverse, and the logarithm's
closed-form square roots go through eigenvalues (not differentiable where they repeat);
both carry a
``custom_jvp`` whose tangent is the Fréchet derivative ``L_f(A, E)`` as an explicit
linear map: for the exponential materialized by ``n²`` forward-mode passes through its
polynomial and squarings, for the logarithm the inverse of the exponential's at ``log A``
(so ``grad``, ``jacfwd``, ``jacrev`` and ``hessian`` work; ``jacrev`` of ``jacrev`` does
not, since the map itself is built in forward mode). Where ``ok`` is False the
derivative is 0.
"""

from __future__ import annotations

import functools
import math
import operator

import jax
import jax.numpy as jnp
import numpy as np

from rotjax._arrays import (
    Array,
    ArrayLike,
    as_float_array,
    broadcast_batch,
    check_finite,
    check_last,
    is_concrete,
    promote,
)
from rotjax._dtypes import accept_sixteen_bit
from rotjax._matrix import (
    _det_adjugate,
    _eig3,
    _eig3_pair,
    _eye_like,
    _inverse,
    _max_imag_eig3,
    _mm,
    _norm1,
    _safe_inverse,
)
from rotjax.blend import blend_nlerp
from rotjax.conversions import as_matrix, from_matrix
from rotjax.interpolate import slerp

__all__ = [
    "logm",
    "expm",
    "add",
    "scale",
    "combine",
    "lerp",
    "polar",
    "from_polar",
    "decomposed_lerp",
    "decomposed_combine",
]

# ---------------------------------------------------------------------------- checks


def _check_square(m: ArrayLike, name: str) -> Array:
    arr = as_float_array(m, name)
    if arr.ndim < 2 or arr.shape[-1] != arr.shape[-2]:
        raise ValueError(f"{name}: expected square matrices (..., n, n), got shape {arr.shape}")
    if arr.shape[-1] not in (3, 4):
        raise ValueError(
            f"{name}: expected 3×3 or 4×4 matrices (a 4×4 affine transform has last row "
            f"0 0 0 1), got shape {arr.shape}"
        )
    check_finite(arr, name)
    return arr


def _last_row(m: Array, value: float) -> Array:
    """``(...)`` True where a 4×4 ``m (4, 4, ...)`` (components first) has last row
    exactly ``0 0 0 value``."""
    return (m[3, 0] == 0) & (m[3, 1] == 0) & (m[3, 2] == 0) & (m[3, 3] == value)


# ------------------------------------------------------------------ the batch layout

_CHUNK = 1024  # matrices per kernel call: the iterations' working set stays in cache


def _to_lead(x: Array) -> Array:
    return jnp.moveaxis(x, 0, -1) if x.ndim == 3 else x


def _from_lead(y: Array) -> Array:
    return jnp.moveaxis(y, -1, 0) if y.ndim == 3 else y


def _batched(kernel, x: Array, pad: float):
    """``kernel`` on ``x (..., r, c)`` in the components-first layout of
    :mod:`rotjax._matrix` (``lead``): the batch is flattened and transposed to
    ``(r, c, B)``; above :data:`_CHUNK` matrices it is split into equal chunks (padded
    with ``pad × eye``) run one after another (``lax.map``), so that an iteration's operands stay
    in cache (the 10⁶ rows of ``benchmarks/affine.py``) and each chunk iterates only as
    long as its slowest member. ``kernel`` returns matrices ``(r', c', B)`` and per-matrix
    values ``(B,)``; they come back as ``(..., r', c')`` and ``(...)``."""
    batch, core = x.shape[:-2], x.shape[-2:]
    flat = x.reshape((-1,) + core)
    size = flat.shape[0]

    def run(chunk):
        lead = jax.lax.optimization_barrier(_to_lead(chunk))
        return jax.tree.map(_from_lead, kernel(lead))

    if size <= _CHUNK:
        out = run(flat)
    else:
        count = -(-size // _CHUNK)
        each = -(-size // count)  # equal chunks, at most count − 1 matrices of padding
        fill = pad * jnp.eye(*core, dtype=x.dtype)
        fill = jnp.broadcast_to(fill, (count * each - size,) + core)
        chunks = jnp.concatenate([flat, fill]).reshape((count, each) + core)
        out = jax.tree.map(
            lambda y: y.reshape((count * each,) + y.shape[2:])[:size], jax.lax.map(run, chunks)
        )
    return jax.tree.map(lambda y: y.reshape(batch + y.shape[1:]), out)


# ------------------------------------------------------------------- the exponential


def _taylor(dtype) -> tuple[int, float]:
    """``(degree m, θ)``: the truncated Taylor series of degree m is accurate to the
    dtype's unit roundoff u for ``‖X‖₁ ≤ θ`` (the remainder is below
    ``θ^{m+1}/(m+1)! · 1/(1 − θ/(m+2)) ≤ u``: m = 16, θ = 0.8 in float64; m = 16, θ = 2
    in float32). A high degree and a large θ mean few squarings, which amplify rounding
    (degree 8 at θ = 0.6 lost a digit against ``jax.scipy.linalg.expm`` in float32 on a
    transform with ``‖X‖₁ ≈ 56``; two fewer squarings pay for the extra products)."""
    return (16, 0.8) if jnp.finfo(dtype).bits == 64 else (16, 2.0)


def _scaling(x: Array, norm: Array) -> Array:
    """``s (...)``: the smallest integer ``≥ 0`` with ``norm / 2^s ≤ θ`` (:func:`_taylor`)."""
    theta = _taylor(x.dtype)[1]
    tiny = 1e-300 if x.dtype == jnp.float64 else 1e-30
    s = jnp.ceil(jnp.log2(jnp.maximum(norm, tiny) / theta))
    return jnp.clip(s, 0, 1000).astype(jnp.int32)


def _taylor_ps(y: Array, eye: Array, mul, m: int) -> Array:
    """``T_m(Y) = Σ_{k ≤ m} Y^k / k!`` by Paterson–Stockmeyer (Higham 2008, §4.4.3): the
    powers ``Y², Y³, Y⁴``, then Horner in ``Y⁴`` over blocks of four terms, the top block
    starting as ``B₃ + c_m Y⁴`` (no product by a multiple of the identity): 6 products
    for m = 16. ``mul(a, p, c)`` multiplies a power ``a`` by ``p``, whose identity part is
    ``c I`` (the block form of :func:`_expm_affine` needs it; the dense form ignores it)."""
    y2 = mul(y, y, 0.0)
    y3 = mul(y2, y, 0.0)
    y4 = mul(y2, y2, 0.0)
    powers = (eye, y, y2, y3)
    coef = [1.0 / float(math.factorial(k)) for k in range(m + 1)]

    def block(j):
        acc = coef[4 * j] * powers[0]
        for i in range(1, 4):
            if 4 * j + i <= m:
                acc = acc + coef[4 * j + i] * powers[i]
        return acc

    top = m // 4 - 1  # the top block; the single term c_m (Y⁴)^(m/4) rides on it
    p = block(top) + coef[m] * y4
    for j in range(top - 1, -1, -1):
        p = block(j) + mul(y4, p, coef[4 * (j + 1)])
    return p


def _expm_dense(x: Array) -> Array:
    """Scaling and squaring (Moler and Van Loan, "Nineteen dubious ways to compute the
    exponential of a matrix, twenty-five years later", SIAM Review 45(1), 2003, §3) on
    ``x (n, n, B)`` (components first): ``e^X = (T_m(X/2^s))^{2^s}`` with ``s`` the
    smallest integer making ``‖X/2^s‖₁ ≤ θ`` (per matrix) and ``T_m`` the Taylor
    polynomial of :func:`_taylor` (:func:`_taylor_ps`); then ``max s`` masked squarings
    over the batch."""
    m, _ = _taylor(x.dtype)
    s = _scaling(x, _norm1(x, True))
    y = x * jnp.exp2(-s.astype(x.dtype))
    p = _taylor_ps(y, _eye_like(y, True), lambda a, b, c: _mm(a, b, True), m)

    def square(i, p):
        return jnp.where(i < s, _mm(p, p, True), p)

    return jax.lax.fori_loop(0, jnp.max(s), square, p)


def _expm_affine(top: Array) -> Array:
    """The exponential of ``X = [[A, B], [0, 0]]`` (``A`` 3×3, ``B`` 3×c) from its top
    rows ``top = [A | B] (3, 3 + c, B)`` (components first); returns the top rows
    ``[e^A | φ(A) B]`` of ``e^X = [[e^A, φ(A) B], [0, I]]``, ``φ(A) = Σ_k A^k/(k+1)!``.

    The scaling and squaring of :func:`_expm_dense` on the block form: a power of ``X``
    keeps the zero bottom rows, so a product of ``X^i`` with ``[[P, Q], [0, c I]]`` has
    top rows ``A_i [P | Q] + [0 | c B_i]`` (a 3×3 by 3×(3 + c) product: 36 of the 64
    multiplications of a 4×4 one for c = 1), and the square of ``[[P, Q], [0, I]]`` has
    top rows ``[P² | P Q + Q]``. ``‖X‖₁`` is the 1-norm of ``top``."""
    m, _ = _taylor(top.dtype)
    s = _scaling(top, _norm1(top, True))
    y = top * jnp.exp2(-s.astype(top.dtype))

    def mul(a, p, c):
        out = _mm(a[:, :3], p, True)
        return out if c == 0.0 else out.at[:, 3:].add(c * a[:, 3:])

    p = _taylor_ps(y, _eye_like(y, True), mul, m)

    def square(i, p):
        return jnp.where(i < s, _mm(p[:, :3], p, True).at[:, 3:].add(p[:, 3:]), p)

    return jax.lax.fori_loop(0, jnp.max(s), square, p)


def _expm_kernel(x: Array, form: str | None = None) -> Array:
    """``e^X`` for ``x (n, n, B)``: a chunk of 4×4 matrices whose last rows are all 0 (the
    logarithms of affine transforms, Alexa's case) takes the block form
    :func:`_expm_affine` (its last row is exactly ``0 0 0 1``), any other the dense
    :func:`_expm_dense`. ``form`` (:func:`_bucketed`): ``"affine"`` or ``"dense"`` when
    the caller has read which from concrete input, so that only that branch is compiled;
    None decides in the program (``lax.cond`` on the chunk, both branches compiled)."""
    if x.shape[0] != 4:
        return _expm_dense(x)

    def affine(x):
        top = _expm_affine(x[:3])
        last = jnp.zeros_like(x[3:]).at[0, 3].set(1.0)
        return jnp.concatenate([top, last])

    if form is not None:
        return affine(x) if form == "affine" else _expm_dense(x)
    return jax.lax.cond(jnp.all(_last_row(x, 0.0)), affine, _expm_dense, x)


def _expm_impl(x: Array, form: str | None = None) -> Array:
    """``e^X`` for ``x (..., n, n)``."""
    return _batched(lambda c: _expm_kernel(c, form), x, 0.0)


# ------------------------------------------------------------------- the logarithm


def _log_pade(dtype) -> tuple[int, float]:
    """``(m, θ)``: the m-point Gauss–Legendre (= ``[m/m]`` Padé) approximant of
    ``log(I + X)`` is accurate to the dtype for ``‖X‖₁ ≤ θ`` (Higham, "Evaluating Padé
    approximants of the matrix logarithm", SIAM J. Matrix Anal. Appl. 22(4), 2001). For
    scalar ``|x| ≤ 0.5`` the error of the m-point rule is 6e-16 at m = 10 and 7e-10 at
    m = 6 (measured); m = 11 and 6 at θ = 0.5 leave a margin for non-normal ``X``, and a
    larger θ saves a square root (about five Denman–Beavers steps) for a few more
    nodes (one inverse each)."""
    return (11, 0.5) if jnp.finfo(dtype).bits == 64 else (6, 0.5)


_SQRT_STEPS = 16  # Denman–Beavers iterations per square root (quadratic: 4–10 typical)
# A root whose iterates still change this much after this many steps does not exist: on
# 3 000 rotation·stretch products of each kind of benchmarks/affine.py (measured once
# while tuning), every matrix with a real principal logarithm had settled to 1e-5 after
# 8 steps, in float32 and float64.
_SQRT_GIVE_UP = (8, 0.1)
_ROOTS = 40  # square roots at most (a stretch of 10^±300 needs about 12)


def _finite(m: Array) -> Array:
    return jnp.all(jnp.isfinite(m), axis=(0, 1))


def _sqrtm_db(a: Array) -> tuple[Array, Array]:
    """Principal square root of ``a (n, n, B)`` (components first) by the scaled
    Denman–Beavers iteration (Denman and Beavers 1976; Higham 2008, eq. 6.28): ``Y₀ = A``,
    ``Z₀ = I``, ``Y ← ½(μY + μ⁻¹Z⁻¹)``, ``Z ← ½(μZ + μ⁻¹Y⁻¹)`` with determinant scaling
    ``μ = |det Y det Z|^{−1/(2n)}`` while far from convergence; ``Y → A^{1/2}``,
    ``Z → A^{−1/2}``. Returns ``(Y, converged)``; converged once the relative change of
    ``Y`` is at the dtype's rounding level (below ``8n·eps``, or below ``√eps`` and no
    longer shrinking quadratically).

    The product form (one inverse a step instead of two) forms ``(I + A)²A⁻¹/4``, whose
    cancellation costs about ``eps/δ³`` near an eigenvalue ``−e^{±iδ}`` (a rotation by
    ``π − δ``: 1e-5 at δ = 1e-3 in float64, measured); this form loses the inherent
    ``eps/δ`` only. Where ``A`` has an eigenvalue on the closed negative real axis there
    is no real principal root: an iterate becomes singular or the iteration never
    settles (given up after :data:`_SQRT_GIVE_UP`), and ``converged`` is False."""
    n = a.shape[0]
    eps = float(jnp.finfo(a.dtype).eps)
    tol = 8 * n * eps

    def body(carry):
        k, y, z, change, prev, good = carry
        yi, dy, ok_y = _safe_inverse(y, True)
        zi, dz, ok_z = _safe_inverse(z, True)
        scale = (change > 1e-2) & ok_y & ok_z
        mu = jnp.where(scale, jnp.abs(dy * dz), 1.0) ** (-1.0 / (2 * n))
        y_new = 0.5 * (mu * y + zi / mu)
        z_new = 0.5 * (mu * z + yi / mu)
        active = ~_settled(change, prev, tol, eps) & good
        tiny = float(jnp.finfo(a.dtype).tiny)
        new_change = _norm1(y_new - y, True) / jnp.maximum(_norm1(y_new, True), tiny)
        y = jnp.where(active, y_new, y)
        z = jnp.where(active, z_new, z)
        prev = jnp.where(active, change, prev)
        change = jnp.where(active, new_change, change)
        stuck = (k + 1 >= _SQRT_GIVE_UP[0]) & (change > _SQRT_GIVE_UP[1])
        good = good & (ok_y & ok_z | ~active) & ~stuck & jnp.isfinite(change)
        return k + 1, y, z, change, prev, good

    def cond(carry):
        k, _, _, change, prev, good = carry
        return (k < _SQRT_STEPS) & jnp.any(~_settled(change, prev, tol, eps) & good)

    inf = jnp.full(a.shape[2:], jnp.inf, a.dtype)
    start = (0, a, _eye_like(a, True), inf, inf, jnp.ones(a.shape[2:], bool))
    _, y, _, change, prev, good = jax.lax.while_loop(cond, body, start)
    return y, _settled(change, prev, tol, eps) & good & _finite(y)


def _sqrtm_product(a: Array) -> tuple[Array, Array]:
    """The product form of the scaled Denman–Beavers iteration (Higham 2008, eq. 6.29),
    for the second and later roots: ``M₀ = Y₀ = A``, ``M ← ½(I + (μ²M + μ⁻²M⁻¹)/2)``,
    ``Y ← ½ μ Y (I + μ⁻²M⁻¹)``, ``μ = |det M|^{−1/(2n)}``, until ``M = I`` — one inverse a
    step instead of two. Its cancellation near eigenvalues at −1 (see :func:`_sqrtm_db`)
    cannot occur there: a principal root's eigenvalues have arguments in (−π/2, π/2).
    ``a (n, n, B)``; returns ``(Y, converged)``."""
    n = a.shape[0]
    eye = _eye_like(a, True)
    eps = float(jnp.finfo(a.dtype).eps)
    tol = 8 * n * eps

    def body(carry):
        k, m, y, dist, prev, good = carry
        minv, det, ok_inv = _safe_inverse(m, True)
        mu = jnp.where((dist > 1e-2) & ok_inv, jnp.abs(det), 1.0) ** (-1.0 / (2 * n))
        mu2 = mu * mu
        m_new = 0.5 * (eye + 0.5 * (mu2 * m + minv / mu2))
        y_new = 0.5 * mu * _mm(y, eye + minv / mu2, True)
        active = ~_settled(dist, prev, tol, eps) & good
        m = jnp.where(active, m_new, m)
        y = jnp.where(active, y_new, y)
        prev = jnp.where(active, dist, prev)
        dist = jnp.where(active, _norm1(m - eye, True), dist)
        stuck = (k + 1 >= _SQRT_GIVE_UP[0]) & (dist > _SQRT_GIVE_UP[1])
        good = good & (ok_inv | ~active) & ~stuck & jnp.isfinite(dist)
        return k + 1, m, y, dist, prev, good

    def cond(carry):
        k, _, _, dist, prev, good = carry
        return (k < _SQRT_STEPS) & jnp.any(~_settled(dist, prev, tol, eps) & good)

    inf = jnp.full(a.shape[2:], jnp.inf, a.dtype)
    start = (0, a, a, _norm1(a - eye, True), inf, jnp.ones(a.shape[2:], bool))
    _, _, y, dist, prev, good = jax.lax.while_loop(cond, body, start)
    return y, _settled(dist, prev, tol, eps) & good & _finite(y)


def _sqrtm_eig3(a: Array, eig: tuple[Array, Array, Array, Array]
                ) -> tuple[Array, tuple[Array, Array, Array, Array], Array]:
    """The principal square root of 3×3 ``a (3, 3, B)`` (components first) in closed form,
    from its eigenvalues ``eig = (λ₁, c, h, π)`` (:func:`rotjax._matrix._eig3`: ``λ₁`` real,
    the pair ``λ₂,₃ = c ± √h``, and ``π = λ₂λ₃ = c² − h``).

    ``a^{1/2} = r(a)`` for the quadratic ``r`` that interpolates ``√`` at the eigenvalues
    (Hermite interpolation where they repeat; Higham 2008, Def. 1.4). In Newton's form on
    ``λ₂, λ₃, λ₁`` its divided differences are ``1/(s₂ + s₃)`` and
    ``−1/((s₁ + s₂)(s₁ + s₃)(s₂ + s₃))`` (``s_i = √λ_i``, principal: no difference of
    eigenvalues is divided, so repeated eigenvalues need no special case), which gives,
    with ``D = a − cI``,

        a^{1/2} = (D + (c + P) I − (D² − hI) / Q) / S,
        P = s₂s₃ = √π,  S = s₂ + s₃ = √(2(c + P)),  Q = (s₁ + s₂)(s₁ + s₃) = λ₁ + s₁S + P,

    all real (for a complex pair, ``S = 2 Re s₂`` and ``P = |λ₂|``), and ``c + P =
    −h/(P − c)`` for ``c < 0`` without cancellation. The root's eigenvalues follow:
    ``(s₁, S/2, h/S², P)``. One matrix product, against the several inverses of a
    Denman–Beavers root; near a half turn (``S`` small) it loses the ``eps/δ`` that the
    root's conditioning costs any method. ``ok`` is False where no real principal root
    exists (``λ₁ ≤ 0``, ``π ≤ 0``, or the pair on the negative real axis: ``c + P ≤ 0``);
    the root is then the identity. An eigenvalue computed from a nearly defective
    cluster is off by up to ``eps^{1/3}``, which the interpolant carries into the root's
    non-normal part (on ``s(I + N) + 1e-9 E``, ``N`` nilpotent, the logarithm stayed
    within 1e-14 of scipy's in float64, measured); :func:`_logm_dense`'s final check
    that ``e^L`` reproduces the input flags what such an error would spoil."""
    lam1, c, h, prod = eig
    big = jnp.sqrt(jnp.maximum(prod, 0.0))  # P
    cp = jnp.where(c >= 0, c + big, -h / jnp.where(big - c > 0, big - c, 1.0))
    ok = (lam1 > 0) & (prod > 0) & (cp > 0) & jnp.isfinite(cp)
    # where not ok, the values of the identity (λ = 1 thrice): the root is the identity
    s1 = jnp.sqrt(jnp.where(ok, lam1, 1.0))
    ssum = jnp.sqrt(jnp.where(ok, 2.0 * cp, 4.0))
    big = jnp.where(ok, big, 1.0)
    q = jnp.where(ok, lam1, 1.0) + s1 * ssum + big
    eye = _eye_like(a, True)
    d = jnp.where(ok, a, eye) - jnp.where(ok, c, 1.0) * eye
    hh = jnp.where(ok, h, 0.0)
    root = (d + jnp.where(ok, cp, 2.0) * eye - (_mm(d, d, True) - hh * eye) / q) / ssum
    return root, (s1, ssum / 2.0, hh / ssum**2, big), ok


def _alpha(x: Array) -> Array:
    """``α₂(X) = max(‖X²‖₁^{1/2}, ‖X³‖₁^{1/3}) ≤ ‖X‖₁`` for ``x (n, n, B)``: the Padé
    error ``Σ_{k ≥ 2m+1} c_k X^k`` of :func:`_logm_dense` is bounded by
    ``Σ |c_k| α₂^k`` (Al-Mohy and Higham, SIAM J. Matrix Anal. Appl. 31(3), 2009,
    Thm. 4.2, for ``p(p − 1) ≤ 2m + 1``; used for the logarithm by Al-Mohy and Higham
    2012), the scalar error at ``−α₂``: so ``α₂ ≤ θ`` is as safe as ``‖X‖₁ ≤ θ`` and
    often needs a root fewer (for a rotation, ``‖X‖₁`` exceeds the spectral radius by
    up to √3)."""
    x2 = _mm(x, x, True)
    x3 = _mm(x2, x, True)
    return jnp.maximum(jnp.sqrt(_norm1(x2, True)), jnp.cbrt(_norm1(x3, True)))


def _settled(change: Array, prev: Array, tol: float, eps: float) -> Array:
    return (change <= tol) | ((change <= eps**0.5) & (change > 0.25 * prev))


def _root_loop(step, x, u, kk, near, good, state, theta: float, halve):
    """Square roots of the masked batch ``x (n, n, B)`` (translations ``u``) until each is
    within ``θ`` of the identity (``α₂``) or failed, at most :data:`_ROOTS`: ``step(x,
    state, active) -> (root, state', ok)`` takes one root (``state``: whatever it carries
    from root to root; the roots of inactive matrices are discarded). Returns ``(x, u,
    k, near, good)``: the last root, its translation, the number of roots, whether it is
    within ``θ`` of the identity, and whether every root existed."""
    eye = _eye_like(x, True)

    def cond(carry):
        k, x, u, kk, state, near, good = carry
        return (k < _ROOTS) & jnp.any(~near & good)

    def body(carry):
        k, x, u, kk, state, near, good = carry
        active = ~near & good
        root, new, ok = step(x, state, active)
        x = jnp.where(active, root, x)
        state = jax.tree.map(lambda a, b: jnp.where(active, a, b), new, state)
        u = halve(x, u, active)
        kk = kk + active.astype(kk.dtype)
        good = good & (ok | ~active)
        near = near | (_alpha(x - eye) <= theta)
        return k + 1, x, u, kk, state, near, good

    start = (0, x, u, kk, state, near, good)
    _, x, u, kk, _, near, good = jax.lax.while_loop(cond, body, start)
    return x, u, kk, near, good


def _roots_db(a: Array, t: Array, start_ok: Array, theta: float, halve
              ) -> tuple[Array, Array, Array, Array, Array]:
    """The square roots of :func:`_logm_dense` for 4×4 ``a (4, 4, B)`` (returns as
    :func:`_root_loop`): Denman–Beavers, the first by the two-inverse form (accurate near
    eigenvalues at −1), the rest by the product form."""
    eye = _eye_like(a, True)
    x0 = jnp.where(start_ok, a, eye)
    near0 = _alpha(x0 - eye) <= theta
    root, ok1 = _sqrtm_db(jnp.where(near0, eye, x0))
    x1 = jnp.where(near0, x0, root)
    near1 = near0 | (_alpha(x1 - eye) <= theta)

    def step(x, state, active):  # inactive matrices as the identity: the iteration
        root, ok = _sqrtm_product(jnp.where(active, x, eye))  # stops when the rest settle
        return root, state, ok

    return _root_loop(step, x1, halve(x1, t, ~near0), (~near0).astype(jnp.int32), near1,
                      start_ok & (ok1 | near0), (), theta, halve)


def _roots_eig3(a: Array, t: Array, start_ok: Array, theta: float, halve
                ) -> tuple[Array, Array, Array, Array, Array]:
    """The square roots of :func:`_logm_dense` for 3×3 ``a (3, 3, B)`` (returns as
    :func:`_root_loop`): in closed form (:func:`_sqrtm_eig3`), the eigenvalues solved
    once (:func:`rotjax._matrix._eig3`) and carried from root to root.

    Against ``scipy.linalg.logm`` (measured once, while writing it, on 2 000 sheared
    transforms of ``benchmarks/affine.py`` rounded to float32): largest error 9.8e-5
    (1.0e-4 with Denman–Beavers roots), median 5.8e-7 (1.3e-6); on rotations by π − δ in
    float64, 3.1e-12 at δ = 1e-3 (1.2e-11)."""
    eye = _eye_like(a, True)
    x0 = jnp.where(start_ok, a, eye)
    lam1, c, h = _eig3(x0, True)
    # a pair closer to itself than to λ₁ (a rotation near a half turn): read it off the
    # invariant plane (:func:`rotjax._matrix._eig3_pair`) rather than the polynomial
    c2, h2, prod2 = _eig3_pair(x0, lam1, True)
    plane = (lam1 - c) ** 2 > 4.0 * jnp.abs(h)
    eig0 = (lam1, jnp.where(plane, c2, c), jnp.where(plane, h2, h),
            jnp.where(plane, prod2, c * c - h))
    near0 = _alpha(x0 - eye) <= theta
    # The first root, polished by one Newton step ``Y ← ½(Y + Y⁻¹A)``: the closed form is
    # a polynomial in A, so the error from the pair's eigenvalues (h to eps/δ relative,
    # near a half turn by π − δ: what separates the pair) commutes with A and the step
    # squares it (unpolished, in float32, the root had 6× the Denman–Beavers root's error
    # at δ = 0.02). The later roots' eigenvalues no longer depend on h: the pair of the
    # first root has ``h' = h/S² = (c − P)/2``.
    active = ~near0 & start_ok
    root, eig1, ok = _sqrtm_eig3(x0, eig0)
    inv, _, ok_inv = _safe_inverse(root, True)
    polished = 0.5 * (root + _mm(inv, x0, True))
    x1 = jnp.where(active & ok & ok_inv, polished, jnp.where(active, root, x0))
    eig1 = tuple(jnp.where(active, e1, e0) for e1, e0 in zip(eig1, eig0, strict=True))
    near1 = near0 | (_alpha(x1 - eye) <= theta)
    return _root_loop(lambda x, eig, _: _sqrtm_eig3(x, eig), x1, halve(x1, t, active),
                      active.astype(jnp.int32), near1, start_ok & (ok | ~active), eig1,
                      theta, halve)


def _logm_dense(a: Array, t: Array | None = None) -> tuple[Array, Array]:
    """Inverse scaling and squaring (Kenney and Laub 1989; Higham 2001; Al-Mohy and
    Higham, "Improved inverse scaling and squaring algorithms for the matrix logarithm",
    SIAM J. Sci. Comput. 34(4), 2012; Alexa used the same scheme with Denman–Beavers
    roots) on ``a (n, n, B)`` (components first): take ``k`` square roots until
    ``‖A^{1/2^k} − I‖₁ ≤ θ``, then ``log A = 2^k log(I + X)``, ``X = A^{1/2^k} − I``, by
    the Gauss–Legendre form of the ``[m/m]`` Padé approximant,
    ``log(I + X) = Σ_j w_j X (I + x_j X)⁻¹`` (nodes ``x_j`` and weights ``w_j`` on
    [0, 1]). Returns ``(log A, ok)``; where not ok, zeros.

    With ``t (3, c, B)`` (n = 3) it is the logarithm of the block transform
    ``T = [[A, t], [0, I]]``, returned as its top rows ``[L | w]`` (the bottom rows are
    0): each root ``[[S, u], [0, I]]`` of ``T`` has ``S = A^{1/2}`` and
    ``u = (S + I)⁻¹ t``, and with ``X = [[B, b], [0, 0]]`` the Padé terms are
    ``X (I + x X)⁻¹ = [[B C, C b], [0, 0]]``, ``C = (I + x B)⁻¹`` (using
    ``I − x B C = C``). The translation does not count in the roots' distance to the
    identity: the error of a function of a block triangular matrix in its off-diagonal
    block is that of a divided difference on the diagonal blocks' spectra (Higham 2008,
    Thm. 4.12), so the roots stop as for ``A`` alone: fewer, 3×3 roots instead of 4×4
    ones. The residual check is then made on the whole transform (the block form of
    :func:`_expm_affine`)."""
    n = a.shape[0]
    m, theta = _log_pade(a.dtype)
    eye = _eye_like(a, True)
    det = _det_adjugate(a, True)[0]
    start_ok = (det > 0) & _finite(a)
    if t is None:
        t = jnp.zeros_like(a[:, :0])

    def halve(root, u, active):  # the translation of a root of [[S, u], [0, I]]
        if u.shape[1] == 0:
            return u
        return jnp.where(active, _mm(_inverse(root + eye, True), u, True), u)

    if n == 3:
        x, u, kk, near, good = _roots_eig3(a, t, start_ok, theta, halve)
    else:
        x, u, kk, near, good = _roots_db(a, t, start_ok, theta, halve)
    ok = good & near
    xm = jnp.where(ok, jnp.concatenate([x - eye, u], axis=1), 0.0)
    nodes, weights = np.polynomial.legendre.leggauss(m)
    nodes, weights = (nodes + 1.0) / 2.0, weights / 2.0  # on [0, 1]
    nodes, weights = jnp.asarray(nodes, a.dtype), jnp.asarray(weights, a.dtype)

    def node(j, acc):  # a loop, not unrolled: one compiled body for every node
        c = _inverse(eye + nodes[j] * xm[:, :n], True)
        term = _mm(xm[:, :n], c, True)
        if xm.shape[1] > n:
            term = jnp.concatenate([term, _mm(c, xm[:, n:], True)], axis=1)
        return acc + weights[j] * term

    acc = jax.lax.fori_loop(0, m, node, jnp.zeros_like(xm))
    out = acc * jnp.exp2(kk.astype(a.dtype))
    ok = ok & _finite(out)
    # Within a margin of the branch cut (|Im λ| = π: a half turn, up to rounding) the
    # logarithm is ill-posed and the iteration loses its accuracy: flagged. Checked on
    # the 3×3 linear part (exact for 3×3 and affine 4×4 input, whose log's last row is 0).
    margin = float(jnp.finfo(a.dtype).eps) ** 0.25
    imag = _max_imag_eig3(out[:3, :3], True)
    check = _last_row(a, 1.0) if n == 4 else jnp.ones(a.shape[2:], bool)
    ok = ok & ~(check & (imag > np.pi - margin))
    # and a logarithm must reproduce its matrix (near the cut, in float32, the roots can
    # settle on a wrong matrix): ‖e^L − A‖₁ ≤ √eps ‖A‖₁
    if t.shape[1] == 0:
        out = out[:, :n]
        resid = _norm1(_expm_dense(out) - a, True)  # not the block form: any matrix
        scale = _norm1(a, True)
    else:
        whole = jnp.concatenate([a, t], axis=1)
        resid = _norm1(_expm_affine(out) - whole, True)
        cols = jnp.sum(jnp.abs(whole), axis=0)  # the 1-norm of [[A, t], [0, I]]
        scale = jnp.max(cols.at[n:].add(1.0), axis=0)
    ok = ok & (resid <= float(jnp.finfo(a.dtype).eps) ** 0.5 * scale)
    out = jnp.where(ok, out, 0.0)
    if n == 4:
        # exactly 0 in value for affine input, with the derivative of the computed row
        # (so that a perturbation off the affine set still has its derivative)
        last = out[3]
        zeroed = out.at[3].set(last - jax.lax.stop_gradient(last))
        out = jnp.where(_last_row(a, 1.0), zeroed, out)
    return out, ok


def _logm_affine(a: Array) -> tuple[Array, Array]:
    """The logarithm of affine ``a = [[M, t], [0, 1]] (4, 4, B)`` (components first):
    :func:`_logm_dense` of the 3×3 ``M`` carrying ``t``, the bottom row 0."""
    top, ok = _logm_dense(a[:3, :3], a[:3, 3:])
    return jnp.concatenate([top, jnp.zeros_like(a[3:])]), ok


def _logm_kernel(a: Array, form: str | None = None) -> tuple[Array, Array]:
    """``(log a, ok)`` for ``a (n, n, B)``: a chunk of affine 4×4 transforms (last rows
    all ``0 0 0 1``) by :func:`_logm_affine`, any other by :func:`_logm_dense`; ``form``
    as for :func:`_expm_kernel` (None: ``lax.cond`` on the chunk)."""
    if a.shape[0] != 4:
        return _logm_dense(a)
    if form is not None:
        return _logm_affine(a) if form == "affine" else _logm_dense(a)
    return jax.lax.cond(jnp.all(_last_row(a, 1.0)), _logm_affine, _logm_dense, a)


def _logm_impl(a: Array, form: str | None = None) -> tuple[Array, Array]:
    """``(log a, ok)`` for ``a (..., n, n)``."""
    return _batched(lambda c: _logm_kernel(c, form), a, 1.0)


# ------------------------------------------------------- derivatives (custom_jvp)


def _expm_frechet(x: Array) -> Array:
    """The Fréchet derivative of the exponential at every ``x (..., n, n)`` as a linear
    map ``K (..., n², n²)`` on row-major ``vec``: ``vec L_exp(X, E) = K vec E``, by ``n²``
    forward-mode passes through :func:`_expm_dense` (whose derivative is that of a
    polynomial and its squarings: the exact derivative to rounding)."""
    n = x.shape[-1]
    basis = jnp.eye(n * n, dtype=x.dtype).reshape(n * n, n, n)

    def dense(y):  # not the block form: a tangent may leave the affine set
        return _batched(_expm_dense, y, 0.0)

    def one(e):
        return jax.jvp(dense, (x,), (jnp.broadcast_to(e, x.shape),))[1]

    cols = jax.vmap(one)(basis)  # (n², ..., n, n): cols[kl] = L_exp(X, E_kl)
    cols = jnp.moveaxis(cols, 0, -1)  # (..., n, n, n²)
    return cols.reshape(x.shape[:-2] + (n * n, n * n))


def _apply(k: Array, e: Array) -> Array:
    n = e.shape[-1]
    return jnp.einsum("...ij,...j->...i", k, e.reshape(e.shape[:-2] + (n * n,))).reshape(
        e.shape
    )


@functools.partial(jax.custom_jvp, nondiff_argnums=(1,))
def _expm(x: Array, form: str | None = None) -> Array:
    return _expm_impl(x, form)


@_expm.defjvp
def _expm_jvp(form, primals, tangents):
    (x,), (dx,) = primals, tangents
    return _expm_impl(x, form), _apply(_expm_frechet(x), dx)


@functools.partial(jax.custom_jvp, nondiff_argnums=(1,))
def _logm(a: Array, form: str | None = None) -> tuple[Array, Array]:
    return _logm_impl(a, form)


@_logm.defjvp
def _logm_jvp(form, primals, tangents):
    """``L = log A`` inverts the exponential, so ``L_log(A, E) = L_exp(L, ·)⁻¹ E``
    (Higham 2008, §11.1): one solve with the ``n² × n²`` matrix of :func:`_expm_frechet`
    at ``L``, invertible on the principal branch (no two eigenvalues of ``L`` differ by
    ``2πik``, ``k ≠ 0``). Cheaper to compile and run than differentiating the
    iteration. ``L`` comes from :func:`_logm` itself, so that a higher derivative takes
    this rule again rather than differentiate the square roots (whose closed form goes
    through the eigenvalues, not differentiable where they repeat)."""
    (a,), (da,) = primals, tangents
    out, ok = _logm(a, form)
    k = _expm_frechet(out)
    n = a.shape[-1]
    eye = jnp.eye(n * n, dtype=a.dtype)
    k = jnp.where(ok[..., None, None], k, eye)
    flat = da.reshape(da.shape[:-2] + (n * n, 1))
    dout = jnp.linalg.solve(k, flat).reshape(da.shape)
    dout = jnp.where(ok[..., None, None], dout, 0.0)
    return (out, ok), (dout, np.zeros(ok.shape, jax.dtypes.float0))


_logm_jit = jax.jit(_logm, static_argnames="form")
_expm_jit = jax.jit(_expm, static_argnames="form")

_BUCKET_MAX = 1024


def _form(args: tuple, cores: tuple[int, ...], last: float, chunked: bool = False
          ) -> str | None:
    """The branch that the program's ``lax.cond`` takes on the concrete ``args``
    (:func:`_logm_kernel`): ``"affine"`` when every 4×4 matrix among them has last row
    ``0 0 0 last`` (1 for a transform, 0 for a logarithm), ``"dense"`` when one does not
    and the batch is one chunk (``chunked`` False) or when none does; None when there is
    no 4×4 matrix, or for a mixed batch of several chunks (each chunk decides). Read on
    the host: for a batch on an accelerator, one copy of its matrices to host memory per
    eager call."""
    mats = [np.asarray(a) for a, c in zip(args, cores, strict=True)
            if c >= 2 and a.shape[-2:] == (4, 4)]
    if not mats:
        return None
    want = np.array([0.0, 0.0, 0.0, last])
    flags = [np.all(m[..., 3, :] == want, axis=-1) for m in mats]
    if all(np.all(f) for f in flags):
        return "affine"
    if not chunked or not any(np.any(f) for f in flags):
        return "dense"
    return None


def _bucketed(impl, args: tuple, cores: tuple[int, ...], last: float | None = None):
    """``impl(*args)`` with the batch flattened and, on concrete input of at most
    ``1024`` matrices, padded to a power of two (at least 8) by repeating the first entry:
    eager calls then compile a handful of shapes per function and dtype instead of one per
    batch shape (a logarithm costs 1–2 s to compile). ``cores``: the number of trailing
    (non-batch) axes of each argument; every output has one leading batch axis. Under a
    trace the call is direct.

    ``last`` (the last-row entry of an affine input: 1 for a transform, 0 for a
    logarithm): the call is ``impl(*args, form=...)`` with the affine or dense form read
    from the concrete input (:func:`_form`), so that the program holds the one branch it
    runs, not both (half the compile of a 4×4 logarithm). The logarithm's branch is the
    one its ``lax.cond`` would take (the padding repeats an entry); the exponential after
    it (:func:`lerp`, :func:`combine`, …) takes the same form, the dense one being exact
    for any matrix. Under a trace, and for a mixed batch of several chunks, the program
    decides per chunk."""
    kw = {} if last is None else {"form": None}
    if not is_concrete(*args):
        return impl(*args, **kw)
    shapes = [a.shape[: a.ndim - c] for a, c in zip(args, cores, strict=True)]
    batch = tuple(np.broadcast_shapes(*shapes))
    size = math.prod(batch)
    if last is not None and size:
        # the matrices in one logarithm (a stack's or a pair's): more than a chunk's worth
        # run in chunks that decide one by one
        count = sum(size * math.prod(a.shape[a.ndim - c : -2])
                    for a, c in zip(args, cores, strict=True)
                    if c >= 2 and a.shape[-2:] == (4, 4))
        kw = {"form": _form(args, cores, last, chunked=count > _CHUNK)}
    if size == 0 or size > _BUCKET_MAX:
        return impl(*args, **kw)
    padded = max(8, 1 << (size - 1).bit_length())
    flat = []
    for a, c in zip(args, cores, strict=True):
        core = a.shape[a.ndim - c :]
        x = jnp.broadcast_to(a, batch + core).reshape((size,) + core)
        flat.append(jnp.concatenate([x, jnp.broadcast_to(x[:1], (padded - size,) + core)]))
    out = impl(*flat, **kw)
    return jax.tree.map(lambda y: y[:size].reshape(batch + y.shape[1:]), out)


# ----------------------------------------------------------------------- public API


def expm(x: ArrayLike) -> Array:
    """The matrix exponential ``e^X`` of ``x (..., n, n)``, n = 3 or 4.

    Scaling and squaring with a Taylor step (degree 16; the method and its error bound
    at :func:`_expm_impl` and :func:`_taylor`), element-wise, batched; a 4×4 ``x``
    with last row 0 gives an affine matrix with last row exactly ``0 0 0 1``. Finite for
    finite input; differentiable (``grad``, ``jacfwd``, ``jacrev``)."""
    x = _check_square(x, "x")
    return _bucketed(_expm_jit, (x,), (2,), last=0.0)


def logm(m: ArrayLike, return_ok: bool = False) -> Array | tuple[Array, Array]:
    """The principal real logarithm of ``m (..., n, n)``, n = 3 or 4 (module docstring).

    Inverse scaling and squaring with a Gauss–Legendre Padé step (:func:`_logm_dense`):
    the square roots of a 3×3 matrix or of an affine 4×4 transform's linear part in
    closed form from its eigenvalues (:func:`_sqrtm_eig3`, one matrix product a root),
    those of a general 4×4 matrix by Denman–Beavers iterations (at most 16 per root); at
    most 40 roots under ``jit``. A batch takes roots until its slowest matrix is close
    enough to the identity (masked), so its time per matrix grows with its hardest
    member.

    The result ``L`` satisfies ``expm(L) = m`` with the eigenvalues of ``L`` in the strip
    ``|Im λ| < π``; for a rotation ``R(θ n)``, ``θ < π``, it is ``hat(θ n)``
    (:func:`rotjax.hat`). ``return_ok=True`` also returns ``ok (...)``: False where no
    real principal logarithm exists (an eigenvalue on the closed negative real axis:
    ``det ≤ 0``, a half turn, a stretch flipping two axes), where the iteration did not
    converge, near the branch cut, or where ``e^L`` does not reproduce ``m`` (module
    docstring); the value there is the zero matrix, and its derivative 0.
    """
    m = _check_square(m, "m")
    out, ok = _bucketed(_logm_jit, (m,), (2,), last=1.0)
    return (out, ok) if return_ok else out


def add(a: ArrayLike, b: ArrayLike, return_ok: bool = False):
    """Alexa's ``a ⊕ b = expm(logm a + logm b)`` (commutative; the matrix product only
    where ``a`` and ``b`` commute). Batch shapes broadcast; ``ok`` where both logarithms
    are."""
    a, b = _check_square(a, "a"), _check_square(b, "b")
    _same_size(a, b, "a", "b")
    broadcast_batch(("a", a.shape[:-2]), ("b", b.shape[:-2]))
    out, ok = _bucketed(_add, promote(a, b), (2, 2), last=1.0)
    return (out, ok) if return_ok else out


def _logm_pair(a: Array, b: Array, form: str | None) -> tuple[Array, Array, Array]:
    """``(log a, log b, ok_a & ok_b)`` for ``a, b (..., n, n)``. Of one shape (every eager
    call, :func:`_bucketed`), by one logarithm over the stacked pair: one copy of the
    iteration in the program, not two (half the compile; the same work per matrix). Of
    shapes that broadcast (under a trace), by two, so that the smaller side's logarithms
    are not repeated over the other's batch."""
    if a.shape != b.shape:
        la, oka = _logm(a, form)
        lb, okb = _logm(b, form)
        return la, lb, oka & okb
    logs, ok = _logm(jnp.stack([a, b], axis=-3), form)
    return logs[..., 0, :, :], logs[..., 1, :, :], ok[..., 0] & ok[..., 1]


@functools.partial(jax.jit, static_argnames="form")
def _add(a, b, form=None):
    # ``form`` (:func:`_bucketed`) serves the exponential too: the logarithm of an affine
    # transform has last row exactly 0, and the dense exponential is exact for any matrix
    la, lb, ok = _logm_pair(a, b, form)
    return _expm(la + lb, form), ok


def scale(s: ArrayLike, a: ArrayLike, return_ok: bool = False):
    """Alexa's ``s ⊙ a = expm(s · logm a)`` for real ``s (...)`` broadcasting against the
    batch of ``a``: ``s ⊙ R(θ n) = R(sθ n)`` for a rotation with ``|sθ| < π``."""
    a = _check_square(a, "a")
    s = as_float_array(s, "s")
    broadcast_batch(("s", s.shape), ("a", a.shape[:-2]))
    out, ok = _bucketed(_scale, promote(s, a), (0, 2), last=1.0)
    return (out, ok) if return_ok else out


@functools.partial(jax.jit, static_argnames="form")
def _scale(s, a, form=None):
    la, ok = _logm(a, form)
    out = _expm(s[..., None, None] * la, form)
    return out, jnp.broadcast_to(ok, out.shape[:-2])


def _check_stack(ms: ArrayLike, weights: ArrayLike, axis: int) -> tuple[Array, Array, int]:
    """``ms (..., N, n, n)``, ``weights`` broadcasting against ``ms.shape[:-2]`` with the
    sequence along ``axis`` (an axis before the matrix axes); returns the axis as a
    negative index of ``ms``."""
    ms = _check_square(ms, "ms")
    if ms.ndim < 3:
        raise ValueError(f"ms: expected shape (..., N, n, n), got shape {ms.shape}")
    try:
        ax = operator.index(axis)
    except TypeError:
        raise TypeError(f"axis: expected an integer, got {type(axis).__name__}") from None
    ax = ax if ax < 0 else ax - ms.ndim
    if not -ms.ndim <= ax <= -3:
        raise ValueError(
            f"axis: expected an axis of ms before its two matrix axes, in [{-ms.ndim}, -3] "
            f"or [0, {ms.ndim - 3}] for ms of shape {ms.shape}, got {axis}"
        )
    w = as_float_array(weights, "weights")
    try:
        np.broadcast_shapes(w.shape, ms.shape[:-2])
    except ValueError:
        raise ValueError(
            f"weights: expected a shape broadcasting against ms.shape[:-2] = "
            f"{ms.shape[:-2]} (the sequence along axis {axis}), got shape {w.shape}"
        ) from None
    check_finite(w, "weights")
    return ms, w, ax


def combine(ms: ArrayLike, weights: ArrayLike, axis: int = -3, return_ok: bool = False):
    """Alexa's linear combination ``⊕_i w_i ⊙ m_i = expm(Σ_i w_i logm m_i)``, weights as
    given (not normalized, as Alexa defines it). ``ms (..., N, n, n)`` with the sequence
    along ``axis`` (default ``-3``), ``weights`` broadcasting against ``ms.shape[:-2]``;
    result ``(..., n, n)``, ``ok`` where every term's logarithm is.

    Commutative in its terms (a sum of logarithms), but on rotations it is exponential-map
    interpolation about the identity, not about the inputs: its path and speed depend on
    where the identity is (docs/seed-claims.md).
    """
    ms, w, ax = _check_stack(ms, weights, axis)
    ms, w = promote(ms, w)
    w = jnp.moveaxis(jnp.broadcast_to(w, ms.shape[:-2]), ax + 2, -1)
    out, ok = _bucketed(_combine, (jnp.moveaxis(ms, ax, -3), w), (3, 1), last=1.0)
    return (out, ok) if return_ok else out


@functools.partial(jax.jit, static_argnames="form")
def _combine(ms, w, form=None):
    logs, ok = _logm(ms, form)
    return _expm(jnp.sum(w[..., None, None] * logs, axis=-3), form), jnp.all(ok, axis=-1)


def lerp(m0: ArrayLike, m1: ArrayLike, t: ArrayLike, return_ok: bool = False):
    """Alexa's interpolation ``expm((1 − t) logm m0 + t logm m1)``: :func:`combine` with
    weights ``1 − t`` and ``t``. ``t (...)`` broadcasts against the batch."""
    m0, m1, t = _check_pair(m0, m1, t)
    out, ok = _bucketed(_lerp, promote(m0, m1, t), (2, 2, 0), last=1.0)
    return (out, ok) if return_ok else out


@functools.partial(jax.jit, static_argnames="form")
def _lerp(m0, m1, t, form=None):
    l0, l1, ok = _logm_pair(m0, m1, form)
    tt = t[..., None, None]
    out = _expm((1.0 - tt) * l0 + tt * l1, form)
    return out, jnp.broadcast_to(ok, out.shape[:-2])


def _check_pair(m0: ArrayLike, m1: ArrayLike, t: ArrayLike) -> tuple[Array, Array, Array]:
    m0, m1 = _check_square(m0, "m0"), _check_square(m1, "m1")
    _same_size(m0, m1, "m0", "m1")
    t = as_float_array(t, "t")
    broadcast_batch(("m0", m0.shape[:-2]), ("m1", m1.shape[:-2]), ("t", t.shape))
    return m0, m1, t


def _same_size(a: Array, b: Array, na: str, nb: str) -> None:
    if a.shape[-1] != b.shape[-1]:
        raise ValueError(
            f"{na} and {nb}: expected matrices of one size, got {a.shape[-2:]} and "
            f"{b.shape[-2:]}"
        )


# ------------------------------------------------------------------- decomposition

_POLAR_STEPS = 12


def _polar_rotation(a: Array) -> Array:
    """The orthogonal polar factor ``R`` of ``a (..., 3, 3)`` (``det a > 0``) by the scaled
    Newton iteration ``X ← ½(ζ X + ζ⁻¹ X^{−T})``, ``ζ = |det X|^{−1/3}`` (Higham,
    "Computing the polar decomposition, with applications", SIAM J. Sci. Stat. Comput.
    7(4), 1986, with determinant scaling): quadratic convergence; a fixed 12 steps (so
    that reverse-mode autodiff traverses it), far more than needed for condition
    numbers below 10⁶."""

    def step(_, x):
        det, adj = _det_adjugate(x)
        det = jnp.where(det > 0, det, 1.0)
        zeta = det ** (-1.0 / 3.0)
        inv_t = jnp.swapaxes(adj, -1, -2) / det[..., None, None]
        return 0.5 * (zeta[..., None, None] * x + inv_t / zeta[..., None, None])

    return jax.lax.fori_loop(0, _POLAR_STEPS, step, a)


def _check_polar(m: ArrayLike, name: str) -> Array:
    m = _check_square(m, name)
    if is_concrete(m):
        d = np.linalg.det(np.asarray(m[..., :3, :3], float)).reshape(-1)
        if np.any(d <= 0):
            raise ValueError(
                f"{name}: expected a linear part with positive determinant (no "
                f"reflection), got determinant {float(d[np.argmax(d <= 0)]):.3g}"
            )
    return m


def polar(m: ArrayLike) -> tuple[Array, Array, Array]:
    """The polar decomposition of ``m (..., 3, 3)`` or a 4×4 affine ``m``:
    ``(q (..., 4), stretch (..., 3, 3), translation (..., 3))`` with linear part
    ``as_matrix(q) @ stretch``, ``stretch`` symmetric positive definite, ``translation``
    zero for 3×3 input (Shoemake and Duff 1992, without their optional spin/scale
    factorization of the stretch). Requires ``det > 0`` of the linear part (a reflection
    has no rotation factor): on concrete input a ValueError otherwise; under ``jit``
    such an entry gives a finite but meaningless result.
    """
    return _bucketed(_polar, (_check_polar(m, "m"),), (2,))


@jax.jit
def _polar(m: Array) -> tuple[Array, Array, Array]:
    lin = m[..., :3, :3]
    r = _polar_rotation(lin)
    s = _mm(jnp.swapaxes(r, -1, -2), lin)
    s = 0.5 * (s + jnp.swapaxes(s, -1, -2))
    t = m[..., :3, 3] if m.shape[-1] == 4 else jnp.zeros(m.shape[:-2] + (3,), m.dtype)
    return from_matrix(r), s, t


def from_polar(q: ArrayLike, stretch: ArrayLike, translation: ArrayLike | None = None) -> Array:
    """``as_matrix(q) @ stretch`` (3×3), or the 4×4 affine matrix with that linear part and
    ``translation (..., 3)``. Batch shapes broadcast."""
    q = check_last(q, 4, "q")
    stretch = as_float_array(stretch, "stretch")
    if stretch.ndim < 2 or stretch.shape[-2:] != (3, 3):
        raise ValueError(f"stretch: expected shape (..., 3, 3), got shape {stretch.shape}")
    named = [("q", q.shape[:-1]), ("stretch", stretch.shape[:-2])]
    if translation is None:
        broadcast_batch(*named)
        return _bucketed(lambda a, b: _from_polar(a, b, None), promote(q, stretch), (1, 2))
    t = check_last(translation, 3, "translation")
    broadcast_batch(*named, ("translation", t.shape[:-1]))
    return _bucketed(_from_polar, promote(q, stretch, t), (1, 2, 1))


@jax.jit
def _from_polar(q: Array, stretch: Array, t: Array | None) -> Array:
    lin = _mm(as_matrix(q), stretch)
    if t is None:
        return lin
    batch = jnp.broadcast_shapes(lin.shape[:-2], t.shape[:-1])
    lin = jnp.broadcast_to(lin, batch + (3, 3))
    t = jnp.broadcast_to(t, batch + (3,))
    top = jnp.concatenate([lin, t[..., :, None]], axis=-1)
    bottom = jnp.broadcast_to(jnp.asarray([0.0, 0.0, 0.0, 1.0], lin.dtype), batch + (1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


def _spd_exp(ls: Array) -> Array:
    """``expm`` of a symmetric matrix, symmetrized against rounding."""
    return _expm(0.5 * (ls + jnp.swapaxes(ls, -1, -2)))


def decomposed_lerp(m0: ArrayLike, m1: ArrayLike, t: ArrayLike) -> Array:
    """Interpolate the parts of two transforms, each in its own space (Shoemake and Duff
    1992; the seed's §6–§7 advice): rotation by :func:`rotjax.slerp` (shortest way:
    torque-minimal and constant speed), stretch by the log-Euclidean
    ``expm((1 − t) log S0 + t log S1)`` (both logarithms exist, ``S`` being positive
    definite), translation linearly. ``m0, m1`` as for :func:`polar`; ``t (...)``."""
    m0, m1, t = _check_pair(_check_polar(m0, "m0"), _check_polar(m1, "m1"), t)
    return _bucketed(_decomposed_lerp, promote(m0, m1, t), (2, 2, 0))


@jax.jit
def _decomposed_lerp(m0, m1, t):
    q0, s0, t0 = _polar(m0)
    q1, s1, t1 = _polar(m1)
    q = slerp(q0, q1, t)
    tt = t[..., None]
    ls = (1.0 - tt[..., None]) * _logm(s0)[0] + tt[..., None] * _logm(s1)[0]
    tr = (1.0 - tt) * t0 + tt * t1
    return _from_polar(q, _spd_exp(ls), tr if m0.shape[-1] == 4 else None)


def decomposed_combine(ms: ArrayLike, weights: ArrayLike, axis: int = -3) -> Array:
    """The decomposed counterpart of :func:`combine`: rotations by
    :func:`rotjax.blend_nlerp` (weights normalized, the inputs aligned to the first's
    hemisphere), stretches log-Euclidean ``expm(Σ w_i log S_i)`` and translations
    ``Σ w_i t_i``, weights as given (so that weights summing to 1 give an affine
    combination, as in :func:`combine`). ``ms (..., N, n, n)``, sequence along ``axis``."""
    ms, w, ax = _check_stack(ms, weights, axis)
    _check_polar(ms, "ms")
    ms, w = promote(ms, w)
    w = jnp.moveaxis(jnp.broadcast_to(w, ms.shape[:-2]), ax + 2, -1)
    return _bucketed(_decomposed_combine, (jnp.moveaxis(ms, ax, -3), w), (3, 1))


@jax.jit
def _decomposed_combine(ms, w):
    q, s, t = _polar(ms)
    qb = blend_nlerp(q, w, axis=-2)
    sb = _spd_exp(jnp.sum(w[..., None, None] * _logm(s)[0], axis=-3))
    tb = jnp.sum(w[..., None] * t, axis=-2)
    return _from_polar(qb, sb, tb if ms.shape[-1] == 4 else None)


# bfloat16 and float16 compute in float32 (rotjax._dtypes)
accept_sixteen_bit(globals(), __all__)
