"""The shared base of the rotation splines: knots, validation, segment lookup, and
angular velocity and acceleration by forward-mode autodiff.

A spline is an :class:`equinox.Module` (a pytree), built from strictly increasing knot
times ``times (K,)`` shared by every track and keys ``(..., K, 4)``. Its curve is made
of segments between *breakpoints* (the knot times, except for
:class:`~rotjax.spline.CumulativeBSpline`); a subclass only says how to evaluate a given
segment at given times (:meth:`AbstractSpline._segment`). Lookup is one
``jnp.searchsorted`` over the breakpoints for all ``t`` at once: a time at a breakpoint
belongs to the segment on its right, the last breakpoint to the last segment, and times
outside the span use the end segments' formulas (extrapolation).

Angular velocity is ``ω_b = 2 vec(q* ⊗ q̇)`` (body) or ``2 vec(q̇ ⊗ q*)`` (space), with
``q̇`` from ``jax.jvp`` of the segment formula in ``t`` (docs/conventions.md); the angular
acceleration is the ``t``-derivative of the same vector, by a nested ``jax.jvp``. Every
output depends only on its own ``t``, so one ``jvp`` with a tangent of ones gives the
derivative at all ``T`` times at once; the values equal :mod:`rotjax.measure`'s. Every
class of :mod:`rotjax.spline` overrides this default with a closed form
(:meth:`AbstractSpline._segment_rates`), a smaller program to compile and differentiate.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
from collections.abc import Callable
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from rotjax import _checking
from rotjax._arrays import (
    Array,
    ArrayLike,
    as_float_array,
    check_finite,
    check_increasing,
    check_last,
    is_concrete,
    promote,
)
from rotjax._kinematics import _check_frame, normalized_rates, rates
from rotjax._lie import _exp
from rotjax._neighbors import _unflip
from rotjax._quat import _mul, _normalize, _normalize_bounded, _rotate
from rotjax._sharding import axis_names, batch_spec, map_tracks
from rotjax.spline._cubic import hermite

__all__ = ["AbstractSpline", "AbstractQuaternionCubic"]


def check_knots(
    times: ArrayLike, keys: ArrayLike, min_keys: int = 2, last: int = 4,
    normalize: bool = True,
) -> tuple[Array, Array]:
    """Validate and promote ``times (K,)`` and ``keys (..., K, last)``
    (``normalize=False``: validate only, for a class whose own compiled build promotes
    and normalizes them with :func:`promote_normalize`, one compile fewer on a new shape).

    Shapes are checked always (they are static); on concrete values, also that the
    times are finite and strictly increasing and that the keys are finite. The keys come
    back normalized (a zero key becomes the identity), so that every spline's output is
    unit whatever the keys' rounding. Raises
    ValueError naming the argument, what it got and what was expected.
    """
    times = as_float_array(times, "times")
    keys = check_last(keys, last, "keys", "K keys along axis -2")
    if times.ndim != 1:
        raise ValueError(f"times: expected shape (K,), got shape {times.shape}")
    if keys.ndim < 2:
        raise ValueError(f"keys: expected shape (..., K, {last}), got shape {keys.shape}")
    k = keys.shape[-2]
    if k < min_keys:
        raise ValueError(f"keys: expected at least {min_keys} keys along axis -2, got {k}")
    if times.shape[0] != k:
        raise ValueError(
            f"times: expected one time per key, {k} for keys of shape {keys.shape}, "
            f"got {times.shape[0]}"
        )
    check_finite(times, "times")
    check_increasing(times, "times")
    if _checking.active():
        times = _checking.increasing(times, "times")
    # NumPy, not jnp: under an outer jit, jnp would stage even a constant's check.
    if is_concrete(keys) and not np.all(np.isfinite(np.asarray(keys))):
        raise ValueError("keys: expected finite values, got NaN or inf")
    return _promote_normalize(times, keys) if normalize else (times, keys)


def promote_normalize(times: Array, keys: Array) -> tuple[Array, Array]:
    """``times`` and ``keys`` in their common dtype, the keys unit."""
    times, keys = promote(times, keys)
    return times, _normalize(keys)


#: :func:`promote_normalize` in one compiled call (op by op, a new shape cost about a
#: second of small compiles).
_promote_normalize = jax.jit(promote_normalize)


def fallback_where_failed(
    outputs: tuple[Array, ...],
    ok: Array,
    fallback: Callable[..., tuple[Array, ...]],
    inputs: tuple[Array, ...],
) -> tuple[Array, ...]:
    """Per-track results ``outputs`` (leading axis: the track) where ``ok (B,)``, and
    ``fallback(*inputs)`` (the same outputs for the tracks of ``inputs``) where not: the
    shared mechanism of the solvers' fallbacks. On concrete values the failing tracks are
    gathered on the host and only they run the fallback, padded to a power of two (so it
    compiles for a few sizes only, and not at all when every track converged); under a
    trace (``jit``, ``grad``), where the failures are not known, a ``lax.cond`` runs it
    on the whole batch when any track failed, and the results are merged per track."""
    try:
        ok_host = np.asarray(ok)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        def run(_):
            again = fallback(*inputs)
            return tuple(
                jnp.where(ok.reshape((-1,) + (1,) * (a.ndim - 1)), a, b)
                for a, b in zip(outputs, again, strict=True)
            )

        return jax.lax.cond(jnp.all(ok), lambda _: outputs, run, None)
    bad = np.flatnonzero(~ok_host)
    if bad.size == 0:
        return outputs
    size = min(ok_host.size, 1 << (bad.size - 1).bit_length())
    found = batch_spec(ok, 1)
    if found is None:
        idx = np.concatenate([bad, np.full(size - bad.size, bad[0])])
        again = fallback(*(x[idx] for x in inputs))
        return tuple(a.at[bad].set(b[: bad.size]) for a, b in zip(outputs, again, strict=True))
    # Sharded over explicit mesh axes: a gather or scatter of sharded arrays by host
    # indices does not type-check, so the failing tracks are gathered on the host, padded
    # to a multiple of the devices and sharded like the batch (the fallback runs per
    # device, :func:`rotjax._sharding.map_tracks`), and merged on the host.
    mesh, spec = found
    m = int(np.prod([mesh.shape[n] for n in axis_names(spec[0])]))
    size = min(ok_host.size, -(-size // m) * m)
    idx = np.concatenate([bad, np.full(size - bad.size, bad[0])])
    sharding = NamedSharding(mesh, P(*spec))
    again = fallback(*(jax.device_put(np.asarray(x)[idx], sharding) for x in inputs))
    merged = []
    for a, b in zip(outputs, again, strict=True):
        host = np.array(a)
        host[bad] = np.asarray(b)[: bad.size]
        merged.append(jax.device_put(host, a.sharding))
    return tuple(merged)


def check_boundary(boundary: object, allowed: tuple[str, ...]) -> str:
    if not isinstance(boundary, str) or boundary not in allowed:
        raise ValueError(f"boundary: expected one of {allowed}, got {boundary!r}")
    return boundary


def check_end_velocities(
    end_velocities: tuple[ArrayLike, ArrayLike] | None,
    boundary: str,
    batch: tuple[int, ...],
    dtype,
) -> Array:
    """``(w_start, w_end)`` for ``boundary="clamped"`` as one ``(*batch, 2, 3)`` array (zeros
    for other boundaries, which take none); raises ValueError naming the argument."""
    if boundary != "clamped":
        if end_velocities is not None:
            raise ValueError(
                f"end_velocities: only for boundary='clamped', got boundary={boundary!r}"
            )
        return np.zeros(batch + (2, 3), dtype)  # NumPy: no compile of a fill per shape
    if end_velocities is None or len(end_velocities) != 2:
        raise ValueError(
            "end_velocities: expected (w_start, w_end), each (..., 3), for "
            f"boundary='clamped', got {end_velocities!r}"
        )
    vs = [check_last(v, 3, f"end_velocities[{i}]") for i, v in enumerate(end_velocities)]
    for i, v in enumerate(vs):
        try:
            np.broadcast_to(np.empty(v.shape[:-1]), batch)
        except ValueError:
            raise ValueError(
                f"end_velocities[{i}]: expected shape (..., 3) broadcasting to the keys' "
                f"batch {batch}, got shape {v.shape}"
            ) from None
    return jnp.stack([jnp.broadcast_to(v, batch + (3,)) for v in vs], -2).astype(dtype)


class AbstractSpline(eqx.Module):
    """Base of the rotation splines (see the module docstring for the conventions).

    Subclasses hold ``times (K,)`` and implement :meth:`_segment`; breakpoints default
    to ``times``.
    """

    times: eqx.AbstractVar[Array]
    #: Whether the curve passes through the keys at the knots (class-level facts that the
    #: audit, the tests and the benchmarks read instead of keeping lists of classes).
    interpolating: ClassVar[bool] = True
    #: The order of continuity of the curve: 0 (the curve only: the angular velocity
    #: jumps at the knots), 1 (the angular velocity is continuous) or 2 (the angular
    #: acceleration too).
    continuity: ClassVar[int] = 2
    #: How many consecutive keys one segment of the curve depends on (4 for the local
    #: constructions), or None where every key moves every segment through a global solve
    #: (``C2Spline``, the natural cubics): :func:`rotjax.fit.fit_spline` reads it for the
    #: bandwidth of its normal equations.
    key_support: ClassVar[int | None] = None
    #: The fields shared by every track (not batched): :meth:`at` maps over the others.
    shared_fields: ClassVar[tuple[str, ...]] = ("times",)
    #: The per-track field ``(..., K, c)`` whose leading axes are the batch.
    batch_field: ClassVar[str] = "keys"

    @classmethod
    def first_key(cls, segment: Array, num_keys: int) -> Array:
        """The first of the :attr:`key_support` consecutive keys that segment ``segment``
        (int array) depends on, for a spline of ``num_keys`` keys (classes with a
        :attr:`key_support` only): ``segment − 1`` (the key before the segment), kept
        inside the keys, unless the class says otherwise."""
        width = min(cls.key_support, num_keys)
        return jnp.clip(segment - 1, 0, num_keys - width)

    @classmethod
    def breakpoints(cls, times: Array) -> Array:
        """The segment boundaries ``(S + 1,)`` of a spline of this class on knot times
        ``times (K,)``: the knot times themselves unless the class says otherwise."""
        return times

    @property
    def breaks(self) -> Array:
        """Segment boundaries ``(S + 1,)``: :meth:`breakpoints` of the knot times."""
        return type(self).breakpoints(self.times)

    @abc.abstractmethod
    def _segment(self, idx: Array, t: Array) -> Array:
        """The curve of segment ``idx (T,)`` (int) at times ``t (T,)``: ``(..., T, 4)``."""

    def _segment_rates(self, idx: Array, t: Array) -> tuple[Array, Array, Array]:
        """``(q, ω_b, ω̇_b)`` of segment ``idx (T,)`` at ``t (T,)``, each ``(..., T, ·)``:
        by default two nested forward passes through :meth:`_segment` (module
        docstring); a class with a closed form overrides it."""
        return rates(lambda x: self._segment(idx, x), t)

    def _local(self, idx: Array, t: Array) -> Array:
        """``u = (t − b_i) / (b_{i+1} − b_i)``, the segment's own parameter (0 to 1 inside)."""
        b = self.breaks
        return (t - b[idx]) / (b[idx + 1] - b[idx])

    def _local_rate(self, idx: Array) -> Array:
        """``du/dt = 1/(b_{i+1} − b_i)`` of segment ``idx (T,)``, ``(T,)``."""
        b = self.breaks
        return 1.0 / (b[idx + 1] - b[idx])

    def segment_index(self, t: ArrayLike) -> Array:
        """Segment of each time, ``(T,)`` int (or a scalar): ``searchsorted`` on the
        breakpoints, right-continuous, clipped to the end segments."""
        b = self.breaks
        t = jnp.asarray(t, b.dtype)
        i = jnp.searchsorted(b, t, side="right") - 1
        return jnp.clip(i, 0, b.shape[0] - 2)

    def __call__(self, t: ArrayLike) -> Array:
        """Unit quaternions: ``(..., T, 4)`` for ``t (T,)``, ``(..., 4)`` for a scalar."""
        return self._evaluate(t, 0, "body", "right")

    def angular_velocity(self, t: ArrayLike, frame: str = "body") -> Array:
        """``ω(t)``: ``(..., T, 3)`` for ``t (T,)``, ``(..., 3)`` for a scalar; radians per
        unit of ``t``, body or space frame (module docstring)."""
        return self._evaluate(t, 1, frame, "right")

    def angular_acceleration(self, t: ArrayLike, frame: str = "body") -> Array:
        """``ω̇(t)``, shaped as :meth:`angular_velocity`; ``ω̇_space = R(q) ω̇_body``."""
        return self._evaluate(t, 2, frame, "right")

    def one_sided(self, t: ArrayLike, side: str = "left", order: int = 0) -> Array:
        """The left (``side="left"``: at a breakpoint, the segment that ends there) or right
        limit at ``t`` of the curve (``order=0``), of ``ω_b`` (1) or of ``ω̇_b`` (2): for
        checking continuity at the knots."""
        if side not in ("left", "right"):
            raise ValueError(f"side: expected 'left' or 'right', got {side!r}")
        if order not in (0, 1, 2):
            raise ValueError(f"order: expected 0, 1 or 2, got {order!r}")
        return self._evaluate(t, order, "body", side)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """The tracks' leading axes (the keys' ``...``)."""
        return tuple(getattr(self, type(self).batch_field).shape[:-2])

    def at(self, t: ArrayLike) -> Array:
        """The curve at one time per track: ``t`` broadcasts against :attr:`batch_shape`
        (each character at its own phase), giving ``(..., 4)``. Where :meth:`__call__`
        evaluates every track at every time of a ``(T,)`` ``t``, this maps over the
        tracks (``jax.vmap``), each at its own time; one compilation per spline type,
        shapes and dtype."""
        return self._at(t, 0, "body")

    def angular_velocity_at(self, t: ArrayLike, frame: str = "body") -> Array:
        """``ω`` at one time per track (:meth:`at`), ``(..., 3)``."""
        return self._at(t, 1, frame)

    def angular_acceleration_at(self, t: ArrayLike, frame: str = "body") -> Array:
        """``ω̇`` at one time per track (:meth:`at`), ``(..., 3)``."""
        return self._at(t, 2, frame)

    def _at(self, t: ArrayLike, order: int, frame: str) -> Array:
        _check_frame(frame)
        batch = self.batch_shape
        t = as_float_array(t, "t")
        try:
            ok = np.broadcast_shapes(t.shape, batch) == batch
        except ValueError:
            ok = False
        if not ok:
            raise ValueError(
                f"t: expected a shape that broadcasts to the tracks' batch shape {batch} "
                f"(one time per track), got shape {t.shape}; for every track at every time "
                f"of a (T,) t, call the spline itself"
            )
        n = int(np.prod(batch, dtype=int))
        ts = jnp.broadcast_to(t, batch).astype(self.times.dtype).reshape(n)
        leaves = _batched_leaves(self)
        flat = [x.reshape((n,) + x.shape[len(batch):]) for x in leaves]
        if all(batch_spec(x, 1) is None for x in (*flat, ts)):
            out = _at_kernel(self, flat, ts, order, frame)
        else:
            out = _at_sharded(self, flat, ts, order, frame)
        return out.reshape(batch + out.shape[1:])

    def _evaluate(self, t: ArrayLike, order: int, frame: str, side: str) -> Array:
        _check_frame(frame)
        t = as_float_array(t, "t")
        if t.ndim > 1:
            raise ValueError(f"t: expected a scalar or shape (T,), got shape {t.shape}")
        ts = jnp.atleast_1d(t).astype(self.times.dtype)
        found = batch_spec(ts, 1)
        if found is not None:
            return _on_sharded_times(self, ts, order, frame, side, found)
        left = jnp.asarray(side == "left")
        if order == 0:
            out = _values(self, ts, left)
        else:
            q, w, wdot = _derivatives(self, ts, left)
            out = w if order == 1 else wdot
            if frame == "space":
                out = _rotate(q, out)
        return out[..., 0, :] if t.ndim == 0 else out


