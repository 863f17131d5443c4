"""Blends and means of many rotations.

Every function takes ``qs (..., N, 4)``: ``N`` unit quaternions (scalar first, any signs)
along the sequence axis ``axis`` (default ``-2``, the axis just before the components),
and one weight per rotation, ``weights`` with the shape of ``qs`` without its last axis
(``qs.shape[:-1]``; any shape that broadcasts against it, NumPy rules, is accepted, and
extra leading dimensions of ``weights`` add batch dimensions). The result has the shape
of ``qs`` with the sequence and component axes removed (broadcast against ``weights``,
``reference`` and ``base``), plus ``(4,)``.

Inputs are normalized first, so only the rotations matter (not the scale or sign of each
quaternion). Weights are normalized to sum 1 where a blend needs it (:func:`blend_log`,
:func:`mean_karcher`); the other two are invariant under a positive scale of the weights.
A weight sum of 0 makes the normalized weights 0 (finite, never NaN); :func:`mean_karcher`
uses equal weights then.

* :func:`blend_nlerp`: align to a reference hemisphere, weighted sum, normalize.
* :func:`blend_log`: a weighted sum in the tangent space at ``base`` (Alexa's "linear
  combination of transformations" in the global log space when ``base`` is the identity).
* :func:`mean_chordal`: Markley et al.'s quaternion average, the top eigenvector of
  ``Σ w q qᵀ`` (the chordal L2 mean of the rotation matrices).
* :func:`mean_karcher`: the geodesic (Fréchet/Karcher) mean, by an optimistix Newton
  solve, differentiable by the implicit function theorem.

The array work of each function is one jitted implementation (static: the layout and the
options), so that eager calls compile once per shape rather than op by op. All four are
jit-able and vmap-able, and their results do not depend on the order of the inputs (up
to floating-point rounding of the sums). Gradients are finite (never NaN) for equal
inputs, for ``q`` with ``−q`` and for rotations at and near π apart.
"""

from __future__ import annotations

import functools
import operator

import jax
import jax.numpy as jnp
import optimistix as optx

from rotjax._arrays import Array, ArrayLike, broadcast_batch, check_last, eps
from rotjax._dtypes import accept_sixteen_bit
from rotjax._lie import _exp, _log
from rotjax._neighbors import _align
from rotjax._quat import _conj, _hemisphere_sign, _mul, _normalize
from rotjax._sequence import Layout, check_sequence

__all__ = ["blend_nlerp", "blend_log", "mean_chordal", "mean_karcher"]

_HIGHEST = jax.lax.Precision.HIGHEST


# ------------------------------------------------------------------ input handling




def _check(
    qs: ArrayLike, weights: ArrayLike | None, axis: int
) -> tuple[Array, Array | None, Layout]:
    """:func:`rotjax._sequence.check_sequence` for quaternions ``qs (..., N, 4)``."""
    return check_sequence(qs, weights, axis, 4, "qs", "rotation")


def _batch(layout: Layout) -> tuple[int, ...]:
    """The batch shape: the broadcast shape without the sequence axis."""
    ax, shape = layout
    shape = list(shape)
    del shape[ax]
    return tuple(shape)


def _dtype(*arrays: Array | None):
    return jnp.result_type(*(a.dtype for a in arrays if a is not None))


def _layout(qs: Array, w: Array | None, layout: Layout, dtype) -> tuple[Array, Array]:
    """``qs (B..., N, 4)`` and ``w (B..., N)`` (ones for ``None``), broadcast, in ``dtype``,
    the sequence axis moved next to the components."""
    ax, shape = layout
    w = jnp.ones((), dtype) if w is None else w
    qs = jnp.broadcast_to(qs.astype(dtype), shape + (4,))
    w = jnp.broadcast_to(w.astype(dtype), shape)
    return jnp.moveaxis(qs, ax - 1, -2), jnp.moveaxis(w, ax, -1)


def _check_quat(q: ArrayLike | None, name: str, layout: Layout) -> Array | None:
    """A ``(..., 4)`` reference/base whose batch shape broadcasts against the blend's."""
    if q is None:
        return None
    q = check_last(q, 4, name)
    broadcast_batch(("qs (without its sequence axis)", _batch(layout)), (name, q.shape[:-1]))
    return q


