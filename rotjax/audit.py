"""The property audit: the seed's three properties, measured for every interpolant.

Bloom, Blow and Muratori (§2) rate interpolation schemes by three properties: a
torque-minimal path, constant angular velocity, and commutativity. :func:`audit`
measures them with :mod:`rotjax.measure` on a fixed, seeded suite of key pairs, in
float64 (switched on for the duration of the call only, so the tolerances below mean
something), and returns the table as data; ``rotjax audit`` prints it.

- *Torque-minimal path*: a two-key path is torque-minimal when it follows the geodesic,
  so this is :func:`rotjax.measure.geodesic_deviation`: verdict "yes" when the largest
  rotation angle off the arc is below ``PATH_TOL`` and the length ratio is within
  ``PATH_TOL`` of 1, on every pair.
- *Constant angular velocity*: the angular speed sampled at ``SPEED_SAMPLES`` values of
  ``t``; verdict "yes" when ``max/min − 1`` is below ``SPEED_TOL`` on every pair (the
  coefficient of variation is reported too).
- *Commutativity*: :func:`rotjax.measure.commutativity_error` of each method's blend form
  over every order of 3, 4 and 5 seeded rotations with normalized weights; verdict
  "yes" below ``COMMUTE_TOL`` rad. Blend forms: slerp, onlerp and retimed nlerp as a
  chain of two-key steps with ``t_k = w_k / Σ_{j≤k} w_j``; nlerp as
  :func:`rotjax.blend_nlerp`; expmap_lerp and log_lerp as :func:`rotjax.blend_log` about
  the identity.

Each verdict is computed from these tolerances, and compared with what the seed claims
(its §2 table and §4, see ``docs/seed-claims.md``, claims 1 and 4).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from rotjax import _data, affine, dualquat, measure
from rotjax._lie import _log
from rotjax._quat import _distance
from rotjax.blend import blend_log, blend_nlerp
from rotjax.conversions import as_matrix, from_matrix
from rotjax.interpolate import (
    expmap_lerp,
    log_lerp,
    mrp_lerp,
    nlerp,
    nlerp_retime,
    onlerp,
    slerp,
)

__all__ = ["audit", "AuditResult", "METHODS", "PAIRS", "format_markdown"]

PATH_TOL = 1e-6
SPEED_TOL = 1e-6
COMMUTE_TOL = 1e-9
SPEED_SAMPLES = 65
PATH_INTERVALS = 256
SEED = 20020721  # SIGGRAPH 2002


def _retimed(q0, q1, t):
    return nlerp(q0, q1, nlerp_retime(q0, q1, t))


def _exp_lerp(q0, q1, t):
    return expmap_lerp(_log(q0), _log(q1), t)


def _chain(step: Callable) -> Callable:
    """A blend of ``N`` rotations as ``N − 1`` two-key steps, ``t_k = w_k / Σ_{j≤k} w_j``
    (``t_k = 0`` while the sum is 0, so that zero-weight padding changes nothing), by a
    ``lax.scan`` (one copy of the step in the compiled graph)."""

    def blend(qs, w):
        def one(carry, item):
            acc, total = carry
            q, wk = item
            total = total + wk
            t = jnp.where(total > 0, wk / jnp.where(total > 0, total, 1.0), 0.0)
            return (step(acc, q, t), total), None

        items = (jnp.moveaxis(qs[..., 1:, :], -2, 0), jnp.moveaxis(w[..., 1:], -1, 0))
        (acc, _), _ = jax.lax.scan(one, (qs[..., 0, :], w[..., 0]), items)
        return acc

    return blend


def _alexa_lerp(q0, q1, t):
    """Alexa's matrix interpolation of the keys' rotation matrices, back to quaternions."""
    return from_matrix(affine.lerp(as_matrix(q0), as_matrix(q1), t))


def _alexa_combine(qs, w):
    return from_matrix(affine.combine(as_matrix(qs), w))


def _rigid(q):
    return dualquat.from_rigid(q, jnp.zeros(q.shape[:-1] + (3,), q.dtype))


def _sclerp(q0, q1, t):
    return dualquat.sclerp(_rigid(q0), _rigid(q1), t)[..., :4]


def _dlb_curve(q0, q1, t):
    t = jnp.broadcast_to(t, q0.shape[:-1])
    w = jnp.stack([1.0 - t, t], axis=-1)
    return dualquat.blend(jnp.stack([_rigid(q0), _rigid(q1)], axis=-2), w)[..., :4]


def _dlb(qs, w):
    return dualquat.blend(_rigid(qs), w)[..., :4]


@dataclasses.dataclass(frozen=True)
class Method:
    name: str
    curve: Callable  # (q0, q1, t) -> q
    blend: Callable  # (qs, weights) -> q
    blend_name: str
    seed_claims: tuple[bool | None, bool | None, bool | None]  # path, speed, commutative


_EXPMAP_CLAIMS = (False, True, True)  # seed §2 table and §4 ("the exponential map *is* ...")
METHODS: tuple[Method, ...] = (
    Method("slerp", slerp, _chain(slerp), "chain of slerps", (True, True, False)),
    Method("nlerp", nlerp, blend_nlerp, "blend_nlerp", (True, False, True)),
    Method("onlerp", onlerp, _chain(onlerp), "chain of onlerps", (None, None, None)),
    Method("retimed nlerp", _retimed, _chain(_retimed), "chain of retimed nlerps",
           (None, None, None)),
    Method("expmap_lerp", _exp_lerp, blend_log, "blend_log", _EXPMAP_CLAIMS),
    Method("log_lerp shortest", lambda a, b, t: log_lerp(a, b, t, "shortest"), blend_log,
           "blend_log", _EXPMAP_CLAIMS),
    Method("log_lerp none", lambda a, b, t: log_lerp(a, b, t, "none"), blend_log,
           "blend_log", _EXPMAP_CLAIMS),
    Method("log_lerp alexa", lambda a, b, t: log_lerp(a, b, t, "alexa"), blend_log,
           "blend_log", _EXPMAP_CLAIMS),
    # modified Rodrigues parameters: a rational map of the kind the seed's §7 points to
    # ("see also the Rational Map papers"), not in its table
    Method("mrp_lerp", mrp_lerp, _chain(mrp_lerp), "chain of mrp_lerps", (None, None, None)),
    # Alexa's operators on the rotation matrices (rotjax.affine): the seed's §3 says
    # this is exponential-map interpolation, so its claims are expmap's
    Method("affine.lerp (Alexa, matrices)", _alexa_lerp, _alexa_combine, "affine.combine",
           _EXPMAP_CLAIMS),
    # dual quaternions (rotjax.dualquat), rotation parts of pure rotations
    Method("dualquat.sclerp", _sclerp, _chain(_sclerp), "chain of sclerps",
           (None, None, None)),
    Method("dualquat.blend (DLB)", _dlb_curve, _dlb, "dualquat.blend", (None, None, None)),
)


def _pair_suite() -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The seeded key pairs ``(label, q0, q1)`` (float64 numpy)."""
    rng = np.random.default_rng(SEED)

    def rot(axis, deg):
        return _data.from_axis_angle(axis, np.deg2rad(deg))

    def rand_axis():
        return rng.normal(size=3)

    pairs = []
    for deg in (5.0, 30.0, 60.0, 90.0, 120.0, 150.0, 170.0):
        q0 = rot(rand_axis(), rng.uniform(20, 160))
        step = rot(rand_axis(), deg)
        pairs.append((f"{deg:g} deg apart", q0, _data.qmul(q0, step)))
    ax = rand_axis()
    pairs.append(("common axis, 40 to 160 deg", rot(ax, 40.0), rot(ax, 160.0)))
    pairs.append(("one key the identity, 140 deg", np.array([1.0, 0, 0, 0]), rot(ax, 140.0)))
    q0 = rot(rand_axis(), 70.0)
    tiny = rot(rand_axis(), 0.06)  # q0·q1 ≈ −1: the same rotation (nearly), opposite sign
    pairs.append(("q0·q1 ≈ −1 (0.06 deg, opposite signs)", q0, -_data.qmul(q0, tiny)))
    near_pi = rot(rand_axis(), 179.9)  # q0·q1 ≈ 0: rotations nearly a half turn apart
    pairs.append(("179.9 deg apart (q0·q1 ≈ 0)", q0, _data.qmul(q0, near_pi)))
    # Across θ = π: 172° about n and about −n are 16° apart, but their logs are 6 rad
    # apart, so the exp-map neighborhood decides the path.
    n = rand_axis()
    pairs.append(("172 deg about n and about −n (16 deg apart)", rot(n, 172.0), rot(-n, 172.0)))
    return pairs


