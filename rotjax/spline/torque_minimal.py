"""The torque-minimal reference spline: the curve through the keys that minimizes
``∫ |ω̇|² dt``, by a least-squares solve (optimistix), the baseline every fast spline is
measured against (the seed's §7).

Discretization. Each segment ``[t_i, t_{i+1}]`` is cut into ``m = samples_per_segment``
equal steps ``τ_i = h_i / m``, giving ``N = (K − 1) m + 1`` samples ``q_j`` at times
``s_j``; the samples at the knots are the keys (hard constraints, not unknowns), every
other sample is ``q_j = q̄_j ⊗ exp(x_j)`` with ``q̄`` the :class:`~rotjax.spline.QuaternionCubic`
through the keys (the start) and ``x_j ∈ R³`` the unknowns: tangent-space increments, so
no unit-norm constraint is needed. Between samples the body angular velocity is
``v_j = log(q_j* ⊗ q_{j+1}) / τ_j`` (the rotation vector of the relative rotation, which
has the same components in the frames of ``q_j`` and ``q_{j+1}``), and at each interior
sample the angular acceleration is the divided difference
``a_j = (v_j − v_{j−1}) / τ̄_j``, ``τ̄_j = (τ_{j−1} + τ_j)/2``. The objective is the
midpoint quadrature

    E = Σ_j τ̄_j |a_j|²  ≈  ∫ |ω̇|² dt,

a sum of squares of the residuals ``r_j = √τ̄_j a_j``. ``boundary="natural"`` leaves the
end velocities free (the optimum over them, whose end accelerations vanish);
``"clamped"`` adds the end residuals ``√(τ/2) (v_0 − w_start)/(τ/2)`` and
``√(τ/2) (w_end − v_{N−2})/(τ/2)`` (body frame). This is the minimum angular acceleration
curve of Noakes, Heinzinger and Paden ("Cubic splines on curved spaces", 1989), a
Riemannian cubic for the bi-invariant metric; Ramamoorthi and Barr (1997) minimize the
same kind of discrete energy without constraints.

Solve. ``r_j`` involves the samples ``j − 1, j, j + 1`` only, so the Jacobian is banded
and ``JᵀJ`` is block-pentadiagonal (in the order of the free samples, keys removed):
Levenberg–Marquardt (``optimistix.least_squares``) with each damped step solved through
the normal equations by a block-banded LU (``lineax.Normal`` around
:class:`rotjax._banded.BlockBanded`), materialized with 15 Jacobian products; no dense
Jacobian, so that 60 keys at 64 samples a segment (11 151 unknowns) fit. Gradients pass
through the solution by implicit differentiation, with the same banded solver on the
Hessian.
"""

from __future__ import annotations

import operator

import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx

from rotjax._arrays import Array, ArrayLike
from rotjax._banded import BlockBanded, SymmetricImplicitAdjoint
from rotjax._compile import solver_jit
from rotjax._lie import _exp, _log
from rotjax._neighbors import _unflip
from rotjax._quat import _conj, _mul
from rotjax._sharding import map_tracks
from rotjax.spline._base import (
    AbstractSpline,
    check_boundary,
    check_end_velocities,
    check_knots,
    fallback_where_failed,
    gather,
    horner,
    normalize_cubic,
)
from rotjax.spline._cubic import hermite, slopes
from rotjax.spline.quaternion_cubic import QuaternionCubic

__all__ = ["torque_minimal_spline", "TorqueMinimalSpline"]

BOUNDARIES = ("natural", "clamped")


def _free(k: int, m: int) -> np.ndarray:
    """Indices of the samples that are not keys, ``((K − 1)(m − 1),)``."""
    j = np.arange((k - 1) * m + 1)
    return j[j % m != 0]


def _samples(x: Array, base: Array, free: np.ndarray) -> Array:
    """All ``N`` samples of one track: ``q̄_j ⊗ exp(x_j)`` at the free ones, keys elsewhere."""
    return base.at[free].set(_mul(base[free], _exp(x)))


def _residuals(x: Array, args) -> Array:
    """``r (N − 2 [+ 2], 3)`` of one track (module docstring)."""
    base, tau, ends, free, boundary = args
    q = _samples(x, base, free)
    v = _log(_mul(_conj(q[:-1]), q[1:])) / tau[:, None]
    tbar = 0.5 * (tau[:-1] + tau[1:])
    r = (v[1:] - v[:-1]) / jnp.sqrt(tbar)[:, None]
    if boundary == "clamped":
        h0, h1 = 0.5 * tau[0], 0.5 * tau[-1]
        first = (v[:1] - ends[0][None]) / jnp.sqrt(h0)
        last = (ends[1][None] - v[-1:]) / jnp.sqrt(h1)
        r = jnp.concatenate([first, r, last], axis=0)
    return r