def _unit_weights(w: Array) -> Array:
    """``w / Σ w`` over the sequence axis; 0 where the sum is 0."""
    total = jnp.sum(w, axis=-1, keepdims=True)
    zero = total == 0
    return jnp.where(zero, 0.0, w / jnp.where(zero, 1.0, total))


# ------------------------------------------------------------- top eigenvector of M


def _moment(qs: Array, w: Array) -> Array:
    """``M = Σ_i w_i q_i q_iᵀ``, ``(B..., 4, 4)`` (full precision on every backend)."""
    return jnp.einsum("...n,...ni,...nj->...ij", w, qs, qs, precision=_HIGHEST)


@jax.custom_jvp
def _top_eigvec(m: Array) -> Array:
    """The unit eigenvector of the largest eigenvalue of a symmetric ``(..., 4, 4)``
    (``jnp.linalg.eigh``), sign as LAPACK returns it."""
    _, v = jnp.linalg.eigh(m)
    return v[..., :, -1]


@_top_eigvec.defjvp
def _top_eigvec_jvp(primals, tangents):
    # First-order perturbation theory: dv = Σ_{i≠top} v_i (v_iᵀ dM v) / (λ_top − λ_i).
    # Directions whose eigenvalue equals λ_top to rounding (a degenerate top eigenspace)
    # contribute 0: the eigenvector is not a function of M there, and this keeps the
    # derivative finite. (eigh's own JVP divides by every eigenvalue gap, including the
    # gaps inside the lower, often degenerate, eigenspace, and gives NaN there.)
    (m,), (dm,) = primals, tangents
    lam, v = jnp.linalg.eigh(m)
    top = v[..., :, -1]
    dm = 0.5 * (dm + jnp.swapaxes(dm, -1, -2))
    c = jnp.einsum("...ki,...kl,...l->...i", v, dm, top, precision=_HIGHEST)
    gap = lam[..., -1:] - lam
    tol = 16.0 * eps(m.dtype) * jnp.max(jnp.abs(lam), axis=-1, keepdims=True)
    degenerate = gap <= tol
    coef = jnp.where(degenerate, 0.0, c / jnp.where(degenerate, 1.0, gap))
    return top, jnp.einsum("...ij,...j->...i", v, coef, precision=_HIGHEST)


def _chordal(qs: Array, w: Array) -> Array:
    """Canonical (``w ≥ 0``) top eigenvector of ``Σ w q qᵀ`` for unit ``qs (B..., N, 4)``."""
    v = _top_eigvec(_moment(qs, w))
    # The sign is piecewise constant: no derivative flows through it.
    return v * _hemisphere_sign(v)[..., None]


# --------------------------------------------------------------------------- blends


def blend_nlerp(
    qs: ArrayLike,
    weights: ArrayLike,
    axis: int = -2,
    reference: ArrayLike | None = None,
) -> Array:
    """Normalized weighted sum of quaternions, each first aligned to one hemisphere.

    ``normalize(Σ_i w_i align(q_i, reference))``: each input is replaced by ``q_i`` or
    ``−q_i``, whichever has ``dot(·, reference) >= 0`` (:func:`rotjax.align`; at a tie,
    ``dot = 0``, the sign of :func:`rotjax.canonicalize` is kept), then the aligned inputs
    are summed with the weights and normalized. The weights need not sum to 1 (a positive
    scale does not change the result); an aligned sum of 0 gives the identity. For two
    inputs with equal weights this is the geodesic midpoint.

    ``reference (..., 4)``, broadcast against the batch shape, defaults to the top
    eigenvector of ``M = Σ w q qᵀ`` (the chordal mean, :func:`mean_chordal`). ``M`` does
    not depend on the order of the inputs or on their signs, so neither does the default
    blend; a given reference makes the blend order-free too, since the aligned sum is.
    For non-negative weights the result lies in ``reference``'s hemisphere. Where ``M``'s
    top eigenvalue is degenerate (e.g. two inputs π apart with equal weights) the default
    reference is some unit vector of the top eigenspace, as ``jnp.linalg.eigh`` returns
    it, and may change with the rounding of ``M``; the result is finite.

    Shapes: ``qs (..., N, 4)`` with the sequence along ``axis`` (default ``-2``),
    ``weights`` broadcasting against ``qs.shape[:-1]``; result ``(..., 4)``. The derivative
    is that of the normalized sum (the alignment signs and the default reference are
    piecewise constant, so no derivative flows through them).
    """
    qs, w, layout = _check(qs, weights, axis)
    ref = _check_quat(reference, "reference", layout)
    return _nlerp_impl(qs, w, ref, layout)