PAIRS = (
    "5 deg apart",
    "30 deg apart",
    "60 deg apart",
    "90 deg apart",
    "120 deg apart",
    "150 deg apart",
    "170 deg apart",
    "common axis, 40 to 160 deg",
    "one key the identity, 140 deg",
    "q0·q1 ≈ −1 (0.06 deg, opposite signs)",
    "179.9 deg apart (q0·q1 ≈ 0)",
    "172 deg about n and about −n (16 deg apart)",
)  # the labels of _pair_suite(), kept static so that importing this module computes nothing


BLEND_SPREADS = (0.5, 2.0)  # rotation angles of the blend inputs from the identity


BLEND_SIZES = (3, 4, 5)


def _blend_sets() -> tuple[np.ndarray, np.ndarray]:
    """``qs (S, 5, 4)`` and normalized weights ``(S, 5)``: for N = 3, 4, 5 (in that order)
    one set of N seeded rotations per spread of :data:`BLEND_SPREADS`, padded to 5 by
    identities of weight 0 (which change no blend and no chain, so that every set runs
    through one compiled function; the orders of 5 include every order of the N)."""
    rng = np.random.default_rng(SEED + 1)
    top = max(BLEND_SIZES)
    qs, ws = [], []
    for n in BLEND_SIZES:
        rv = _data.unit(rng.normal(size=(len(BLEND_SPREADS), n, 3)))
        rv *= np.asarray(BLEND_SPREADS)[:, None, None]
        w = rng.uniform(0.2, 1.0, (len(BLEND_SPREADS), n))
        q = np.concatenate([_data.qexp(rv), np.zeros((len(BLEND_SPREADS), top - n, 4))], 1)
        q[:, n:, 0] = 1.0
        qs.append(q)
        ws.append(np.concatenate([w / w.sum(-1, keepdims=True),
                                  np.zeros((len(BLEND_SPREADS), top - n))], 1))
    return np.concatenate(qs), np.concatenate(ws)