@eqx.filter_jit
def _at_sharded(spline: AbstractSpline, flat: list[Array], ts: Array, order: int,
                frame: str) -> Array:
    """:func:`_at_kernel` per device on its own tracks (:func:`rotjax._sharding.map_tracks`),
    for tracks or times sharded over explicit mesh axes: the spline's shared arrays travel
    as a replicated argument (``shard_map`` cannot close over arrays on an explicit
    mesh), its per-track arrays as placeholders (the kernel puts each track's in).
    Compiled as one program (module docstring of :mod:`rotjax._sharding`)."""
    template = _with_leaves(spline, [jnp.zeros(x.shape[1:], x.dtype) for x in flat])
    arrays, rest = eqx.partition(template, eqx.is_array)

    def kernel(*a):
        return _at_kernel(eqx.combine(a[-1], rest), list(a[:-2]), a[-2], order, frame)

    return map_tracks(kernel, (*flat, ts), (arrays,), 1)


def _on_sharded_times(spline: AbstractSpline, ts: Array, order: int, frame: str, side: str,
                      found: tuple) -> Array:
    """The curve (or a rate) at times ``ts (T,)`` sharded over explicit mesh axes: each
    device evaluates its own times (``jax.shard_map``) on a replicated copy of the
    spline, and the result ``(..., T, ·)`` is sharded along ``T`` like ``ts``. (Traced
    directly, the segment search and the gathers by sharded indices do not type-check.)
    Compiled as one program (:func:`_sharded_times`)."""
    mesh, spec = found
    return _sharded_times(spline, ts, order, frame, side, mesh, tuple(spec))


