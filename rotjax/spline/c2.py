"""C² interpolating rotation splines, their knot rates found by Newton's method."""

from __future__ import annotations

import functools
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx

from rotjax import _banded
from rotjax._arrays import Array, ArrayLike, is_concrete
from rotjax._banded import BlockBanded
from rotjax._compile import solver_jit
from rotjax._kinematics import exp_rates
from rotjax._lie import _curvature, _jacobian, _log, _slopes
from rotjax._neighbors import _unflip
from rotjax._quat import _conj, _distance, _mul
from rotjax._sharding import map_tracks
from rotjax.spline._base import (
    AbstractSpline,
    check_boundary,
    check_end_velocities,
    check_knots,
    fallback_where_failed,
    gather,
    horner,
    horner_rates,
    keyed_exp,
    promote_normalize,
)
from rotjax.spline._cubic import slopes

__all__ = ["C2Spline"]

BOUNDARIES = ("natural", "clamped", "periodic")


def _matvec(m: Array, v: Array) -> Array:
    return jnp.einsum("...ij,...j->...i", m, v)


def _geometry(delta: Array) -> tuple[Array, Array, tuple[Array, Array, Array]]:
    """What the equations need of the increments ``Δ (…, K−1, 3)``, computed once per solve
    (the trigonometry of ``J_r``), so that the equations themselves are polynomials in the
    rates (cheap to evaluate, differentiate and compile): ``J_r(Δ)⁻¹``, ``J_r(Δ)`` and the
    scalars ``(a'(θ²), b'(θ²), b(θ²))`` of its derivative (:func:`_curvature`)."""
    return (_jacobian(delta, inverse=True, sign=-1.0),
            _jacobian(delta, inverse=False, sign=-1.0), _slopes(delta))


def _segments(w: Array, delta: Array, h: Array, jinv: Array) -> tuple[Array, Array, Array]:
    """Cubic coefficients ``r(s) = a1 s + a2 s² + a3 s³`` of every segment for knot rates
    ``w (K, 3)``: ``r(0) = 0``, ``r'(0) = w_i``, ``r(h) = Δ_i``, ``r'(h) = J_r(Δ_i)⁻¹ w_{i+1}``
    (``jinv``: ``J_r(Δ)⁻¹``)."""
    hh = h[:, None]
    v = _matvec(jinv, w[..., 1:, :])
    a1 = w[..., :-1, :]
    a2 = (3.0 * delta - hh * (2.0 * a1 + v)) / hh**2
    a3 = (-2.0 * delta + hh * (a1 + v)) / hh**3
    return a1, a2, a3, v


def _accelerations(w: Array, delta: Array, h: Array, geo) -> tuple[Array, Array]:
    """Body angular acceleration at the start and at the end of every segment (``geo``:
    :func:`_geometry` of ``delta``)."""
    jinv, jr, slopes_ = geo
    a1, a2, a3, v = _segments(w, delta, h, jinv)
    start = 2.0 * a2  # ω̇ = J_r(0) r'' + (d/ds J_r(r)) r' = r''(0) at r = 0
    rdd = 2.0 * a2 + 6.0 * a3 * h[:, None]
    end = _matvec(jr, rdd) + _curvature(delta, v, slopes_)
    return start, end


def _residual(w: Array, args) -> Array:
    """The equations of one track for rates ``w (K, 3)``, ``(K, 3)``: acceleration jumps at
    the interior knots between the two end conditions (natural or clamped). Row ``i``
    involves ``w_{i−1}, w_i, w_{i+1}`` only, so the Jacobian is block-tridiagonal."""
    delta, h, ends, boundary, geo = args
    start, end = _accelerations(w, delta, h, geo)
    jump = end[:-1] - start[1:]
    if boundary == "natural":
        first, last = start[:1], end[-1:]
    else:
        first, last = w[:1] - ends[0][None], w[-1:] - ends[1][None]
    return jnp.concatenate([first, jump, last], axis=0)


