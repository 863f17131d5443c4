"""Benchmark of the torque-minimal reference spline: solve times, and how far every fast
spline is from torque-minimal.

1. **Solve times** of ``torque_minimal_spline`` (float64) for K keys × m samples per
   segment × n tracks (defaults: K = 6, 20, 60; m = 16, 32, 64; n = 1, 8, 64; ``--keys``,
   ``--samples``, ``--tracks`` pick subsets), each configuration jit-compiled once (its
   compile time reported apart) and then timed (best of ``--repeats``, the call waited for
   with ``jax.block_until_ready``). Targets on this machine: one 6-key track at 32 samples
   under 2 s after compile, eight tracks under 10 s.
2. **Energy ratios**: on a seeded suite of random keys (8 tracks of 8 keys at uneven
   times, for small (≤ 30°), medium (30–90°) and wide (90–170°) steps), each fast spline's
   ``∫|ω̇|² dt`` over the torque-minimal curve's (both by the same Simpson quadrature,
   ``rotjax.measure.torque_energy``; the reference at 32 samples a segment): the median
   and worst ratio over the tracks. 1 means torque-minimal; the cumulative B-spline
   does not interpolate, so its ratio can fall below 1.

Run: ``python benchmarks/torque_minimal.py`` (all configurations: several minutes, most of
it compiling), or e.g. ``--keys 6 --samples 32 --tracks 1,8``.
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

try:
    from benchmarks._timing import format_time, machine_description, markdown_table
except ImportError:  # run as a script: benchmarks/ itself is on sys.path
    from _timing import format_time, machine_description, markdown_table  # type: ignore

import rotjax as rj
from rotjax import measure
from rotjax import spline as sp
from rotjax.torque_minimal import torque_minimal_spline

FAST = [sp.CatmullRom, sp.QuaternionBSpline, sp.Squad, sp.ExpMapSpline, sp.CumulativeBSpline,
        sp.C2Spline]
REGIMES = {"small (≤ 30°)": (5.0, 30.0), "medium (30–90°)": (30.0, 90.0),
           "wide (90–170°)": (90.0, 170.0)}


def make_keys(n: int, k: int, lo: float, hi: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, k - 1))])
    axes = rng.normal(size=(n, k - 1, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    steps = np.deg2rad(rng.uniform(lo, hi, (n, k - 1, 1))) * axes
    q0 = rng.normal(size=(n, 4))
    q = [q0 / np.linalg.norm(q0, axis=-1, keepdims=True)]
    for i in range(k - 1):
        q.append(np.asarray(rj.multiply(q[-1], rj.from_rotvec(steps[:, i]))))
    return times, np.stack(q, axis=1)


def parse(text: str) -> list[int]:
    return [int(float(x)) for x in text.split(",") if x]


def solve_times(keys_list, samples_list, tracks_list, repeats):
    rows = []
    for k in keys_list:
        for m in samples_list:
            for n in tracks_list:
                times, keys = make_keys(n, k, 20.0, 120.0, seed=k + m + n)
                keys = jnp.asarray(keys if n > 1 else keys[0])
                fn = jax.jit(lambda q, m=m, times=times: torque_minimal_spline(times, q, m))
                start = time.perf_counter()
                out = jax.block_until_ready(fn(keys))
                compile_s = time.perf_counter() - start
                best = np.inf
                for _ in range(repeats):
                    start = time.perf_counter()
                    out = jax.block_until_ready(fn(keys))
                    best = min(best, time.perf_counter() - start)
                unknowns = (k - 1) * (m - 1) * 3
                rows.append([str(k), str(m), str(n), f"{unknowns}", format_time(best),
                             f"{compile_s:.1f} s",
                             f"{int(np.sum(np.asarray(out.converged)))}/{n}",
                             str(int(np.max(np.asarray(out.num_steps))))])
                print(" | ".join(rows[-1]), flush=True)
    return rows


def energy_ratios(samples: int = 32, n: int = 8, k: int = 8):
    rows = []
    for label, (lo, hi) in REGIMES.items():
        times, keys = make_keys(n, k, lo, hi, seed=int(lo))
        ref = torque_minimal_spline(times, keys, samples)
        e_ref = np.asarray(measure.torque_energy(ref, times[0], times[-1], n=2048))
        row = [label, f"{int(np.sum(np.asarray(ref.converged)))}/{n}"]
        for cls in FAST:
            s = cls(times, keys)
            e = np.asarray(measure.torque_energy(s, times[0], times[-1], n=2048))
            r = e / e_ref
            row.append(f"{np.median(r):.3g} ({np.max(r):.3g})")
        rows.append(row)
        print(" | ".join(row), flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--keys", default="6,20,60")
    parser.add_argument("--samples", default="16,32,64")
    parser.add_argument("--tracks", default="1,8,64")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-solve-times", action="store_true")
    parser.add_argument("--no-energy", action="store_true")
    args = parser.parse_args(argv)
    jax.config.update("jax_enable_x64", True)  # this script's own process: float64

    print("# rotjax torque-minimal benchmark\n")
    for line in machine_description():
        print(f"- {line}")
    if not args.no_solve_times:
        print("\n## Solve times (float64, after compile)\n", flush=True)
        rows = solve_times(parse(args.keys), parse(args.samples), parse(args.tracks),
                           args.repeats)
        print()
        print(markdown_table(["K", "m", "tracks", "unknowns a track", "solve", "compile",
                              "converged", "LM steps ≤"], rows))
    if not args.no_energy:
        print("\n## Energy ratio to torque-minimal: median (worst) over 8 tracks of 8 keys\n",
              flush=True)
        rows = energy_ratios()
        print()
        print(markdown_table(["steps", "reference converged"] + [c.__name__ for c in FAST],
                             rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