@eqx.filter_jit
def _sharded_times(spline: AbstractSpline, ts: Array, order: int, frame: str, side: str,
                   mesh, spec: tuple) -> Array:
    replicated = NamedSharding(mesh, P())
    spline = jax.tree.map(
        lambda x: jax.sharding.reshard(x, replicated) if eqx.is_array(x) else x, spline)
    nb = len(spline.batch_shape)
    mapped = jax.shard_map(lambda s, t: s._evaluate(t, order, frame, side), mesh=mesh,
                           in_specs=(P(), P(*spec)), out_specs=P(*(None,) * nb, spec[0], None),
                           check_vma=False)
    return mapped(spline, ts)


def _batched_paths(spline: AbstractSpline) -> list[Callable]:
    """Getters of every per-track array of a spline (the fields not in
    ``shared_fields``), nested splines (a torque-minimal spline's curve) included."""
    paths: list[Callable] = []

    def field(getter: Callable, name: str) -> Callable:
        return lambda s: getattr(getter(s), name)

    def walk(m: AbstractSpline, getter: Callable) -> None:
        for f in dataclasses.fields(m):
            if f.name in type(m).shared_fields:
                continue
            v = getattr(m, f.name)
            if isinstance(v, AbstractSpline):
                walk(v, field(getter, f.name))
            elif isinstance(v, jax.Array):
                paths.append(field(getter, f.name))

    walk(spline, lambda s: s)
    return paths


