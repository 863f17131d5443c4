"""Small dense matrices ``(..., n, n)``, n = 3 or 4 (any n where noted), element-wise.

Private kernels for :mod:`rotjax.affine` and :mod:`rotjax._banded`: products as unrolled
sums of ``n`` outer products and inverses by cofactors, so that a batch of small matrices
compiles to fused element-wise loops on every backend, instead of a loop of tiny LAPACK or
GEMM calls (several times slower on CPU for 3×3 and 4×4).

**Two layouts.** Every kernel takes ``lead=False``: matrices ``(..., n, n)``, the batch
first, as everywhere in rotjax. With ``lead=True`` they are ``(n, n, ...)``, the
components first and the batch last, so that each entry ``m[r, k]`` is one contiguous
batch vector and the unrolled arithmetic is plain vector arithmetic. :mod:`rotjax.affine`
iterates in that layout (README, "Transforms", for what it gained). Products stay outer
products in both layouts: written entry by entry (``n²`` sums), they ran about 25 %
faster in the lead layout but took 2.6× as long to compile (one measurement, on
:mod:`rotjax.affine`'s ``expm`` and ``logm``). The cofactor arithmetic is written once,
on nested lists of entries (:func:`_entries`, :func:`_assemble`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rotjax._arrays import Array
from rotjax._quat import _hemisphere_sign


def _entries(m: Array, lead: bool = False) -> list[list[Array]]:
    """``m``'s entries as nested lists ``[r][k]`` of batch arrays."""
    rows, cols = (m.shape[0], m.shape[1]) if lead else (m.shape[-2], m.shape[-1])
    if lead:
        return [[m[r, k] for k in range(cols)] for r in range(rows)]
    return [[m[..., r, k] for k in range(cols)] for r in range(rows)]


def _assemble(rows: list[list[Array]], lead: bool = False) -> Array:
    """The inverse of :func:`_entries`."""
    if lead:
        return jnp.stack([jnp.stack(r) for r in rows])
    return jnp.stack([jnp.stack(r, -1) for r in rows], -2)


def _batch(v: Array, lead: bool = False) -> Array:
    """A per-matrix value ``(...)`` shaped to broadcast against the matrices."""
    return v if lead else v[..., None, None]


def _mm(a: Array, b: Array, lead: bool = False) -> Array:
    """``a @ b`` for ``(..., n, m) @ (..., m, p)`` (with ``lead``, ``(n, m, ...) @
    (m, p, ...)``): ``Σ_k a[:, k] b[k, :]``, unrolled as ``m`` outer products."""
    if lead:
        out = a[:, 0][:, None] * b[0][None]
        for k in range(1, a.shape[1]):
            out = out + a[:, k][:, None] * b[k][None]
        return out
    out = a[..., :, 0:1] * b[..., 0:1, :]
    for k in range(1, a.shape[-1]):
        out = out + a[..., :, k : k + 1] * b[..., k : k + 1, :]
    return out


def _mm_summed(x: Array, y: Array) -> Array:
    """``x @ y`` for ``(..., n, m) @ (..., m, p)`` as one broadcast product and a sum over
    ``m``, which XLA fuses with the arithmetic around it. For :mod:`rotjax._banded`'s
    block LU, whose scans multiply single 3 × 3 blocks: there a ``dot`` a block is a call
    of its own, and :func:`_mm`'s slices are more operations. Factor and solve of a band
    of 103 × 7 blocks (float32, jitted; a `/tmp` script, medians of 300 calls alternated
    with the ``@`` form): 0.150 ms against 0.571 ms, compiled in 0.41 s against 0.77 s,
    the same results to the bit; with :func:`_mm`, 0.48 ms against 0.62 ms in a run of
    the same kind."""
    return jnp.sum(x[..., :, :, None] * y[..., None, :, :], axis=-2)