@dataclasses.dataclass
class AuditResult:
    """The audit as data. ``rows``: one dict per method with its measurements (per pair
    and summarized) and verdicts; ``pairs``: the pair labels; ``tolerances``."""

    rows: list[dict[str, Any]]
    pairs: list[str]
    tolerances: dict[str, float]
    seconds: float
    splines: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    alexa_vs_expmap: float | None = None

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _measure_method(m: Method, q0: jax.Array, q1: jax.Array, ts: jax.Array, qs, w):
    """Everything the audit measures of one method, in one compiled function."""

    def curve(t):
        return m.curve(q0, q1, t)

    dev = measure.geodesic_deviation(curve, 0.0, 1.0, n=PATH_INTERVALS)
    sp = measure.speed_profile(curve, ts)  # (P, T)
    comm = measure.commutativity_error(m.blend, qs, w)  # (S,)
    return dev.max_angle, dev.length_ratio, sp, comm


def _alexa_is_expmap(q0: jax.Array, q1: jax.Array, ts: jax.Array) -> jax.Array:
    """The seed's §3 as a number: the largest rotation angle between Alexa's lerp of the
    rotation matrices and exponential-map interpolation of the principal logs without
    neighbourhood handling (:func:`rotjax.log_lerp`, ``"none"``), over the pair suite and
    ``ts``."""
    a = jax.vmap(lambda t: _alexa_lerp(q0, q1, t))(ts)
    b = jax.vmap(lambda t: log_lerp(q0, q1, t, "none"))(ts)
    return jnp.max(_distance(a, b))


SPLINE_TRACKS = (("small steps", 10.0, 30.0), ("medium steps", 30.0, 90.0),
                 ("wide steps", 90.0, 160.0))