def _batched_leaves(spline: AbstractSpline) -> list[Array]:
    return [g(spline) for g in _batched_paths(spline)]


def _with_leaves(spline: AbstractSpline, leaves: list[Array]) -> AbstractSpline:
    """``spline`` with its per-track arrays replaced by ``leaves`` (in
    :func:`_batched_paths` order)."""
    paths = _batched_paths(spline)
    return eqx.tree_at(lambda s: [g(s) for g in paths], spline, leaves)


@eqx.filter_jit
def _at_kernel(spline: AbstractSpline, flat: list[Array], ts: Array, order: int,
               frame: str) -> Array:
    """One track at one time, mapped over the flattened tracks (``jax.vmap``)."""

    def one(leaves, t):
        s = _with_leaves(spline, leaves)
        return s._evaluate(t, order, frame, "right")

    return jax.vmap(one)(flat, ts)


def _index(spline: AbstractSpline, ts: Array, left: Array) -> Array:
    idx = spline.segment_index(ts)
    return jnp.where(left & (idx > 0) & (ts == spline.breaks[idx]), idx - 1, idx)


@eqx.filter_jit
def _values(spline: AbstractSpline, ts: Array, left: Array) -> Array:
    """The curve at ``ts``: one compilation per spline type, shapes and dtype."""
    out = spline._segment(_index(spline, ts, left), ts)
    # The curve materialized once: without the barrier XLA:CPU fused the evaluation
    # (searches, gathers, exponentials) into each consumer of a component (the four
    # slices of component-wise code downstream), computing it several times. Measured in
    # `rotjax bench` (10⁴ × 31 bones, CatmullRom, one device): 28.4 → 18.0 ms a frame.
    return jax.lax.optimization_barrier(out)