class TorqueMinimalSpline(AbstractSpline):
    """The solved torque-minimal curve, with the spline call interface.

    Between the solved samples the curve is the C² cubic on R⁴ through them, normalized
    (as :class:`~rotjax.spline.QuaternionCubic`, with the same boundary: natural ends, or
    for ``"clamped"`` the end slopes ``½ q ⊗ (0, ω)`` of the given body rates, so that the
    curve's end velocities are exactly those), so that ``angular_velocity``,
    ``angular_acceleration`` and :mod:`rotjax.measure` apply, and its quadrature
    ``∫|ω̇|²`` agrees with :attr:`energy` to the discretization error. At steps of ``h/m``
    it is as good an evaluator as a :class:`~rotjax.spline.C2Spline` through the same
    samples (their ``∫|ω̇|²`` agreed to 1e-7 relative on 8 tracks of 60 keys × 32
    samples, float64), and it needs one tridiagonal solve where the C2Spline needs a
    Newton solve: about 2 s less compile per shape and 45 ms less per call there.

    Fields: ``times (K,)``, ``keys (..., K, 4)`` (normalized, unflipped),
    ``sample_times (N,)``, ``samples (..., N, 4)``, ``coeffs (..., N − 1, 4, 4)`` (the
    cubic's segments, powers of the local parameter along axis −2), ``energy (...)`` (the
    discrete objective ``E`` at the solution), ``converged (...)`` (bool, per track:
    Newton's own test, or Levenberg–Marquardt's where the fallback ran),
    ``num_steps (...)``.
    """

    times: Array
    keys: Array
    sample_times: Array
    samples: Array
    coeffs: Array
    energy: Array
    converged: Array
    num_steps: Array

    shared_fields = ("times", "sample_times")

    @property
    def breaks(self) -> Array:
        return self.sample_times

    def _segment(self, idx: Array, t: Array) -> Array:
        return normalize_cubic(horner(gather(self.coeffs, idx), self._local(idx, t)))


def _dense_cubic(st: Array, samples: Array, boundary: str, ends: Array) -> Array:
    """The coefficients ``(..., N − 1, 4, 4)`` of the evaluation curve through the samples
    ``(..., N, 4)`` at ``st (N,)`` (:class:`TorqueMinimalSpline`); ``ends (..., 2, 3)``:
    the clamped body rates (``q̇ = ½ q ⊗ (0, ω)``, the derivative of a unit quaternion)."""
    q = _unflip(samples)
    h = jnp.diff(st)
    if boundary == "clamped":
        zero = jnp.zeros(ends.shape[:-1] + (1,), ends.dtype)
        pure = jnp.concatenate([zero, ends], axis=-1)  # (..., 2, 4)
        m0 = 0.5 * _mul(q[..., 0, :], pure[..., 0, :])
        m1 = 0.5 * _mul(q[..., -1, :], pure[..., 1, :])
        m = slopes(h, jnp.diff(q, axis=-2), "clamped", m0, m1)
    else:
        m = slopes(h, jnp.diff(q, axis=-2), "natural")
    return hermite(q[..., :-1, :], q[..., 1:, :], m[..., :-1, :], m[..., 1:, :], h)


def _tolerances(dtype) -> tuple[float, float]:
    return (1e-9, 1e-9) if jnp.finfo(dtype).bits == 64 else (1e-5, 1e-5)


def _gradient(x: Array, args) -> Array:
    """``∇E / s``: the energy's gradient over the scale ``s = args[5]`` of its rounding
    (``|r| τ^{−3/2}``, the size of ``Jᵀ r``), so that Newton's absolute test on it is
    relative to the problem."""
    g = jax.grad(lambda y: 0.5 * jnp.sum(_residuals(y, args[:5]) ** 2))(x)
    return g / args[5]