SPLINE_KEYS = 6
SPLINE_SAMPLES = 32  # samples per segment of the torque-minimal reference
SPLINE_QUADRATURE = 1024  # Simpson intervals for ∫|ω̇|² dt


def _spline_tracks() -> tuple[np.ndarray, np.ndarray]:
    """One seeded track of :data:`SPLINE_KEYS` keys per entry of :data:`SPLINE_TRACKS`, on
    shared uneven times (float64; call inside x64)."""
    rng = np.random.default_rng(SEED + 1)
    times = _data.uneven_times(rng, SPLINE_KEYS)
    tracks = [_data.random_walk(rng, (), SPLINE_KEYS, lo, hi, start="identity")
              for _, lo, hi in SPLINE_TRACKS]
    return times, np.stack(tracks)


def energy_ratio(spline, reference, t0: float, t1: float, n: int = 1024) -> np.ndarray:
    """``∫|ω̇|² dt`` of ``spline`` over that of ``reference`` on ``[t0, t1]``, per track
    (:func:`rotjax.measure.torque_energy`, the same Simpson rule for both): 1 means
    torque-minimal; ∞ for a spline whose angular velocity jumps at the knots
    (``continuity = 0``). The one computation of the ratio, for the audit and the
    benchmark."""
    return np.asarray(_torque_energy(spline, t0, t1, n)) / np.asarray(
        _torque_energy(reference, t0, t1, n))


def _torque_energy(spline, t0: float, t1: float, n: int):
    """:func:`rotjax.measure.torque_energy`, but ∞ for a spline whose ω jumps at the knots
    (``continuity = 0``): ω̇ has impulses there, which the quadrature of the segments'
    (zero) ω̇ cannot see."""
    energy = measure.torque_energy(spline, t0, t1, n=n)
    if getattr(type(spline), "continuity", 2) == 0:
        return jnp.full_like(energy, jnp.inf)
    return energy


def _spline_energy(s, t0, t1, ts):
    """``(∫|ω̇|² dt, speed CV)`` per track of a spline; the speed at the quadrature's
    nodes ``ts``, so that both come from one compiled derivative of the spline."""
    energy = _torque_energy(s, t0, t1, SPLINE_QUADRATURE)
    speed = jnp.linalg.norm(s.angular_velocity(ts), axis=-1)
    return energy, jnp.std(speed, axis=-1) / jnp.mean(speed, axis=-1)


def _spline_rows(progress: Callable[[str], None] | None) -> list[Callable]:
    """The spline section as independent jobs (each builds and measures one spline
    class, or the torque-minimal reference), and a function that assembles the rows."""
    from rotjax import spline as sp

    times, keys = _spline_tracks()
    t0, t1 = float(times[0]), float(times[-1])
    ts = jnp.linspace(t0, t1, SPLINE_QUADRATURE + 1)
    measure_one = _spline_energy

    def reference():
        if progress:
            progress("splines: torque-minimal reference")
        ref = sp.torque_minimal_spline(times, keys, SPLINE_SAMPLES)
        return ref, measure_one(ref, t0, t1, ts)

    def one(cls):
        if progress:
            progress(f"splines: {cls.__name__}")
        # built as users build it (eagerly: C2Spline's fallback compiles only if needed)
        return measure_one(cls(times, keys), t0, t1, ts)

    return [reference] + [lambda c=cls: one(c) for cls in sp.SPLINES]


def _spline_table(results: list) -> list[dict[str, Any]]:
    from rotjax import spline as sp

    ref, (e_ref, cv_ref) = results[0]
    e_ref = np.asarray(e_ref)
    rows = []
    named = [(cls.__name__, r) for cls, r in zip(sp.SPLINES, results[1:], strict=True)]
    for name, (e, cv) in [*named, ("torque-minimal (reference)", (e_ref, cv_ref))]:
        e, cv = np.asarray(e), np.asarray(cv)
        rows.append({
            "spline": name,
            "energy_ratio_per_track": (e / e_ref).tolist(),
            "speed_cv_per_track": cv.tolist(),
            "energy_ratio_max": float(np.max(e / e_ref)),
            "speed_cv_max": float(np.max(cv)),
            "reference_converged": np.asarray(ref.converged).tolist(),
        })
    return rows