@eqx.filter_jit
def _derivatives(spline: AbstractSpline, ts: Array, left: Array) -> tuple[Array, Array, Array]:
    """``(q, ω_b, ω̇_b)`` at ``ts`` (:func:`rotjax._kinematics.rates`, each segment held
    fixed; ``ω_s = R ω_b`` and ``ω̇_s = R ω̇_b``)."""
    return spline._segment_rates(_index(spline, ts, left), ts)


def gather(coeffs: Array, idx: Array) -> Array:
    """``coeffs[..., idx, :, :]``: per-segment coefficients ``(..., S, n, c)`` at ``idx
    (T,)``, giving ``(..., T, n, c)``."""
    return jnp.take(coeffs, idx, axis=-3)


def horner_rates(c: Array, u: Array, rate: Array) -> tuple[Array, Array, Array]:
    """:func:`horner` and its first two derivatives in ``t``, ``(..., T, c)`` each, for
    ``u`` with ``du/dt = rate (T,)`` (:meth:`AbstractSpline._local_rate`)."""
    n = c.shape[-2]
    k = np.arange(1, n, dtype=float)
    d1 = horner(c[..., 1:, :] * jnp.asarray(k[:, None], c.dtype), u)
    d2 = horner(c[..., 2:, :] * jnp.asarray((k[:-1] * k[1:])[:, None], c.dtype), u)
    rate = rate[:, None]
    return horner(c, u), d1 * rate, d2 * (rate * rate)