def _args(base, tau, ends, free, boundary):
    x0 = jnp.zeros((free.shape[0], 3), base.dtype)
    r0 = _residuals(x0, (base, tau, ends, free, boundary))
    rms = jnp.sqrt(jnp.mean(r0 * r0))
    scale = jnp.maximum(rms, jnp.finfo(base.dtype).eps ** 0.5) * jnp.min(tau) ** -1.5
    return x0, (base, tau, ends, free, boundary, jax.lax.stop_gradient(scale))


def _finish(sol, x0, args):
    finite = jnp.all(jnp.isfinite(sol.value))
    x = jnp.where(finite, sol.value, x0)
    r = _residuals(x, args[:5])
    ok = finite & (sol.result == optx.RESULTS.successful)
    return _samples(x, args[0], args[3]), jnp.sum(r * r), ok, sol.stats["num_steps"]


def _newton_one(base, tau, ends, free, boundary, max_steps):
    """Newton's method on ``∇E = 0`` (``optimistix.root_find``): the Hessian is block
    banded like ``JᵀJ`` (each residual touches three neighbouring samples), materialized
    by colouring with 15 forward-over-reverse products and factored by
    :class:`~rotjax._banded.BlockBanded`. Quadratic convergence from the start: 4 steps
    on 60 keys × 32 samples, where Gauss–Newton and Levenberg–Marquardt, which drop the
    second-order term of this large-residual problem (the optimum's energy is far from
    0), gain about a digit a step (measured: 13–34 LM steps)."""
    rtol, atol = _tolerances(base.dtype)
    x0, args = _args(base, tau, ends, free, boundary)
    banded = BlockBanded(bandwidth=2)
    sol = optx.root_find(
        _gradient,
        optx.Newton(rtol=rtol, atol=atol, linear_solver=banded),
        x0,
        args,
        max_steps=max_steps,
        adjoint=SymmetricImplicitAdjoint(linear_solver=banded),
        throw=False,
    )
    return _finish(sol, x0, args)


def _lm_one(base, tau, ends, free, boundary, max_steps):
    """The fallback for a track where Newton fails (an indefinite Hessian far from the
    optimum): Levenberg–Marquardt on the residuals, globally convergent but linear here,
    each damped step through the normal equations by the same banded LU."""
    rtol, atol = _tolerances(base.dtype)
    x0, args = _args(base, tau, ends, free, boundary)
    sol = optx.least_squares(
        _residuals,
        optx.LevenbergMarquardt(
            rtol=rtol, atol=atol, linear_solver=lx.Normal(BlockBanded(bandwidth=2))
        ),
        x0,
        args[:5],
        max_steps=max_steps,
        adjoint=SymmetricImplicitAdjoint(linear_solver=BlockBanded(bandwidth=2)),
        throw=False,
    )
    return _finish(sol, x0, args)


def _sample_times(times: Array, m: int) -> Array:
    h = jnp.diff(times)
    frac = jnp.arange(m, dtype=times.dtype) / m
    return jnp.concatenate([(times[:-1, None] + h[:, None] * frac).reshape(-1), times[-1:]])


def _start(times, keys, m):
    """The chart: samples of the :class:`~rotjax.spline.QuaternionCubic` through the keys
    ``(..., N, 4)`` (keys at the knots, with their gradients; the rest held constant, since
    the optimum does not depend on the chart), and the unflipped keys."""
    start = QuaternionCubic(times, keys)
    st = _sample_times(times, m)
    base = jax.lax.stop_gradient(start(st))
    knots = np.arange(0, st.shape[0], m)
    return base.at[..., knots, :].set(start.keys), start.keys


def _run(flat_base, times, flat_ends, m, boundary, max_steps, fallback):
    """Newton (or, ``fallback``, Levenberg–Marquardt) for every track of ``flat_base (B,
    N, 4)``: ``(samples (B, N, 4), energy (B,), converged (B,), num_steps (B,))``."""
    k = (flat_base.shape[-2] - 1) // m + 1
    tau = jnp.repeat(jnp.diff(times) / m, m)
    one = _lm_one if fallback else _newton_one

    # the tracks one after another (lax.map: the solve of one track traced once, and not
    # batched), each Newton loop stopping at its own convergence. A vmap of the solve
    # (even of its traced jaxpr) runs a batching pass over every operation of
    # optimistix's solve, about a second of each compile, and runs every track to the
    # slowest one's step count. `python -m benchmarks.torque_minimal --keys 60 --samples
    # 32 --tracks 8 --repeats 2 --no-energy`, alternating: compile 5.4 and 6.6 s (vmap)
    # against 3.9 and 4.7 s (map), the solve 497 and 546 ms against 584 and 682 ms
    def run(b, e, tau):
        free = _free(k, m)
        return jax.lax.map(lambda be: one(be[0], tau, be[1], free, boundary, max_steps),
                           (b, e))

    # per device on its own tracks when the keys are sharded (:mod:`rotjax._sharding`)
    return map_tracks(run, (flat_base, flat_ends), (tau,), 1)