def _method_row(m: Method, out) -> dict[str, Any]:
    max_angle, ratio, sp, comm = (np.asarray(x) for x in out)
    comm = comm.tolist()
    smin, smax = sp.min(axis=-1), sp.max(axis=-1)
    spread = np.where(smin > 0, smax / np.where(smin > 0, smin, 1.0) - 1.0, np.inf)
    cv = sp.std(axis=-1) / sp.mean(axis=-1)
    path_val = float(max(max_angle.max(), np.abs(ratio - 1.0).max()))
    verdicts = (
        bool(max_angle.max() < PATH_TOL and np.abs(ratio - 1.0).max() < PATH_TOL),
        bool(spread.max() < SPEED_TOL),
        bool(max(comm) < COMMUTE_TOL),
    )
    return {
        "method": m.name,
        "blend_form": m.blend_name,
        "per_pair": {
            "geodesic_max_angle": max_angle.tolist(),
            "length_ratio": ratio.tolist(),
            "speed_max_over_min_minus_1": spread.tolist(),
            "speed_cv": cv.tolist(),
            "speed_profile": sp.tolist(),
        },
        "commutativity_per_set": comm,
        "geodesic_max_angle": float(max_angle.max()),
        "length_ratio_minus_1": float(np.abs(ratio - 1.0).max()),
        "path": path_val,
        "speed_max_over_min_minus_1": float(spread.max()),
        "speed_cv": float(cv.max()),
        "commutativity": float(max(comm)),
        "verdicts": {
            "torque_minimal_path": verdicts[0],
            "constant_angular_velocity": verdicts[1],
            "commutative": verdicts[2],
        },
        "seed_claims": {
            "torque_minimal_path": m.seed_claims[0],
            "constant_angular_velocity": m.seed_claims[1],
            "commutative": m.seed_claims[2],
        },
    }


def _x64(job: Callable) -> Callable:
    def run():
        with jax.enable_x64(True):  # thread-local: set in each worker
            return job()

    return run


def audit(
    progress: Callable[[str], None] | None = None, splines: bool = True, workers: int = 2
) -> AuditResult:
    """Measure the seed's three properties for every method of :data:`METHODS` on the
    pair suite (:data:`PAIRS`) and the blend sets, and (``splines=True``) every class of
    :data:`rotjax.spline.SPLINES` against the torque-minimal reference; returns an
    :class:`AuditResult`.

    Runs in float64 (``jax.enable_x64`` inside this call only). ``progress``, if given,
    is called with a short status string as each job starts. The work is compile-bound:
    each method is one compiled function (curve measures and every blend set), each
    spline one more, and the jobs run on ``workers`` threads, since XLA compiles
    release the GIL (2 on a 2-core machine: the audit's wall time about halves).
    """
    start = time.perf_counter()
    with jax.enable_x64(True):
        suite = _pair_suite()
        assert tuple(p[0] for p in suite) == PAIRS
        q0 = np.stack([p[1] for p in suite])
        q1 = np.stack([p[2] for p in suite])
        qs, w = _blend_sets()

        def method_job(i: int, m: Method) -> Callable:
            def run():
                if progress:
                    progress(f"[{i + 1}/{len(METHODS)}] {m.name}")
                fn = jax.jit(lambda *a: _measure_method(m, *a))
                ts = jnp.linspace(0.0, 1.0, SPEED_SAMPLES)
                return fn(jnp.asarray(q0), jnp.asarray(q1), ts, jnp.asarray(qs), jnp.asarray(w))

            return run

        jobs = [method_job(i, m) for i, m in enumerate(METHODS)]

        def alexa_job():
            ts = jnp.linspace(0.0, 1.0, SPEED_SAMPLES)
            return jax.jit(_alexa_is_expmap)(jnp.asarray(q0), jnp.asarray(q1), ts)

        jobs.append(alexa_job)
        spline_jobs = _spline_rows(progress) if splines else []
        # the slowest jobs first, so that the two workers finish together
        first = len(jobs)
        order = list(range(first, first + len(spline_jobs))) + list(range(first))
        everything = jobs + spline_jobs
        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            futures = {i: pool.submit(_x64(everything[i])) for i in order}
            results = [futures[i].result() for i in range(len(everything))]
        rows = [_method_row(m, out) for m, out in zip(METHODS, results, strict=False)]
        alexa = float(results[len(METHODS)])
        spline_rows = _spline_table(results[first:]) if splines else []
    return AuditResult(
        rows=rows,
        splines=spline_rows,
        pairs=list(PAIRS),
        tolerances={
            "path": PATH_TOL,
            "speed": SPEED_TOL,
            "commutativity": COMMUTE_TOL,
            "speed_samples": SPEED_SAMPLES,
            "path_intervals": PATH_INTERVALS,
        },
        seconds=time.perf_counter() - start,
        alexa_vs_expmap=alexa,
    )


