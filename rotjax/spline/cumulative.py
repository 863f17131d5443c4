"""Kim–Kim–Shin cumulative cubic B-splines on SO(3), with non-uniform knots."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from rotjax._arrays import Array, ArrayLike
from rotjax._lie import _exp, _log
from rotjax._neighbors import _unflip
from rotjax._quat import _conj, _mul
from rotjax.spline._base import AbstractSpline, check_knots, horner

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
        u = self._local(idx, t)
        bt = horner(self.basis[idx], u)  # (T, 3)
        q = jnp.take(self.keys, idx, axis=-2)
        # The three increments of each sample gathered and exponentiated in one call:
        # three separate exp calls chained by products made XLA:CPU duplicate their
        # trigonometry in the derivatives (a Jacobian-transpose product 11× slower,
        # profiled once on 1 201 samples and 103 keys: 34 ms against 3 ms).
        w = jnp.take(self.increments, idx[:, None] + np.arange(3), axis=-2)  # (..., T, 3, 3)
        e = _exp(w * bt[:, :, None])
        for c in range(3):
            q = _mul(q, e[..., c, :])
        return q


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