def _fold(n: int) -> np.ndarray:
    """The order ``0, n−1, 1, n−2, 2, …``: cyclic neighbours end up at most two apart, so a
    block-cyclic-tridiagonal matrix becomes block-pentadiagonal."""
    order = np.empty(n, dtype=int)
    order[0::2] = np.arange((n + 1) // 2)
    order[1::2] = n - 1 - np.arange(n // 2)
    return order


def _periodic_residual(u: Array, args) -> Array:
    """Periodic equations in the folded order: ``u (K−1, 3)`` are the rates of knots
    ``0 … K−2`` (``w_{K−1} = w_0``); row ``j`` is the acceleration jump at knot ``j``, across
    the wrap for ``j = 0``."""
    delta, h, _, _, geo = args
    order = _fold(u.shape[0])
    w = jnp.zeros_like(u).at[order].set(u)
    start, end = _accelerations(jnp.concatenate([w, w[:1]], axis=0), delta, h, geo)
    return (jnp.roll(end, 1, axis=0) - start)[order]


def _quiet(**_: object) -> None:
    return None


class NewtonArmijo(optx.AbstractGaussNewton):
    """Newton's method for a square system ``F(y) = 0`` with a backtracking (Armijo) line
    search on ``½|F|²``: optimistix's Gauss–Newton machinery with the Newton step ``J δ =
    −F`` solved exactly by ``linear_solver``; for a square, non-singular ``J`` that is the
    Newton step, and the line search makes it converge from starts where the full step
    overshoots (wide, uneven steps between keys)."""

    rtol: float
    atol: float
    norm: Callable = optx.max_norm
    descent: optx.NewtonDescent = None  # type: ignore[assignment]
    search: optx.BacktrackingArmijo = optx.BacktrackingArmijo()
    verbose: Callable = _quiet

    def __init__(self, rtol: float, atol: float, linear_solver: lx.AbstractLinearSolver):
        self.rtol = rtol
        self.atol = atol
        self.norm = optx.max_norm
        self.descent = optx.NewtonDescent(linear_solver=linear_solver)
        self.search = optx.BacktrackingArmijo()
        self.verbose = _quiet


# The fallback for tracks where plain Newton from the Euclidean rates fails (3 in 20 at
# 150–170° steps on 20× uneven spacing, measured on seeded tracks): continuation in the
# size of the increments, the equations for ``s Δ`` (and ``s`` times the clamped end
# rates) at s = 1/4, 1/2, 3/4, then 1, each started from the last root scaled by the
# ratio of the s's (the rates are about proportional to s), with a line search. It
# solved all 80 tracks of that seeded suite; it costs about 10× plain Newton, so it runs
# only when some track of the batch needs it.
STAGES = (0.25, 0.5, 0.75, 1.0)


def _scale(delta: Array, h: Array, ends: Array) -> Array:
    """The acceleration scale of one track, ``max_i |Δ_i| / h_i² + max |end rate| / h_min``
    at least ``√eps / mean(h)²`` (so that a track at rest or nearly so has a scale, and
    its Jacobian no overflow): the equations are divided by it, so that the tolerances
    are relative to the problem (float32 tracks whose residual is at rounding level
    converge)."""
    dn = jnp.sqrt(jnp.sum(delta * delta, axis=-1)) / (h * h)
    en = jnp.sqrt(jnp.max(jnp.sum(ends * ends, axis=-1))) / jnp.min(h)
    floor = float(jnp.finfo(delta.dtype).eps) ** 0.5 / jnp.mean(h) ** 2
    return jnp.maximum(jnp.max(dn) + en, floor)


def _problem(delta, h, ends, boundary):
    """``(fn, args, linear solver, start, unfold)`` of one track's equations, divided by
    the track's :func:`_scale`."""
    # The scale only conditions the equations (the root does not depend on it): held
    # constant for derivatives, whose |Δ| would otherwise be NaN at Δ = 0.
    scale = jax.lax.stop_gradient(_scale(delta, h, ends))
    args = (delta, h, ends, boundary, _geometry(delta), scale)
    bandwidth, unfold = _layout(delta.shape[0], boundary)
    if boundary == "periodic":
        w0 = slopes(h, delta, "periodic")[:-1][_fold(delta.shape[0])]
        return _scaled(_periodic_residual), args, BlockBanded(bandwidth=bandwidth), w0, unfold
    w0 = slopes(h, delta, boundary, ends[0], ends[1])
    return _scaled(_residual), args, BlockBanded(bandwidth=bandwidth), w0, unfold


def _layout(segments: int, boundary: str):
    """``(half-bandwidth, unfold)`` of the equations of a track of ``segments`` segments:
    unfold maps the unknowns in the problem's order to the rates ``(K, 3)`` (the periodic
    problem is solved in the folded order, without the repeated last knot)."""
    if boundary != "periodic":
        return 1, lambda y: y
    order = _fold(segments)

    def unfold(y):
        y = jnp.zeros_like(y).at[order].set(y)
        return jnp.concatenate([y, y[:1]], axis=0)

    return 2, unfold


def _scaled(fn):
    def scaled(w, args):
        return fn(w, args[:5]) / args[5]

    return scaled


def _search(delta, h, ends, boundary, rtol, atol, max_steps, stages=STAGES):
    """The fallback's search for the rates of one track (no derivatives: the caller's
    inputs are stopped): :class:`NewtonArmijo` through the continuation ``stages`` from
    the Euclidean rates (plain Newton is :func:`_newton`). Returns the unknowns in the
    problem's own order and whether the last stage converged."""
    fn, args, linear, w0, _ = _problem(delta, h, ends, boundary)
    solver = NewtonArmijo(rtol=rtol, atol=atol, linear_solver=linear)
    ratios = jnp.asarray(stages, delta.dtype)

    def stage(i, carry):  # one traced root find for every stage
        y, _ = carry
        s = ratios[i]
        sol = optx.root_find(
            fn, solver, y,
            (delta * s, h, ends * s, boundary, _geometry(delta * s), args[5] * s),
            max_steps=max_steps, throw=False,
        )
        ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(sol.value))
        y = jnp.where(jnp.all(jnp.isfinite(sol.value)), sol.value, y)
        nxt = ratios[jnp.minimum(i + 1, len(stages) - 1)]
        return y * (nxt / s), ok

    return jax.lax.fori_loop(0, len(stages), stage, (ratios[0] * w0, jnp.asarray(False)))


def _newton_root(y, delta, h, ends, boundary, rtol, atol, max_steps):
    """Newton (``optimistix.root_find``) from ``y`` (None: the Euclidean start) on inputs
    held constant: ``(root (in the problem's order), ok, residual, steps)``, the residual
    unscaled (an angular acceleration); no derivatives (:func:`_attach` gives them)."""
    stop = jax.lax.stop_gradient
    fn, args, linear, w0, _ = _problem(stop(delta), stop(h), stop(ends), boundary)
    y = w0 if y is None else stop(y)
    solver = optx.Newton(rtol=rtol, atol=atol, linear_solver=linear)
    sol = optx.root_find(fn, solver, y, args, max_steps=max_steps, throw=False)
    finite = jnp.all(jnp.isfinite(sol.value))
    y = jnp.where(finite, sol.value, y)
    res = jnp.max(jnp.abs(fn(y, args))) * args[5]
    ok = finite & (sol.result == optx.RESULTS.successful) & jnp.isfinite(res)
    return y, ok, res, sol.stats["num_steps"]


def _attach(y, delta, h, ends, boundary):
    """The rates ``w (K, 3)`` of a root ``y`` (the problem's order), with its derivatives
    with respect to ``Δ``, ``h`` and the end rates attached by :func:`_implicit`, whatever
    solver found it."""
    bandwidth, unfold = _layout(delta.shape[0], boundary)
    return unfold(_implicit((boundary, bandwidth), y, delta, h, ends))


def _newton(y, delta, h, ends, boundary, rtol, atol, max_steps):
    """:func:`_newton_root`, then :func:`_attach`: ``(w (K, 3), ok, residual, steps)``."""
    y, ok, res, steps = _newton_root(y, delta, h, ends, boundary, rtol, atol, max_steps)
    return _attach(y, delta, h, ends, boundary), ok, res, steps


def _equations(y, delta, h, ends, boundary):
    fn, args, _, _, _ = _problem(delta, h, ends, boundary)
    return fn(y, args)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _implicit(static, y, delta, h, ends):
    """The root ``y`` of the equations ``F(y; Δ, h, ends) = 0``, returned as is, with the
    derivative of the implicit function theorem, ``ẏ = −(∂F/∂y)⁻¹ (∂F/∂θ) θ̇``: the
    block-banded ``∂F/∂y`` materialized by colouring and factored by
    :mod:`rotjax._banded` with singular pivots kept finite. Written here rather than
    through ``optimistix.ImplicitAdjoint``, whose lineax solve raises (``throw=True``,
    fixed in its derivative rule) on a NaN: optimistix's least squares linearize their
    residual at a placeholder of zeros before the first step, so a C2Spline inside a
    least-squares residual (:mod:`rotjax.fit`) stopped with lineax's "non-finite input"
    error. Linear in the tangents, so reverse mode transposes it."""
    return y


@_implicit.defjvp
def _implicit_jvp(static, primals, tangents):
    boundary, bandwidth = static
    y, delta, h, ends = primals
    _, d_delta, d_h, d_ends = tangents
    # The root carrying its own implicit derivative (the same value), not the root as a
    # constant: so that this rule is itself differentiated correctly, for second
    # derivatives (a Hessian through the spline, a fit's implicit adjoint, which
    # differentiates the fit's gradient). Held constant here, the second derivatives
    # lost every term through the root's dependence on Δ, h and the ends (a Hessian-vector
    # product was off by 25 %, and the gradient of a fitted C2Spline's keys with respect
    # to the samples by 33 %). At first order nothing changes: its primal is the identity.
    y = _implicit(static, y, delta, h, ends)
    _, rhs = jax.jvp(lambda d, hh, e: _equations(y, d, hh, e, boundary), (delta, h, ends),
                     (d_delta, d_h, d_ends))

    def dy(v):
        return jax.jvp(lambda z: _equations(z, delta, h, ends, boundary), (y,), (v,))[1]

    band = _banded.materialize(dy, y.shape[0], y.shape[1], bandwidth, y.dtype)
    return y, _banded.solve(_banded.factor(band, safe=True), -rhs)


def _tolerances(dtype) -> tuple[float, float]:
    """``(rtol, atol)`` of Newton's test on the scaled equations and the rates: a few
    hundred ulps of float32 (rounding in the Jacobians of Δ sets the floor there), far
    tighter in float64."""
    return (1e-10, 1e-10) if jnp.finfo(dtype).bits == 64 else (2e-5, 2e-5)


def _tracks(fn: Callable) -> Callable:
    """``fn`` of one track mapped over the leading axis of its arguments: ``vmap`` of a
    ``jit`` (one track traced once and batched as a jaxpr: the custom_jvp of the
    implicit derivative is not traced again by the batching rules), or for a single
    track a plain call with the axis added back, since a batched ``while`` loop selects
    every carried value at every step (a fit's inner spline is one track: the program of
    ``python -m benchmarks.fit``'s C2Spline fit lost 347 of its 16 526 StableHLO
    operations this way)."""
    def mapped(*args):
        if args[0].shape[0] == 1:
            out = fn(*(a[0] for a in args))
            return jax.tree.map(lambda x: x[None], out)
        return jax.vmap(jax.jit(fn))(*args)

    return mapped


@eqx.filter_jit  # only ever traced inside _build
def _solve(delta, h, ends, boundary, max_steps):
    """Plain Newton for every track ``delta (B, K−1, 3)``, ``ends (B, 2, 3)``: one
    compilation per shape, dtype and options."""
    rtol, atol = _tolerances(delta.dtype)
    return _tracks(
        lambda d, e: _newton(None, d, h, e, boundary, rtol, atol, max_steps)[:3]
    )(delta, ends)


@solver_jit
def _fallback(delta, h, ends, boundary, max_steps):
    """The continuation search (comment at :data:`STAGES`) on inputs held constant, then
    Newton with the implicit adjoint from its root, for the tracks ``delta (F, K−1, 3)``
    where plain Newton failed; compiled only when some track needs it."""
    rtol, atol = _tolerances(delta.dtype)
    stop = jax.lax.stop_gradient

    def one(d, e):
        y, _ = _search(stop(d), stop(h), stop(e), boundary, rtol, atol, max_steps, STAGES)
        return _newton(y, d, h, e, boundary, rtol, atol, max_steps)[:3]

    return _tracks(one)(delta, ends)


@solver_jit
def _fallback_tracks(delta, ends, h, boundary, max_steps):
    """:func:`_fallback` per device on its own tracks when they are sharded over explicit
    mesh axes (:func:`rotjax._sharding.map_tracks`), a plain call otherwise; one compiled
    program either way (an eager ``shard_map`` runs op by op: this fallback took about
    3 s a call on 16 tracks over 8 CPU devices that way)."""
    return map_tracks(lambda d, e, h: _fallback(d, h, e, boundary, max_steps), (delta, ends),
                      (h,), 1)


def _robust_traced(delta, h, ends, boundary, max_steps):
    """Plain Newton for every track ``delta (B, K−1, 3)``, the continuation search (and
    a Newton polish) for the whole batch under a ``lax.cond`` when some track failed,
    merged per track, and the implicit derivatives attached once, to whichever root each
    track kept: the robust build inside a trace (``jit``, ``grad``), where the failing
    tracks are not known. Attaching them after the choice, rather than in each branch,
    compiles one implicit derivative instead of two."""
    rtol, atol = _tolerances(delta.dtype)
    stop = jax.lax.stop_gradient
    d0, h0, e0 = stop(delta), stop(h), stop(ends)
    y, ok, res = _tracks(
        lambda d, e: _newton_root(None, d, h0, e, boundary, rtol, atol, max_steps)[:3]
    )(d0, e0)

    def fix(_):
        def one(d, e):
            start, _ = _search(d, h0, e, boundary, rtol, atol, max_steps, STAGES)
            return _newton_root(start, d, h0, e, boundary, rtol, atol, max_steps)[:3]

        again = _tracks(one)(d0, e0)
        return tuple(jnp.where(ok.reshape((-1,) + (1,) * (a.ndim - 1)), a, b)
                     for a, b in zip((y, ok, res), again, strict=True))

    y, ok, res = jax.lax.cond(jnp.all(ok), lambda _: (y, ok, res), fix, None)
    w = _tracks(lambda y, d, e: _attach(y, d, h, e, boundary))(y, delta, ends)
    return w, ok, res


@solver_jit
def _build(times, keys, ends, boundary, max_steps, traced_robust=False):
    """Everything of a spline but the fallback, in one compilation per shape, dtype and
    options (separate small compiles cost about a third more): the keys unflipped, the
    increments ``Δ_i = log(q_i* ⊗ q_{i+1})``, ``h``, plain Newton's ``(w, ok, residual)``
    for every track, and the coefficients of ``w``. ``traced_robust``: the fallback
    included (:func:`_robust_traced`), for a robust build inside a trace. The times and
    keys come promoted to their common dtype and the keys normalized
    (:func:`~rotjax.spline._base.promote_normalize`, here rather than in a compile of its
    own)."""
    times, keys = promote_normalize(times, keys)
    ends = ends.astype(keys.dtype)
    keys = _unflip(keys)
    delta = _log(_mul(_conj(keys[..., :-1, :]), keys[..., 1:, :]))
    h = jnp.diff(times)
    batch, k = keys.shape[:-2], keys.shape[-2]
    # per device on its own tracks when the keys are sharded (:mod:`rotjax._sharding`)
    solve = _robust_traced if traced_robust else _solve
    w, ok, res = map_tracks(lambda d, e, h: solve(d, h, e, boundary, max_steps),
                            (delta.reshape((-1, k - 1, 3)), ends.reshape((-1, 2, 3))), (h,), 1)
    w = w.reshape(batch + (k, 3))
    return times, keys, delta, h, (w, ok, res), _coefficients(w, delta, h)


def _coefficients(w: Array, delta: Array, h: Array) -> Array:
    """The segments' power-basis coefficients ``(..., K−1, 4, 3)`` in ``u = s/h``."""
    a1, a2, a3, _ = _segments(w, delta, h, _jacobian(delta, inverse=True, sign=-1.0))
    hh = h[:, None]
    # A zero constant term kept on purpose: XLA:CPU fuses the four-term Horner into the
    # exponential 3x faster than ``u * (three terms)`` (measured, 10⁷ samples).
    return jnp.stack([jnp.zeros_like(a1), hh * a1, hh**2 * a2, hh**3 * a3], axis=-2)


_refit = jax.jit(_coefficients)


class C2Spline(AbstractSpline):
    r"""Interpolating rotation spline with continuous angular acceleration.

    On segment ``i``, ``q(t) = q_i ⊗ exp(r_i(s))``, ``s = t − t_i``, with ``r_i`` the cubic
    Hermite curve in R³ from ``r_i(0) = 0`` to ``r_i(h_i) = Δ_i = log(q_i* ⊗ q_{i+1})`` whose
    end tangents make the body angular velocity ``ω_b = J_r(r) r'`` equal the knot rates
    ``w_i`` and ``w_{i+1}``: ``r_i'(0) = w_i``, ``r_i'(h_i) = J_r(Δ_i)⁻¹ w_{i+1}`` (the
    construction of scipy's ``RotationSpline``, after Kang and Park's C² rotation
    splines). So the curve interpolates and its angular velocity is continuous for any
    rates; the rates are the root of the ``3K`` equations

    * at each interior knot, the jump of the body angular acceleration, with
      ``ω̇_b(h) = J_r(Δ) r''(h) + (d/ds J_r(r(s))) r'(h)`` at the end of a segment and
      ``ω̇_b(0) = r''(0)`` at its start;
    * ``boundary="natural"``: ``ω̇ = 0`` at both ends; ``"clamped"``: ``w_0, w_{K−1}`` equal
      ``end_velocities = (w_start, w_end)`` (body frame, each ``(..., 3)``);
      ``"periodic"``: the last key is the first key's rotation, ``w_{K−1} = w_0`` and the
      acceleration is continuous across the wrap.

    The equations are solved by Newton's method (``optimistix.root_find`` with
    ``optimistix.Newton``), not by a fixed number of fixed-point steps: first plain Newton
    from the start below; where a track fails, continuation with a line search (the
    comment at ``STAGES``); then one Newton polish from the root found, which carries the
    implicit derivatives. Equation ``i``
    involves the rates of knots ``i − 1, i, i + 1`` only, so each Newton step materializes
    the block-tridiagonal Jacobian with 9 Jacobian-vector products and solves it by block
    LU in ``O(K)`` (:mod:`rotjax._banded`; periodic ends: the cyclic system in the folded
    order ``0, K−2, 1, K−3, …``, block-pentadiagonal). The start is the Euclidean cubic
    spline's rates for the increments ``Δ_i`` (:mod:`rotjax.spline._cubic`): on a single
    axis ``J_r`` is the identity along the axis, the equations *are* that linear system,
    and the spline is exactly the natural (clamped, periodic) cubic spline of the angle.
    Gradients with respect to ``keys``, ``times`` and ``end_velocities`` pass through the
    root by implicit differentiation.

    ``C2Spline(times (K,), keys (..., K, 4), boundary="natural", end_velocities=None,
    max_steps=32, robust=True)``, ``K >= 2``; ``robust=False`` skips the continuation
    fallback (half the compile time; for keys known to be close, such as dense samples).
    Each track is solved on its own (``vmap``); the results

    * ``rates (..., K, 3)``: the knot rates ``w_i`` (body angular velocity at the knots);
    * ``converged (...)``: bool, Newton's own test passed and the residual is finite;
    * ``residual (...)``: the largest component of the unpreconditioned equations at the
      solution, an angular acceleration (rad per unit of ``t`` squared), 0 when exact.

    A track that does not converge keeps its best iterate; nothing raises under ``jit``.
    Steps between keys must stay below π (the shortest arcs are used); tested up to 170°
    and on uneven spacing.
    """

    times: Array
    keys: Array
    rates: Array
    coeffs: Array
    converged: Array
    residual: Array
    boundary: str = eqx.field(static=True)

    def __init__(
        self,
        times: ArrayLike,
        keys: ArrayLike,
        boundary: str = "natural",
        end_velocities: tuple[ArrayLike, ArrayLike] | None = None,
        max_steps: int = 32,
        robust: bool = True,
    ):
        boundary = check_boundary(boundary, BOUNDARIES)
        times, keys = check_knots(times, keys, normalize=False)  # promoted by _build
        batch = keys.shape[:-2]
        k = keys.shape[-2]
        ends = check_end_velocities(end_velocities, boundary, batch,
                                    jnp.result_type(times, keys))
        # Inside a trace the failing tracks are not known: a robust build then compiles
        # the fallback into the same program (:func:`_robust_traced`).
        traced = robust and not is_concrete(times, keys, ends)
        times, keys, delta, h, (w, ok, res), coeffs = _build(times, keys, ends, boundary,
                                                             max_steps, traced)
        if boundary == "periodic" and is_concrete(keys):
            gap = float(jnp.max(_distance(keys[..., 0, :], keys[..., -1, :])))
            if gap > 1e3 * float(jnp.finfo(keys.dtype).eps) ** 0.5:
                raise ValueError(
                    "keys: boundary='periodic' expects the last key to be the first key's "
                    f"rotation, got a rotation angle of {gap:.3g} rad between them"
                )
        if robust and not traced:
            # the continuation fallback for the tracks that failed, compiled only then
            # (:func:`~rotjax.spline._base.fallback_where_failed`)
            flat = (w.reshape((-1, k, 3)), ok, res)
            new = fallback_where_failed(
                flat, ok, lambda d, e: _fallback_tracks(d, e, h, boundary, max_steps),
                (delta.reshape((-1, k - 1, 3)), ends.reshape((-1, 2, 3))),
            )
            if new is not flat:
                w, ok, res = new
                w = w.reshape(batch + (k, 3))
                coeffs = _refit(w, delta, h)
        self.times = times
        self.keys = keys
        self.rates = w
        self.coeffs = coeffs
        self.residual = res.reshape(batch)
        self.converged = (ok & jnp.isfinite(res)).reshape(batch)
        self.boundary = boundary

    def _segment(self, idx: Array, t: Array) -> Array:
        u = self._local(idx, t)
        r = horner(gather(self.coeffs, idx), u)
        return keyed_exp(jnp.take(self.keys, idx, axis=-2), r)

    def _segment_rates(self, idx: Array, t: Array) -> tuple[Array, Array, Array]:
        """Closed form (:func:`rotjax._kinematics.exp_rates` of the cubic ``r``; the key
        in front does not change body rates)."""
        r, rd, rdd = horner_rates(gather(self.coeffs, idx), self._local(idx, t),
                                  self._local_rate(idx))
        return (keyed_exp(jnp.take(self.keys, idx, axis=-2), r), *exp_rates(r, rd, rdd))