def _assemble(times, unflipped, flat_ends, solved, m, boundary):
    """The fields of :class:`TorqueMinimalSpline` from the per-track results ``solved``
    (flat over the tracks), reshaped to the keys' batch."""
    batch = unflipped.shape[:-2]
    samples, energy, ok, steps = solved
    samples = samples.reshape(batch + samples.shape[-2:])
    st = _sample_times(times, m)
    ends = flat_ends.reshape(batch + (2, 3))
    return dict(times=times, keys=unflipped, sample_times=st, samples=samples,
                coeffs=_dense_cubic(st, samples, boundary, ends),
                energy=energy.reshape(batch), converged=ok.reshape(batch),
                num_steps=steps.reshape(batch))


@solver_jit
def _newton_program(times, keys, ends, m, boundary, max_steps):
    """The whole solve when Newton converges on every track, in one program (the start,
    Newton, the evaluation curve): the fields, and the flat start and ends for the
    fallback."""
    base, unflipped = _start(times, keys, m)
    flat_base = base.reshape((-1,) + base.shape[-2:])
    flat_ends = jnp.broadcast_to(ends, keys.shape[:-2] + (2, 3)).reshape(-1, 2, 3)
    solved = _run(flat_base, times, flat_ends, m, boundary, max_steps, False)
    return _assemble(times, unflipped, flat_ends, solved, m, boundary), flat_base, flat_ends, solved


@solver_jit
def _optimize(flat_base, times, flat_ends, m, boundary, max_steps, fallback):
    return _run(flat_base, times, flat_ends, m, boundary, max_steps, fallback)


@solver_jit
def _reassemble(times, unflipped, flat_ends, solved, m, boundary):
    return _assemble(times, unflipped, flat_ends, solved, m, boundary)


def _solve(times, keys, m, boundary, ends, max_steps):
    """Newton for every track, then Levenberg–Marquardt for the tracks where it failed
    (:func:`~rotjax.spline._base.fallback_where_failed`; compiled only when one fails)."""
    fields, flat_base, flat_ends, solved = _newton_program(times, keys, ends, m, boundary,
                                                           max_steps)
    merged = fallback_where_failed(
        solved,
        solved[2],
        lambda b, e: _optimize(b, times, e, m, boundary, max_steps, True),
        (flat_base, flat_ends),
    )
    if merged is not solved:
        fields = _reassemble(times, fields["keys"], flat_ends, merged, m, boundary)
    return TorqueMinimalSpline(**fields)


def torque_minimal_spline(
    times: ArrayLike,
    keys: ArrayLike,
    samples_per_segment: int = 32,
    boundary: str = "natural",
    end_velocities: tuple[ArrayLike, ArrayLike] | None = None,
    max_steps: int = 256,
) -> TorqueMinimalSpline:
    """The torque-minimal curve through ``keys (..., K, 4)`` at ``times (K,)`` (module
    docstring), every track solved in one jit-compiled call, each with its own
    ``converged`` flag; a track that does not converge returns its best iterate and
    ``converged=False`` (nothing raises inside ``jit``).

    ``samples_per_segment`` (``m >= 2``) steps per segment; ``boundary`` ``"natural"`` or
    ``"clamped"`` (then ``end_velocities=(w_start, w_end)``, body frame, each ``(..., 3)``);
    ``max_steps`` Levenberg–Marquardt steps at most. Invalid arguments raise ValueError
    naming the argument (as the splines do).
    """
    boundary = check_boundary(boundary, BOUNDARIES)
    try:
        m = operator.index(samples_per_segment)
    except TypeError:
        raise TypeError(
            f"samples_per_segment: expected an integer, got {type(samples_per_segment).__name__}"
        ) from None
    if m < 2:
        raise ValueError(f"samples_per_segment: expected an integer >= 2, got {m}")
    times, keys = check_knots(times, keys)
    batch = keys.shape[:-2]
    ends = check_end_velocities(end_velocities, boundary, batch, keys.dtype)
    return _solve(times, keys, m, boundary, ends, max_steps)