def _cell(value: str, verdict: bool, claim: bool | None) -> str:
    word = "yes" if verdict else "no"
    if claim is None:
        return f"{value} **{word}**"
    if claim == verdict:
        return f"{value} **{word}** (seed: {'yes' if claim else 'no'})"
    return f"{value} **{word}** ≠ seed ({'yes' if claim else 'no'})"


def format_markdown(result: AuditResult) -> str:
    """The table in markdown, with the tolerances in its header."""
    tol = result.tolerances
    lines = [
        f"Property audit (float64; {len(result.pairs)} key pairs, "
        f"{int(tol['speed_samples'])} speed samples, geodesic deviation on "
        f"{int(tol['path_intervals'])} intervals; {result.seconds:.1f} s)",
        "",
        f"| method | torque-minimal path: max(angle off the geodesic, \\|length ratio − 1\\|)"
        f" < {tol['path']:g} | constant angular velocity: speed max/min − 1 < {tol['speed']:g}"
        f" (CV) | commutative: blend change over orders < {tol['commutativity']:g} rad |",
        "| --- | --- | --- | --- |",
    ]
    for r in result.rows:
        v, c = r["verdicts"], r["seed_claims"]
        lines.append(
            f"| {r['method']} | "
            + _cell(f"{r['path']:.1e}", v["torque_minimal_path"], c["torque_minimal_path"])
            + " | "
            + _cell(
                f"{r['speed_max_over_min_minus_1']:.1e} ({r['speed_cv']:.1e})",
                v["constant_angular_velocity"],
                c["constant_angular_velocity"],
            )
            + " | "
            + _cell(f"{r['commutativity']:.1e}", v["commutative"], c["commutative"])
            + f" ({r['blend_form']}) |"
        )
    lines += ["", "Pairs: " + "; ".join(result.pairs) + "."]
    if result.alexa_vs_expmap is not None:
        lines += [
            "",
            "The seed's §3: on pure rotations Alexa's `affine.lerp` is exponential-map "
            "interpolation of the principal logs without neighbourhood handling "
            "(`log_lerp(..., \"none\")`): largest rotation angle between them over the "
            f"pairs and {int(tol['speed_samples'])} values of t: "
            f"{result.alexa_vs_expmap:.1e} rad.",
        ]
    if result.splines:
        labels = [t[0] for t in SPLINE_TRACKS]
        lines += [
            "",
            f"Splines (float64; {len(labels)} tracks of {SPLINE_KEYS} keys at uneven times: "
            + ", ".join(f"{a} ({lo:g}–{hi:g}°)" for a, lo, hi in SPLINE_TRACKS)
            + f"): ∫|ω̇|² dt over the torque-minimal reference's ({SPLINE_SAMPLES} samples a "
            "segment; the cumulative B-spline approximates, so it can fall below 1), and the "
            "angular speed's coefficient of variation",
            "",
            "| spline | " + " | ".join(f"energy ratio, {a}" for a in labels)
            + " | speed CV (worst) |",
            "| --- | " + " | ".join("---" for _ in labels) + " | --- |",
        ]
        for r in result.splines:
            cells = " | ".join("∞ (ω jumps at the knots)" if np.isinf(x) else f"{x:.3f}"
                               for x in r["energy_ratio_per_track"])
            lines.append(f"| {r['spline']} | {cells} | {r['speed_cv_max']:.2f} |")
    return "\n".join(lines)


def _stderr_progress(msg: str) -> None:
    print(f"\raudit: {msg:<40}", end="", file=sys.stderr, flush=True)