def _mv_summed(m: Array, v: Array) -> Array:
    """``m @ v`` for ``(..., n, m) @ (..., m)``, as :func:`_mm_summed`."""
    return jnp.sum(m * v[..., None, :], axis=-1)


def _eye_like(a: Array, lead: bool = False) -> Array:
    """The identity, or with ``a`` non-square the ``eye(rows, cols)``, broadcast to ``a``."""
    if lead:
        eye = jnp.eye(a.shape[0], a.shape[1], dtype=a.dtype)
        return jnp.broadcast_to(eye.reshape(a.shape[:2] + (1,) * (a.ndim - 2)), a.shape)
    return jnp.broadcast_to(jnp.eye(a.shape[-2], a.shape[-1], dtype=a.dtype), a.shape)


def _norm1(a: Array, lead: bool = False) -> Array:
    """The 1-norm (largest column sum of ``|a|``), ``(...)``."""
    if lead:
        return jnp.max(jnp.sum(jnp.abs(a), axis=0), axis=0)
    return jnp.max(jnp.sum(jnp.abs(a), axis=-2), axis=-1)


def _det_adjugate(m: Array, lead: bool = False) -> tuple[Array, Array]:
    """``(det m, adj m)`` for n = 3 or 4 (``m⁻¹ = adj m / det m``), by cofactors."""
    n = m.shape[0] if lead else m.shape[-1]
    if n not in (3, 4):
        raise ValueError(f"expected 3×3 or 4×4 matrices, got {n}×{n}")
    det, rows = _det_adjugate_entries(_entries(m, lead))
    return det, _assemble(rows, lead)


def _det_adjugate_entries(a: list[list[Array]]) -> tuple[Array, list[list[Array]]]:
    """:func:`_det_adjugate` on entries ``a[r][k]``."""
    if len(a) == 3:
        (a_, b, c), (d, e, f), (g, h, i) = a
        co = (e * i - f * h, f * g - d * i, d * h - e * g)
        rows = [
            [co[0], c * h - b * i, b * f - c * e],
            [co[1], a_ * i - c * g, c * d - a_ * f],
            [co[2], b * g - a_ * h, a_ * e - b * d],
        ]
        return a_ * co[0] + b * co[1] + c * co[2], rows
    # The 2×2 minors of the top two rows (s) and of the bottom two rows (c): the
    # Laplace expansion along the first two rows (e.g. Eberly, "The Laplace expansion
    # theorem: computing the determinants and inverses of matrices", 2008).
    s0 = a[0][0] * a[1][1] - a[1][0] * a[0][1]
    s1 = a[0][0] * a[1][2] - a[1][0] * a[0][2]
    s2 = a[0][0] * a[1][3] - a[1][0] * a[0][3]
    s3 = a[0][1] * a[1][2] - a[1][1] * a[0][2]
    s4 = a[0][1] * a[1][3] - a[1][1] * a[0][3]
    s5 = a[0][2] * a[1][3] - a[1][2] * a[0][3]
    c5 = a[2][2] * a[3][3] - a[3][2] * a[2][3]
    c4 = a[2][1] * a[3][3] - a[3][1] * a[2][3]
    c3 = a[2][1] * a[3][2] - a[3][1] * a[2][2]
    c2 = a[2][0] * a[3][3] - a[3][0] * a[2][3]
    c1 = a[2][0] * a[3][2] - a[3][0] * a[2][2]
    c0 = a[2][0] * a[3][1] - a[3][0] * a[2][1]
    det = s0 * c5 - s1 * c4 + s2 * c3 + s3 * c2 - s4 * c1 + s5 * c0
    rows = [
        [
            a[1][1] * c5 - a[1][2] * c4 + a[1][3] * c3,
            -a[0][1] * c5 + a[0][2] * c4 - a[0][3] * c3,
            a[3][1] * s5 - a[3][2] * s4 + a[3][3] * s3,
            -a[2][1] * s5 + a[2][2] * s4 - a[2][3] * s3,
        ],
        [
            -a[1][0] * c5 + a[1][2] * c2 - a[1][3] * c1,
            a[0][0] * c5 - a[0][2] * c2 + a[0][3] * c1,
            -a[3][0] * s5 + a[3][2] * s2 - a[3][3] * s1,
            a[2][0] * s5 - a[2][2] * s2 + a[2][3] * s1,
        ],
        [
            a[1][0] * c4 - a[1][1] * c2 + a[1][3] * c0,
            -a[0][0] * c4 + a[0][1] * c2 - a[0][3] * c0,
            a[3][0] * s4 - a[3][1] * s2 + a[3][3] * s0,
            -a[2][0] * s4 + a[2][1] * s2 - a[2][3] * s0,
        ],
        [
            -a[1][0] * c3 + a[1][1] * c1 - a[1][2] * c0,
            a[0][0] * c3 - a[0][1] * c1 + a[0][2] * c0,
            -a[3][0] * s3 + a[3][1] * s1 - a[3][2] * s0,
            a[2][0] * s3 - a[2][1] * s1 + a[2][2] * s0,
        ],
    ]
    return det, rows


