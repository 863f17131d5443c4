"""Kim–Kim–Shin cumulative cubic B-splines on SO(3), with non-uniform knots."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from rotjax._arrays import Array, ArrayLike, cross3
from rotjax._lie import _exp, _jacobian, _log
from rotjax._matrix import _mm
from rotjax._neighbors import _unflip
from rotjax._quat import _conj, _mul, _rotate
from rotjax.spline._base import AbstractSpline, check_knots, horner, horner_rates

__all__ = ["CumulativeBSpline"]

# Points at which each span's basis is sampled, and the inverse Vandermonde matrix that
# turns the four samples into power-basis coefficients in u (a cubic is fixed by four).
_U = np.array([0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0])
_VINV = np.linalg.inv(np.vander(_U, 4, increasing=True))


def knot_vector(times: Array) -> Array:
    """The open (clamped) knot vector ``(K + 4,)``: ``times[0]`` and ``times[-1]`` four
    times each and the interior knots ``times[2:-2]``."""
    first = jnp.repeat(times[:1], 4)
    last = jnp.repeat(times[-1:], 4)
    return jnp.concatenate([first, times[2:-2], last])


def _span_basis(knots: Array, x: Array) -> Array:
    """The four non-zero cubic B-spline basis functions ``N_{j−3..j}`` ``(S, P, 4)`` on
    each span ``j = 3 … K−1`` at points ``x (S, P)`` (Piegl and Tiller, *The NURBS Book*,
    Algorithm A2.2; its divisors are knot differences that contain the span, so they are
    non-zero for a non-empty span)."""
    s = x.shape[0]
    j = np.arange(3, 3 + s)
    left = [None] + [x - knots[j + 1 - r][:, None] for r in range(1, 4)]
    right = [None] + [knots[j + r][:, None] - x for r in range(1, 4)]
    n = [jnp.ones_like(x)]
    for r in range(1, 4):
        saved = jnp.zeros_like(x)
        nxt = []
        for k in range(r):
            temp = n[k] / (right[k + 1] + left[r - k])
            nxt.append(saved + right[k + 1] * temp)
            saved = left[r - k] * temp
        n = nxt + [saved]
    return jnp.stack(n, axis=-1)


class CumulativeBSpline(AbstractSpline):
    """Cumulative cubic B-spline on SO(3) (Kim, Kim and Shin, "A general construction
    scheme for unit quaternion curves with simple high order derivatives", SIGGRAPH 1995,
    eq. 6), on a non-uniform open knot vector.

    With control points ``q_0 … q_{K−1}`` (the keys, unflipped), ``ω_i = log(q_{i−1}* ⊗ q_i)``
    and the cumulative basis ``B̃_i = Σ_{l ≥ i} N_l`` of the cubic B-spline basis ``N_l`` on
    the knots of :func:`knot_vector`,

        q(t) = q_0 ⊗ Π_{i=1}^{K−1} exp(B̃_i(t) ω_i).

    On the span ``[τ_j, τ_{j+1})`` only ``N_{j−3} … N_j`` are non-zero, so ``B̃_i = 1`` for
    ``i ≤ j − 3`` and 0 for ``i > j``, and the product telescopes to
    ``q_{j−3} ⊗ exp(B̃_{j−2} ω_{j−2}) ⊗ exp(B̃_{j−1} ω_{j−1}) ⊗ exp(B̃_j ω_j)``: three
    exponentials a sample. Each span's three cumulative basis cubics are stored as
    power-basis coefficients ``basis (K−3, 4, 3)`` in the span's ``u``.

    ``CumulativeBSpline(times (K,), keys (..., K, 4))``, ``K >= 4``. The breakpoints
    (:attr:`breaks`) are ``times[0], times[2:-2], times[-1]``: ``times[1]`` and
    ``times[-2]`` shape the knot vector only through its count, as in docs/api.md. The curve
    starts at the first key and ends at the last, approximates the others, and is C²
    (rotation, angular velocity and acceleration continuous at every breakpoint).
    Differentiable in ``keys`` and ``times``.
    """

    interpolating = False
    key_support = 4

    times: Array
    keys: Array
    increments: Array
    basis: Array

    shared_fields = ("times", "basis")

    def __init__(self, times: ArrayLike, keys: ArrayLike):
        times, keys = check_knots(times, keys, min_keys=4)
        self.times = times
        self.keys, self.increments, self.basis = _fit(times, keys)

    @classmethod
    def first_key(cls, segment: Array, num_keys: int) -> Array:
        """Span ``s`` of the breakpoints uses control points ``s … s + 3``."""
        return segment

    @classmethod
    def breakpoints(cls, times: Array) -> Array:
        """``times[0], times[2:-2], times[-1]``: the distinct knots, ``(K − 2,)``."""
        return jnp.concatenate([times[:1], times[2:-2], times[-1:]])

    @staticmethod
    def times_for(breaks: ArrayLike) -> Array:
        """Knot times ``(S + 3,)`` whose breakpoints are ``breaks (S + 1,)`` (strictly
        increasing, ``S >= 1``): ``times[1]`` and ``times[-2]``, which count but do not
        shape the curve, are put at the middle of the first and last spans. With it a
        spline is laid out by its segments, e.g. ``times_for(jnp.arange(0, 10.01, 0.1))``
        for a segment every 0.1 s, ``S + 3`` control points."""
        b = jnp.asarray(breaks)
        if b.ndim != 1 or b.shape[0] < 2:
            raise ValueError(f"breaks: expected shape (S + 1,) with S >= 1, got {b.shape}")
        return jnp.concatenate([b[:1], 0.5 * (b[:1] + b[1:2]), b[1:-1],
                                0.5 * (b[-2:-1] + b[-1:]), b[-1:]])

    @classmethod
    def from_breaks(cls, breaks: ArrayLike, keys: ArrayLike) -> CumulativeBSpline:
        """The spline with breakpoints ``breaks (S + 1,)`` and control points ``keys (...,
        S + 3, 4)`` (:meth:`times_for`)."""
        return cls(cls.times_for(breaks), keys)

    def _segment(self, idx: Array, t: Array) -> Array:
        return self._chain(idx, t)[0]

    def _chain(self, idx: Array, t: Array) -> tuple[Array, Array, Array, Array]:
        """``(q (..., T, 4), bt (T, 3), w (..., T, 3, 3), e (..., T, 3, 4))``: the curve of
        segment ``idx`` at ``t``, the cumulative basis ``B̃_c``, the increments ``ω`` and
        the factors ``e_c = exp(B̃_c ω_c)`` of ``q = q_s ⊗ e_0 ⊗ e_1 ⊗ e_2``."""
        u = self._local(idx, t)
        bt = horner(self.basis[idx], u)  # (T, 3)
        q = jnp.take(self.keys, idx, axis=-2)
        # The three increments of each sample gathered and exponentiated in one call:
        # three separate exp calls chained by products made XLA:CPU duplicate their
        # trigonometry in the derivatives (a Jacobian-transpose product 11× slower,
        # profiled once on 1 201 samples and 103 keys: 34 ms against 3 ms). The three are
        # three takes stacked, not one gather of an index array ``(T, 3)``: sampling 300
        # tracks × 100 keys at 1 000 times (float32, alternated in one process) took
        # 20–23 ms a call against 26–31 ms, the same values to the bit.
        w = jnp.stack([jnp.take(self.increments, idx + c, axis=-2) for c in range(3)],
                      axis=-2)  # (..., T, 3, 3)
        e = _exp(w * bt[:, :, None])
        for c in range(3):
            q = _mul(q, e[..., c, :])
        return q, bt, w, e

    def _segment_rates(self, idx: Array, t: Array) -> tuple[Array, Array, Array]:
        """``(q, ω_b, ω̇_b)`` in closed form, by the recursion over the three factors
        (that of Sommer et al. 2020, cited at :meth:`_control_jacobian`, derived here in
        the body frame). With
        ``q_c = q_{c−1} ⊗ e_c``, ``e_c = exp(B̃_c ω_c)`` and ``ω_c`` fixed on the segment,
        ``q_c* ⊗ q̇_c`` gives ``Ω_c = R(e_c)ᵀ Ω_{c−1} + B̃'_c ω_c`` (``Ω_{−1} = 0``: the
        key ``q_s`` is constant); its derivative, with ``d/dt R(e_c)ᵀ = −[B̃'_c ω_c]×
        R(e_c)ᵀ`` and ``ω_c × ω_c = 0``, is ``Ω̇_c = R(e_c)ᵀ Ω̇_{c−1} + B̃'_c Ω_c × ω_c +
        B̃''_c ω_c``; ``Ω_2`` and ``Ω̇_2`` are the curve's. ``'`` is ``d/dt = (1/h) d/du``
        on a span of length ``h``. The same values as the default nested forward passes
        (to rounding), in a program half their size (what the fit's gyro and smoothing
        terms differentiate once more)."""
        q, _, w, e = self._chain(idx, t)
        _, d1, d2 = horner_rates(self.basis[idx], self._local(idx, t), self._local_rate(idx))
        omega = d1[:, 0, None] * w[..., 0, :]
        alpha = d2[:, 0, None] * w[..., 0, :]
        for k in (1, 2):
            back = _conj(e[..., k, :])
            omega = _rotate(back, omega) + d1[:, k, None] * w[..., k, :]
            alpha = (_rotate(back, alpha) + d1[:, k, None] * cross3(omega, w[..., k, :])
                     + d2[:, k, None] * w[..., k, :])
        return q, omega, alpha

    def _control_jacobian(self, t: Array) -> tuple[Array, Array, Array]:
        """``(idx (T,), q (..., T, 4), C (..., T, 4, 3, 3))``: the curve at ``t (T,)``
        (:meth:`__call__`'s, to rounding) and how it moves with its segment's control points
        ``idx … idx + 3``, in body frames. A control point moved
        as ``q_j → q_j ⊗ exp(ε_j)`` moves the curve as ``q(t) → q(t) ⊗ exp(ε)`` with, to
        first order, ``ε = Σ_a C_a ε_{idx + a}``.

        Derivation (the body-frame form of Sommer, Usenko, Schubert, Demmel and Cremers,
        "Efficient derivative computation for cumulative B-splines on Lie groups", CVPR
        2020). On the segment, ``q = q_s ⊗ e_0 ⊗ e_1 ⊗ e_2`` with ``e_c = exp(v_c)``,
        ``v_c = B̃_c ω_{s+c}`` and ``ω_i = log(q_i* ⊗ q_{i+1})``. With the right Jacobian
        ``J_r`` (``exp(v + dv) = exp(v) ⊗ exp(J_r(v) dv)``) and ``R(·)`` the rotation
        matrix, ``ε = R(e_0 e_1 e_2)ᵀ ε_s + Σ_c R(e_{c+1} ⋯ e_2)ᵀ J_r(v_c) B̃_c dω_c``, and
        ``log(exp(−ε_i) exp(ω_i) exp(ε_{i+1}))`` gives ``dω_i = J_r(ω_i)⁻¹ ε_{i+1} −
        J_l(ω_i)⁻¹ ε_i``. Collecting the terms of each ``ε_{s+a}``, with ``A_c =
        R(e_{c+1} ⋯ e_2)ᵀ J_r(v_c) B̃_c``: ``C_0 = R(e_0 e_1 e_2)ᵀ − A_0 J_l(ω_s)⁻¹``,
        ``C_a = A_{a−1} J_r(ω_{s+a−1})⁻¹ − A_a J_l(ω_{s+a})⁻¹`` for ``a = 1, 2``, and
        ``C_3 = A_2 J_r(ω_{s+2})⁻¹``. Valid where the increments are continuous in the
        control points (not across the half turn where consecutive ones flip sign)."""
        idx = self.segment_index(t)
        q, bt, w, e = self._chain(idx, t)
        v = w * bt[:, :, None]
        tail = [None, _mul(e[..., 1, :], e[..., 2, :]), e[..., 2, :]]  # e_{c+1} ⋯ e_2
        whole = _mul(e[..., 0, :], tail[1])
        jr = _jacobian(v, False, -1.0)  # J_r(v_c) (..., T, 3, 3, 3)

        def rot_t(q, m):  # R(q)ᵀ m, column by column
            return jnp.swapaxes(_rotate(_conj(q)[..., None, :], jnp.swapaxes(m, -1, -2)),
                                -1, -2)

        a = [rot_t(tail[1], jr[..., 0, :, :]), rot_t(tail[2], jr[..., 1, :, :]),
             jr[..., 2, :, :]]
        a = [a_c * bt[:, c, None, None] for c, a_c in enumerate(a)]
        jri = _jacobian(w, True, -1.0)  # J_r(ω)⁻¹ (..., T, 3, 3, 3)
        jli = _jacobian(w, True, 1.0)  # J_l(ω)⁻¹
        eye = jnp.broadcast_to(jnp.eye(3, dtype=v.dtype), a[0].shape)
        c = [rot_t(whole, eye) - _mm(a[0], jli[..., 0, :, :]),
             _mm(a[0], jri[..., 0, :, :]) - _mm(a[1], jli[..., 1, :, :]),
             _mm(a[1], jri[..., 1, :, :]) - _mm(a[2], jli[..., 2, :, :]),
             _mm(a[2], jri[..., 2, :, :])]
        return idx, q, jnp.stack(c, axis=-3)


@jax.jit
def _fit(times: Array, keys: Array) -> tuple[Array, Array, Array]:
    """The unflipped keys, their increments and the per-span cumulative basis in power
    form (one compilation per shape)."""
    keys = _unflip(keys)
    knots = knot_vector(times)
    b = jnp.concatenate([times[:1], times[2:-2], times[-1:]])
    h = jnp.diff(b)
    x = b[:-1, None] + h[:, None] * jnp.asarray(_U, times.dtype)
    n = _span_basis(knots, x)  # (S, 4 points, 4 functions)
    cum = jnp.stack([n[..., 1] + n[..., 2] + n[..., 3], n[..., 2] + n[..., 3], n[..., 3]], -1)
    increments = _log(_mul(_conj(keys[..., :-1, :]), keys[..., 1:, :]))
    return keys, increments, jnp.einsum("kp,spc->skc", jnp.asarray(_VINV, times.dtype), cum)