@functools.partial(jax.jit, static_argnames="layout")
def _nlerp_impl(qs: Array, w: Array, ref: Array | None, layout: Layout) -> Array:
    dtype = _dtype(qs, w, ref)
    qs, w = _layout(qs, w, layout, dtype)
    qs = _normalize(qs)
    # Canonical signs first, so that an exact tie (dot(q, reference) = 0), which align
    # resolves by keeping q, is resolved the same way for q and −q.
    qs = qs * _hemisphere_sign(qs)[..., None]
    if ref is None:
        ref = jax.lax.stop_gradient(_chordal(qs, w))
    else:
        ref = _normalize(ref.astype(dtype))
    aligned = _align(qs, ref[..., None, :])
    total = jnp.sum(w[..., None] * aligned, axis=-2)
    return _normalize(total).astype(dtype)


def blend_log(
    qs: ArrayLike,
    weights: ArrayLike,
    axis: int = -2,
    base: ArrayLike | None = None,
) -> Array:
    """Weighted blend in the tangent space at ``base``:
    ``base ⊗ exp(Σ_i ŵ_i log(base* ⊗ q_i))``, with ``ŵ = w / Σ w``.

    ``log`` is :func:`rotjax.as_rotvec` (angle in ``[0, π]``, so each input's sign does not
    matter) and ``exp`` is :func:`rotjax.from_rotvec`. With ``base`` the identity (the
    default) this is Alexa's global log-space blend ("Linear combination of
    transformations", SIGGRAPH 2002, with its rotation part taken in the log space of
    ``SO(3)``): ``exp(Σ ŵ_i log q_i)``, exact for rotations about one axis through the
    identity and increasingly distorted far from it. With ``base`` one of the inputs it
    is a first step of the Karcher mean iteration; for two inputs and ``base = q_0`` it is
    ``slerp(q_0, q_1, ŵ_1)``.

    Weights are normalized to sum 1 (a zero sum gives ``base``). The weighted sum is
    order-free by construction. Where ``base* ⊗ q_i`` is exactly a half turn, its log is
    discontinuous (``±π n``, the tie rule of :func:`rotjax.canonicalize`); the derivative
    there is that of the chosen side, finite.

    Shapes: ``qs (..., N, 4)`` with the sequence along ``axis`` (default ``-2``),
    ``weights`` broadcasting against ``qs.shape[:-1]``, ``base (..., 4)`` broadcasting
    against the batch shape; result ``(..., 4)``, in ``base``'s hemisphere for small
    blended angles (``w`` of ``exp`` is negative past a blended angle of π).
    """
    qs, w, layout = _check(qs, weights, axis)
    b = _check_quat(base, "base", layout)
    return _log_impl(qs, w, b, layout)


@functools.partial(jax.jit, static_argnames="layout")
def _log_impl(qs: Array, w: Array, b: Array | None, layout: Layout) -> Array:
    dtype = _dtype(qs, w, b)
    qs, w = _layout(qs, w, layout, dtype)
    w = _unit_weights(w)
    if b is None:
        return _exp(jnp.sum(w[..., None] * _log(qs), axis=-2)).astype(dtype)
    b = _normalize(b.astype(dtype))
    rel = _mul(_conj(b)[..., None, :], qs)
    r = jnp.sum(w[..., None] * _log(rel), axis=-2)
    return _mul(b, _exp(r)).astype(dtype)


# ---------------------------------------------------------------------------- means