def _inverse(m: Array, lead: bool = False) -> Array:
    """``m⁻¹`` for n = 3 or 4 by cofactors; ``jnp.linalg.inv`` for other sizes
    (trailing layout only)."""
    if not lead and m.shape[-1] not in (3, 4):
        return jnp.linalg.inv(m)
    det, adj = _det_adjugate(m, lead)
    return adj / _batch(det, lead)


def _safe_inverse(m: Array, lead: bool = False) -> tuple[Array, Array, Array]:
    """``(m⁻¹, det m, good)``: ``good (...)`` is False where ``m`` is singular to working
    precision squared (``|det m| ≤ eps²·‖m‖₁ⁿ``: the inverse's entries stay below
    ``1/(eps² ‖m‖₁)``), and there the identity is returned instead, so that no inf or
    NaN enters an iteration (or its derivatives). Nearly singular matrices pass: an
    iteration must judge its own convergence."""
    det, adj = _det_adjugate(m, lead)
    n = m.shape[0] if lead else m.shape[-1]
    eps = float(jnp.finfo(m.dtype).eps)
    good = jnp.abs(det) > eps * eps * _norm1(m, lead) ** n
    good = good & jnp.isfinite(det)
    safe = _batch(jnp.where(good, det, 1.0), lead)
    return jnp.where(_batch(good, lead), adj / safe, _eye_like(m, lead)), det, good


def _depressed(m: Array, lead: bool = False) -> tuple[Array, Array, Array]:
    """``(σ, p, q)``: the characteristic polynomial of real 3×3 ``m`` shifted by
    ``σ = tr m / 3``, ``x³ + px + q`` with ``x = λ − σ``: ``p`` the sum of the principal 2×2
    minors of ``B = m − σI`` and ``q = −det B`` (shifted first, so that no ``(tr m)²``
    cancels against the minors)."""
    e = _entries(m, lead)
    sigma = (e[0][0] + e[1][1] + e[2][2]) / 3.0
    b = [[e[r][k] - sigma if r == k else e[r][k] for k in range(3)] for r in range(3)]
    p = (
        b[0][0] * b[1][1] - b[0][1] * b[1][0]
        + b[0][0] * b[2][2] - b[0][2] * b[2][0]
        + b[1][1] * b[2][2] - b[1][2] * b[2][1]
    )
    return sigma, p, -_det_adjugate_entries(b)[0]


