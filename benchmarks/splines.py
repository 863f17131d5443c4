"""Benchmark of rotjax's rotation splines against scipy's RotationSpline and Slerp.

Data (float32 for rotjax, float64 inside scipy, which computes in float64 whatever it is
given): ``--tracks`` tracks (default 10³) of ``--keys`` keys (default 100) at shared,
non-uniform knot times (segment lengths uniform in [0.5, 1.5]), each track a random walk
of rotations with steps of about 0.5 rad; ``--times`` sample times (default 10⁴), sorted,
uniform over the span, shared by every track.

Timed, each on the same data:

- **evaluation**: every rotjax class built once (outside the timing), then a jitted
  ``spline(ts)`` over all tracks at once: ``tracks × times`` samples a call; scipy's
  ``RotationSpline`` and ``Slerp`` have one leading axis (one track), so they are built
  once per track and called once per track in a Python loop, and their time is that of
  the whole loop;
- **construction**: ``C2Spline`` (jitted, compiled outside the timing; the Newton solve
  for every track in one call) beside ``RotationSpline(times, Rotation)`` in a loop over
  the tracks. Compile time is reported apart.

Every jitted call is compiled and warmed up outside the timing and waited for with
``jax.block_until_ready``; a time is the best of ``--repeats`` samples, with the samples
of all the calls interleaved (``benchmarks/_timing.py``), so the ratios, taken within one
run, share the machine's load. Throughput = samples per second. ``--scipy-tracks`` limits
the scipy loops to the first tracks (default: all) and scales nothing: the scipy rates are
per sample of the tracks it ran.

Run: ``python benchmarks/splines.py`` (about two minutes here), or smaller with
``--tracks 100 --times 1000``.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation, RotationSpline, Slerp

try:
    from benchmarks._timing import (
        format_ratio,
        format_time,
        machine_description,
        markdown_table,
        time_calls,
    )
except ImportError:  # run as a script: benchmarks/ itself is on sys.path
    from _timing import (  # type: ignore[no-redef]
        format_ratio,
        format_time,
        machine_description,
        markdown_table,
        time_calls,
    )

import rotjax as rj
from rotjax import spline as sp

CLASSES = [
    sp.CatmullRom,
    sp.QuaternionBSpline,
    sp.Squad,
    sp.ExpMapSpline,
    sp.CumulativeBSpline,
    sp.C2Spline,
]


def make_data(tracks: int, keys: int, times: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, keys - 1))])
    steps = 0.5 * rng.standard_normal((tracks, keys, 3))
    q0 = rng.normal(size=(tracks, 4))
    # keys: q_0 ⊗ exp(s_1) ⊗ … ⊗ exp(s_i), composed in float64
    with jax.enable_x64(True):
        q = [q0 / np.linalg.norm(q0, axis=-1, keepdims=True)]
        inc = np.asarray(rj.from_rotvec(steps))
        for i in range(1, keys):
            q.append(np.asarray(rj.multiply(q[-1], inc[:, i])))
    q = np.stack(q, axis=1)
    ts = np.sort(rng.uniform(t[0], t[-1], times))
    return t, q, ts


def scipy_eval(splines, ts):
    def run():
        return [s(ts) for s in splines]

    return run


def scipy_build(t, rots):
    def run():
        return [RotationSpline(t, r) for r in rots]

    return run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tracks", type=int, default=1000)
    parser.add_argument("--keys", type=int, default=100)
    parser.add_argument("--times", type=int, default=10_000)
    parser.add_argument("--scipy-tracks", type=int, default=None)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--max-time", type=float, default=6.0)
    args = parser.parse_args(argv)

    t64, q64, ts64 = make_data(args.tracks, args.keys, args.times)
    n_scipy = args.tracks if args.scipy_tracks is None else min(args.scipy_tracks, args.tracks)
    t32 = jnp.asarray(t64, jnp.float32)
    q32 = jnp.asarray(q64, jnp.float32)
    ts32 = jnp.asarray(ts64, jnp.float32)

    print("# rotjax splines benchmark\n")
    for line in machine_description():
        print(f"- {line}")
    print(f"- scipy {importlib.metadata.version('scipy')}")
    print(
        f"- {args.tracks} tracks × {args.keys} keys, {args.times} sample times "
        f"({args.tracks * args.times:.3g} samples a call); rotjax float32; scipy loops over "
        f"{n_scipy} tracks (one leading axis), float64"
    )

    build = {cls: eqx.filter_jit(cls) for cls in CLASSES}
    evaluate = eqx.filter_jit(lambda s, ts: s(ts))
    splines = {}
    compile_s = {}
    for cls in CLASSES:
        start = time.perf_counter()
        splines[cls] = jax.block_until_ready(build[cls](t32, q32))
        compile_s[cls] = time.perf_counter() - start
    c2 = splines[sp.C2Spline]
    print(
        f"- C2Spline: all {args.tracks} tracks converged: {bool(jnp.all(c2.converged))}, "
        f"largest residual {float(jnp.max(c2.residual)):.2g} rad/s²"
    )

    rots = [Rotation.from_quat(np.roll(q64[i], -1, axis=-1)) for i in range(n_scipy)]
    rs = [RotationSpline(t64, r) for r in rots]
    sl = [Slerp(t64, r) for r in rots]
    calls = [(evaluate, (splines[cls], ts32)) for cls in CLASSES]
    calls += [(scipy_eval(rs, ts64), ()), (scipy_eval(sl, ts64), ())]
    calls += [(build[sp.C2Spline], (t32, q32)), (scipy_build(t64, rots), ())]
    print(f"- timing {len(calls)} calls, interleaved, best of {args.repeats} …", flush=True)
    secs = time_calls(calls, repeats=args.repeats, min_time=0.0, max_time=args.max_time)

    n_ours = args.tracks * args.times
    n_sc = n_scipy * args.times
    rate = {cls.__name__: n_ours / s for cls, s in zip(CLASSES, secs, strict=False)}
    rate_rs = n_sc / secs[len(CLASSES)]
    rate_sl = n_sc / secs[len(CLASSES) + 1]
    rows = []
    for cls, s in zip(CLASSES, secs, strict=False):
        r = rate[cls.__name__]
        rows.append(
            [
                f"`{cls.__name__}`",
                format_time(s),
                f"{r / 1e6:.3g} M/s",
                format_ratio(r / rate_rs),
                format_ratio(r / rate_sl),
            ]
        )
    rows.append(["scipy `RotationSpline`", format_time(secs[len(CLASSES)]),
                 f"{rate_rs / 1e6:.3g} M/s", "1×", format_ratio(rate_rs / rate_sl)])
    rows.append(["scipy `Slerp`", format_time(secs[len(CLASSES) + 1]),
                 f"{rate_sl / 1e6:.3g} M/s", format_ratio(rate_sl / rate_rs), "1×"])
    print("\n## Evaluation throughput\n")
    print(markdown_table(
        ["spline", "time a call", "samples/s", "vs RotationSpline", "vs Slerp"], rows
    ))

    b_ours, b_sc = secs[-2], secs[-1]
    per_track_ours = b_ours / args.tracks
    per_track_sc = b_sc / n_scipy
    print("\n## Construction\n")
    print(markdown_table(
        ["", "time", "per track", "ratio"],
        [
            ["`C2Spline` (Newton, all tracks in one call)", format_time(b_ours),
             format_time(per_track_ours), format_ratio(per_track_sc / per_track_ours)],
            ["scipy `RotationSpline` (loop)", format_time(b_sc), format_time(per_track_sc),
             "1×"],
        ],
    ))
    print("\nratio: RotationSpline's time per track / C2Spline's (above 1: C2Spline faster)")
    print("\nCompile (first call of each jitted constructor, not in the timings): "
          + ", ".join(f"{c.__name__} {compile_s[c]:.1f} s" for c in CLASSES))
    return 0


if __name__ == "__main__":
    sys.exit(main())