def mean_chordal(qs: ArrayLike, weights: ArrayLike | None = None, axis: int = -2) -> Array:
    """Weighted quaternion average of Markley, Cheng, Crassidis and Oshman, "Averaging
    Quaternions", J. Guidance, Control, and Dynamics 30(4), 2007, eq. (13).

    The unit eigenvector of the largest eigenvalue of ``M = Σ_i w_i q_i q_iᵀ`` (4×4,
    ``jnp.linalg.eigh``): the rotation minimizing ``Σ w_i ‖R(q) − R(q_i)‖_F²``, the chordal
    L2 mean. ``M`` is unchanged by ``q_i → −q_i`` and by reordering the inputs; a positive
    scale of the weights does not change the result (no normalization is needed). The
    inputs are normalized first. ``weights=None`` weighs all inputs equally; weights are
    meant to be non-negative.

    The sign is canonical, the tie rule of :func:`rotjax.canonicalize` (``w > 0``, or the
    first non-zero of ``x, y, z`` positive). Where the top eigenvalue is degenerate (two
    inputs π apart with equal weights, inputs spread uniformly, all weights 0) the mean is
    not unique: the result is some unit vector of the top eigenspace, as ``eigh`` returns
    it, finite, and its derivative omits the directions inside that eigenspace (they
    contribute 0, never NaN or inf). The accuracy of the result is about ``eps`` divided
    by the gap between the two largest eigenvalues (``cos(θ/2)`` for two inputs θ apart
    with equal weights). The derivative elsewhere is the first-order perturbation of the
    eigenvector, ``Σ_{i≠top} v_i (v_iᵀ dM v) / (λ_top − λ_i)``, finite at equal inputs
    (where the three lower eigenvalues coincide).

    Shapes: ``qs (..., N, 4)`` with the sequence along ``axis`` (default ``-2``),
    ``weights`` broadcasting against ``qs.shape[:-1]``; result ``(..., 4)``.
    """
    qs, w, layout = _check(qs, weights, axis)
    return _chordal_impl(qs, w, layout)


@functools.partial(jax.jit, static_argnames="layout")
def _chordal_impl(qs: Array, w: Array | None, layout: Layout) -> Array:
    dtype = _dtype(qs, w)
    qs, w = _layout(qs, w, layout, dtype)
    return _chordal(_normalize(qs), w).astype(dtype)


def _karcher_residual(delta: Array, args: tuple[Array, Array, Array]) -> Array:
    """``Σ_i ŵ_i log(m* ⊗ q_i)`` at ``m = m0 ⊗ exp(δ)``: one problem, ``qs (N, 4)``."""
    m0, qs, w = args
    m = _mul(m0, _exp(delta))
    r = _log(_mul(_conj(m)[None, :], qs))
    return jnp.sum(w[:, None] * r, axis=0)


def _karcher_one(qs: Array, w: Array, m0: Array, rtol: float, atol: float, max_steps: int):
    solver = optx.Newton(rtol=rtol, atol=atol)
    sol = optx.root_find(
        _karcher_residual,
        solver,
        jnp.zeros(3, qs.dtype),
        (m0, qs, w),
        max_steps=max_steps,
        adjoint=optx.ImplicitAdjoint(),
        throw=False,
    )
    delta = sol.value
    finite = jnp.all(jnp.isfinite(delta))
    delta = jnp.where(finite, delta, 0.0)
    m = _mul(m0, _exp(delta))
    m = m * _hemisphere_sign(m)[..., None]
    return m, finite & (sol.result == optx.RESULTS.successful)