def _cardano(p: Array, q: Array) -> tuple[Array, Array, Array]:
    """``(one, u, v)`` for ``x³ + px + q``: ``one`` where ``D = q²/4 + p³/27 > 0`` (one real
    root ``u + v`` and the pair ``−(u + v)/2 ± i(√3/2)(u − v)``), with
    ``u = ∛(−q/2 − sgn(q)√D)`` (the term without cancellation) and ``v = −p/(3u)``."""
    d = q * q / 4.0 + p**3 / 27.0
    one = d > 0
    sd = jnp.sqrt(jnp.where(one, d, 0.0))
    u = jnp.cbrt(-q / 2.0 - jnp.where(q < 0, -sd, sd))
    safe_u = jnp.where(u == 0, 1.0, u)
    v = jnp.where(u == 0, 0.0, -p / (3.0 * safe_u))  # u = 0 only where p = q = 0
    return one, u, v


def _eig3(m: Array, lead: bool = False) -> tuple[Array, Array, Array]:
    """The eigenvalues of real 3×3 ``m`` as ``(λ₁, c, h)``, each ``(...)``: a real
    eigenvalue ``λ₁`` (the largest, when all three are real) and the other two
    ``c ± √h``, a complex pair ``c ± i√(−h)`` where ``h < 0``.

    From :func:`_depressed`'s ``x³ + px + q``: where it has one real root, Cardano's
    (:func:`_cardano`), so ``h = −¾(u − v)²``. Otherwise all three are real:
    ``x_k = 2r cos(φ/3 − 2πk/3)``, ``r = √(−p/3)``, ``cos φ = −q/(2r³)``; ``x₀`` is the
    largest and the other two are ``−x₀/2 ± √3 r sin(φ/3)``, so ``h = 3r² sin²(φ/3)``.
    Neither form divides by a difference of eigenvalues: ``h`` keeps its relative
    accuracy as a pair closes up."""
    sigma, p, q = _depressed(m, lead)
    one, u, v = _cardano(p, q)
    r2 = jnp.maximum(-p / 3.0, 0.0)
    r = jnp.sqrt(r2)
    safe_r = jnp.where(r == 0, 1.0, r)
    cos_phi = jnp.clip(jnp.where(r == 0, 1.0, -q / (2.0 * safe_r**3)), -1.0, 1.0)
    third = jnp.arccos(cos_phi) / 3.0
    x1 = jnp.where(one, u + v, 2.0 * r * jnp.cos(third))
    h = jnp.where(one, -0.75 * (u - v) ** 2, 3.0 * r2 * jnp.sin(third) ** 2)
    return sigma + x1, sigma - x1 / 2.0, h


def _eig3_pair(m: Array, lam1: Array, lead: bool = False) -> tuple[Array, Array, Array]:
    """``(c, h, π)`` of the eigenvalue pair ``c ± √h`` of real 3×3 ``m`` other than its
    real eigenvalue ``lam1`` (``π = λ₂λ₃``), from the restriction of ``m`` to the pair's
    invariant plane instead of the characteristic polynomial. That plane is the
    orthogonal complement of the left eigenvector ``w`` of ``lam1`` (``wᵀm = λ₁wᵀ``, so
    ``wᵀ(mx) = 0`` whenever ``wᵀx = 0``), which the columns of ``m − λ₁I`` span and
    whose cross product gives ``w``; with an orthonormal basis ``U`` (3×2) of it the pair
    are the eigenvalues of the 2×2 ``Uᵀ m U = [[α, β], [γ, δ]]``: ``c = (α + δ)/2``,
    ``h = ((α − δ)/2)² + βγ``.

    The polynomial's roots near a double root are as sensitive as ``√eps`` (for a pair
    ``δ`` apart, ``eps/δ``, so ``h ≈ −δ²`` loses ``eps/δ²`` relative accuracy: the
    square roots of a rotation by ``π − δ`` in :func:`rotjax.affine._sqrtm_eig3` lost a
    digit at ``δ = 0.01``); this form loses ``eps/δ`` there, what the matrix's own
    conditioning allows. It needs ``lam1`` well separated from the pair (its left
    eigenvector is then well conditioned)."""
    e = _entries(m, lead)
    cols = [[e[r][k] - lam1 if r == k else e[r][k] for r in range(3)] for k in range(3)]

    def cross(a, b):
        return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]

    def dot(a, b):
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    def longest(vectors):  # the longest of three vectors, and its squared length
        lens = [dot(v, v) for v in vectors]
        first = lens[0] >= lens[1]
        v = [jnp.where(first, a, b) for a, b in zip(vectors[0], vectors[1], strict=True)]
        n = jnp.where(first, lens[0], lens[1])
        last = lens[2] > n
        return ([jnp.where(last, a, b) for a, b in zip(vectors[2], v, strict=True)],
                jnp.where(last, lens[2], n))

    # w: the longest of the three cross products of the columns; u1: the longest column
    w, _ = longest([cross(cols[1], cols[2]), cross(cols[2], cols[0]), cross(cols[0], cols[1])])
    u1, un = longest(cols)
    u1 = [x / jnp.sqrt(jnp.where(un > 0, un, 1.0)) for x in u1]
    u2 = cross(w, u1)
    n2 = dot(u2, u2)
    u2 = [x / jnp.sqrt(jnp.where(n2 > 0, n2, 1.0)) for x in u2]

    def apply(u):  # m u
        return [e[r][0] * u[0] + e[r][1] * u[1] + e[r][2] * u[2] for r in range(3)]

    mu1, mu2 = apply(u1), apply(u2)
    a, b, g, d = dot(u1, mu1), dot(u1, mu2), dot(u2, mu1), dot(u2, mu2)
    half = (a - d) / 2.0
    return (a + d) / 2.0, half * half + b * g, a * d - b * g