def keyed_exp(key: Array, r: Array) -> Array:
    """``key ⊗ exp(r)`` for keys and rotation vectors at the sample times, ``exp(r)``
    materialized first (an optimization barrier): fused into the product, whose four
    components each read all four of ``exp(r)``, its sine and cosine were computed per
    component (``C2Spline``, 300 tracks × 100 keys at 1 000 times, float32, alternated in
    one process: 8.0–18.3 ms a call without the barrier, 4.5–9.1 ms with it)."""
    return _mul(key, jax.lax.optimization_barrier(_exp(r)))


def normalize_cubic(p: Array) -> Array:
    """``p/|p|`` of a cubic through unit keys ``p (..., T, 4)``, its norm of order one
    (:func:`rotjax._quat._normalize_bounded`), ``p`` materialized first (an optimization
    barrier): fused into the normalization, the gathers and the Horner steps were
    computed once per component."""
    return _normalize_bounded(jax.lax.optimization_barrier(p))


def horner(c: Array, u: Array) -> Array:
    """``Σ_k c[..., k, :] u^k`` for gathered coefficients ``(..., T, n, c)`` and ``u (T,)``."""
    u = u[:, None]
    out = c[..., -1, :]
    for k in range(c.shape[-2] - 2, -1, -1):
        out = c[..., k, :] + u * out
    return out


class AbstractQuaternionCubic(AbstractSpline):
    """A piecewise cubic on R⁴, normalized: ``q(t) = p(u)/|p(u)|`` with per-segment
    power-basis coefficients ``coeffs (..., K−1, 4, 4)`` (axis −2: powers of ``u``, axis
    −1: components): the shared constructor and evaluator of the "quaternions as linear"
    splines. ``Cls(times (K,), keys (..., K, 4))``: the keys unflipped, then the cubic
    Hermite segments with the knot tangents of the subclass's :meth:`tangents`."""

    times: Array
    keys: Array
    coeffs: Array

    def __init__(self, times: ArrayLike, keys: ArrayLike):
        times, keys = check_knots(times, keys)
        self.times = times
        self.keys, self.coeffs = _quaternion_cubic(times, keys, type(self).tangents)

    @staticmethod
    @abc.abstractmethod
    def tangents(times: Array, keys: Array) -> Array:
        """Knot tangents ``(..., K, 4)`` (``dq/dt``) of the unflipped keys."""

    def _segment(self, idx: Array, t: Array) -> Array:
        return normalize_cubic(horner(gather(self.coeffs, idx), self._local(idx, t)))

    def _segment_rates(self, idx: Array, t: Array) -> tuple[Array, Array, Array]:
        """Closed form (:func:`rotjax._kinematics.normalized_rates` of the cubic)."""
        p, pd, pdd = horner_rates(gather(self.coeffs, idx), self._local(idx, t),
                                  self._local_rate(idx))
        return (normalize_cubic(p), *normalized_rates(p, pd, pdd))


@functools.partial(jax.jit, static_argnums=2)
def _quaternion_cubic(times: Array, keys: Array, tangents) -> tuple[Array, Array]:
    """The unflipped keys and the segments' coefficients (one compilation per class and
    shape)."""
    keys = _unflip(keys)
    m = tangents(times, keys)
    h = jnp.diff(times)
    return keys, hermite(keys[..., :-1, :], keys[..., 1:, :], m[..., :-1, :], m[..., 1:, :], h)