def mean_karcher(
    qs: ArrayLike,
    weights: ArrayLike | None = None,
    axis: int = -2,
    *,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int = 32,
    return_converged: bool = False,
) -> Array | tuple[Array, Array]:
    """Geodesic (Fréchet/Karcher) mean: the rotation ``m`` with ``Σ_i ŵ_i log(m* ⊗ q_i) = 0``.

    The stationarity condition of ``Σ_i ŵ_i d(m, q_i)²`` (``d`` the geodesic distance,
    ``log`` the rotation vector of :func:`rotjax.as_rotvec`); ``ŵ = w / Σ w``. Each input's
    sign does not matter. The minimizer is unique when the inputs lie in an open geodesic
    ball of radius π/2 (rotation angle) and ``ŵ >= 0`` (Afsari, "Riemannian L^p center of
    mass", Proc. AMS 139, 2011; Hartley, Trumpf, Dai, Li, "Rotation Averaging", IJCV 103,
    2013); outside it this returns the stationary point that Newton's method reaches from
    the chordal mean.

    Solved by ``optimistix.root_find`` with ``optimistix.Newton`` on the tangent-space
    parameterization ``m = m0 ⊗ exp(δ)``, ``δ ∈ R³``, started at ``δ = 0`` with ``m0`` the
    chordal mean (:func:`mean_chordal`, close to the Karcher mean for concentrated
    inputs). Each batch element is its own 3-dimensional solve (``vmap``).
    Derivatives with respect to ``qs`` and ``weights`` come from the implicit function
    theorem (``optimistix.ImplicitAdjoint``): ``m0`` is held fixed (the root does not
    depend on it), so nothing is differentiated through the eigensolver or the iterations.

    Keyword arguments: ``rtol``, ``atol``: Newton's tolerances (a step below
    ``atol + rtol·|δ|`` and a residual below ``atol``, in radians), by default
    ``eps**0.75`` of the dtype (about ``6e-6`` in float32 and ``2e-12`` in float64; the
    last Newton step, taken after the test, brings the error to rounding level).
    ``max_steps``: at most this many Newton steps (default 32; measured from the chordal
    mean on clusters of 6 inputs spread up to 2.5 rad: 1 to 4 steps in float32, 2 to 5 in
    float64). ``return_converged``: also return a boolean
    array of the batch shape, whether the solve met its tolerances.

    Never raises under ``jit``: where the solve does not converge within ``max_steps``, the
    last Newton iterate is returned (and ``converged`` is False); where an iterate is not
    finite (a singular Jacobian), the chordal mean is returned, also
    marked not converged. Weights that sum to 0 are replaced by equal weights (with a zero
    derivative with respect to them). The sign is canonical (tie rule of
    :func:`rotjax.canonicalize`).

    Shapes: ``qs (..., N, 4)`` with the sequence along ``axis`` (default ``-2``),
    ``weights`` broadcasting against ``qs.shape[:-1]`` (``None``: equal weights);
    result ``(..., 4)``.
    """
    qs, w, layout = _check(qs, weights, axis)
    tol = eps(_dtype(qs, w)) ** 0.75
    rtol = tol if rtol is None else float(rtol)
    atol = tol if atol is None else float(atol)
    max_steps = operator.index(max_steps)
    if max_steps < 1:
        raise ValueError(f"max_steps: expected a positive integer, got {max_steps}")
    dtype = _dtype(qs, w)
    qs, w = _layout_jit(qs, w, layout, dtype)
    batch, n = qs.shape[:-2], qs.shape[-2]
    m, ok = _karcher_flat(qs.reshape(-1, n, 4), w.reshape(-1, n), rtol, atol, max_steps)
    m, ok = m.reshape(batch + (4,)), ok.reshape(batch)
    return (m, ok) if return_converged else m


_layout_jit = jax.jit(_layout, static_argnums=(2, 3))


@functools.partial(jax.jit, static_argnames=("rtol", "atol", "max_steps"))
def _karcher_flat(
    qs: Array, w: Array, rtol: float, atol: float, max_steps: int
) -> tuple[Array, Array]:
    """``B`` independent solves, ``qs (B, N, 4)`` and ``w (B, N)``; jitted apart from the
    layout so that the compiled solver is shared by every layout of the same ``(B, N)``."""
    qs = _normalize(qs)
    # The start; the root does not depend on it, so no derivative flows through it.
    # Weights summing to 0 make the residual vanish identically (a singular Newton and
    # adjoint system): solve with equal weights instead, with no gradient to the weights.
    zero_sum = jnp.sum(w, axis=-1, keepdims=True) == 0
    equal = jax.lax.stop_gradient(jnp.ones_like(w) / w.shape[-1])
    w = jnp.where(zero_sum, equal, _unit_weights(w))
    m0 = jax.lax.stop_gradient(_chordal(qs, w))

    def one(q, wi, m0i):
        return _karcher_one(q, wi, m0i, rtol, atol, max_steps)

    return jax.vmap(one)(qs, w, m0)


# bfloat16 and float16 compute in float32 (rotjax._dtypes)
accept_sixteen_bit(globals(), __all__)