def _max_imag_eig3(m: Array, lead: bool = False) -> Array:
    """The largest ``|Im λ|`` over the eigenvalues of real 3×3 ``m``, ``(...)``: 0 when all
    are real, else ``(√3/2)|u − v|`` (:func:`_cardano`; no trigonometric branch)."""
    one, u, v = _cardano(*_depressed(m, lead)[1:])
    return jnp.where(one, (3.0**0.5 / 2.0) * jnp.abs(u - v), 0.0)


@jax.custom_jvp
def _smallest_eigenvector(m: Array) -> Array:
    """The unit eigenvector ``q (..., 4)`` of the smallest eigenvalue of the symmetric
    ``m (..., 4, 4)`` (``eigh``), in the ``w ≥ 0`` hemisphere (:func:`rotjax.canonicalize`)."""
    _, v = jnp.linalg.eigh(m)
    q = v[..., :, 0]
    return q * _hemisphere_sign(q)[..., None]


@_smallest_eigenvector.defjvp
def _smallest_eigenvector_jvp(primals, tangents):
    """``dq = −(A − λI)⁺ dA q``, the first-order perturbation of a simple eigenvector
    (``λ = qᵀAq``; the pseudo-inverse on the complement of ``q``), solved as ``−M⁻¹ (I −
    qqᵀ) dA q`` with ``M = A − λI + qqᵀ`` (regular when ``λ`` is simple), by cofactors.
    Where ``λ`` is repeated (``M`` singular to working precision) the eigenvector is not
    unique nor differentiable and the tangent is zero. No derivative of ``eigh`` is taken
    (infinite at repeated eigenvalues), so higher derivatives stay finite."""
    (m,), (dm,) = primals, tangents
    q = _smallest_eigenvector(m)
    mq = jnp.sum(m * q[..., None, :], -1)
    lam = jnp.sum(q * mq, -1)
    eye = jnp.eye(4, dtype=m.dtype)
    qq = q[..., :, None] * q[..., None, :]
    shifted = m - lam[..., None, None] * eye + qq
    inv, _, good = _safe_inverse(shifted)
    r = jnp.sum(dm * q[..., None, :], -1)  # dA q
    r = r - q * jnp.sum(q * r, -1)[..., None]
    dq = -jnp.sum(inv * r[..., None, :], -1)
    return q, jnp.where(good[..., None], dq, 0.0)
