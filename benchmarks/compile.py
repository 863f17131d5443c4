"""Compile times of rotjax's public entry points: the cost a user pays on every new shape.

For each entry point (float32 unless noted; the element-wise ones on 2²⁰ rotations), the
time to trace and lower (Python) and to compile (XLA) a ``jax.jit`` of it, and of a call
after compile, measured with
``jax.jit(f).lower(*args)`` and ``.compile()``; for the entry points that are called
eagerly and jit their own pieces (the spline constructors, the torque-minimal solve), the
first call minus a second call of the same shape (the compile, as a user meets it), and
the second call. Alexa's operators (:mod:`rotjax.affine`) on the seed's crowd, 1 500 affine
4×4 transforms, eagerly and under ``jax.jit`` (where the program keeps both the block form
and the dense one). Then the gradient of a geodesic loss through ``from_6d`` beside a hand-written
Gram–Schmidt loss, and (``--audit``) the main job, ``rotjax audit``, in a fresh
process. Targets (the house-and-debts issue): ``C2Spline`` ≤ 2 s, a torque-minimal solve
≤ 5 s per shape, the ``from_6d`` loss no slower than the hand-written one, the audit
≤ 30 s.

``--xla`` runs all of it three times, each in a fresh process: with XLA:CPU's default
(MLIR) fusion emitters, with its classic ones (:func:`rotjax.fast_cpu_compile`), and with
those and LLVM at -O0 (``fast_cpu_compile(optimize_kernels=False)``, which ``rotjax
audit`` and the test suite use), and prints compile and call times side by side.

Run: ``python -m benchmarks.compile`` (about two minutes), ``--audit`` to add the main
job, ``--xla`` for the comparison (three times as long), ``--only GROUP ...`` for some of
the groups (``core``, ``splines``, ``fit``, ``torque``, ``affine``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

import rotjax as rj
from benchmarks._timing import first_call, machine_description, markdown_table, time_call
from rotjax import _data, measure
from rotjax import spline as sp
from rotjax._compile import _FLAG_NAME, FAST_CPU_COMPILE_FLAG, UNOPTIMIZED_FLAG, _jaxlib_knows
from rotjax.fit import fit_spline

N = 1 << 20  # batch of rotations (compile time hardly depends on it; call times do)
K = 20  # keys a spline track
TRACKS = 16
CROWD = 1500  # affine transforms: the seed's 50 characters × 30 bones
GROUPS = ("core", "splines", "fit", "torque", "affine")


def _jit_times(fn: Callable, *args) -> tuple[float, float, float]:
    """``(trace + lower, XLA compile, a call)`` in seconds of ``jax.jit(fn)``, the call by
    :func:`benchmarks._timing.time_call` (best of 3)."""
    start = time.perf_counter()
    lowered = jax.jit(fn).lower(*args)
    mid = time.perf_counter()
    compiled = lowered.compile()
    end = time.perf_counter()
    return mid - start, end - mid, time_call(compiled, *args, repeats=3, max_time=1.0)


def gram_schmidt_loss(x, q):
    """The loss a user writes by hand: Gram–Schmidt to a matrix, then the angle from the
    trace (``arccos((tr(Rᵀ R_q) − 1)/2)``, clipped)."""
    a1, a2 = x[..., :3], x[..., 3:]
    b1 = a1 / jnp.linalg.norm(a1, axis=-1, keepdims=True)
    b2 = a2 - jnp.sum(b1 * a2, -1, keepdims=True) * b1
    b2 = b2 / jnp.linalg.norm(b2, axis=-1, keepdims=True)
    r = jnp.stack([b1, b2, jnp.cross(b1, b2)], -1)
    c = (jnp.einsum("...ij,...ij->...", r, rj.as_matrix(q)) - 1) / 2
    return jnp.mean(jnp.arccos(jnp.clip(c, -1 + 1e-7, 1 - 1e-7)))


def rotjax_loss(x, q):
    return jnp.mean(rj.distance(rj.from_6d(x), q))


def affine_transforms(n: int) -> jax.Array:
    """``n`` affine 4×4 transforms (float32) with a real logarithm: those of
    :func:`benchmarks.affine.timing_transforms` (rotation times stretch, translation)."""
    from benchmarks.affine import timing_transforms

    return jnp.asarray(timing_transforms(np.random.default_rng(0), n), jnp.float32)


def measure_all(audit: bool, groups: tuple[str, ...] = GROUPS) -> list[dict]:
    """One row a public entry point: ``name``, ``lower`` (trace + lower, s; ``None`` for
    the eager ones), ``compile`` (s) and ``run`` (a call after compile, s); only the
    ``groups`` of :data:`GROUPS` asked for."""
    key = jax.random.key(0)
    q = rj.random(key, (N,))
    p = rj.random(jax.random.key(1), (N,))
    v = jax.random.normal(key, (N, 3))
    m = rj.as_matrix(q)
    x6 = jax.random.normal(key, (N, 6))
    m9 = jax.random.normal(key, (N, 3, 3))
    x10 = jax.random.normal(key, (N, 10))
    va = jax.random.normal(key, (N // 8, 8, 3))
    vb = jax.random.normal(jax.random.key(2), (N // 8, 8, 3))
    t = jnp.linspace(0.0, 1.0, N)
    qs = rj.random(key, (N, 5))
    w = jnp.ones((N, 5))

    rows = []

    def row(name, lower, comp, run):
        rows.append({"name": name, "lower": lower, "compile": comp, "run": run})
        print(f"{name}: {comp + (lower or 0.0):.2f} s (then {run * 1e3:.2f} ms)",
              file=sys.stderr, flush=True)

    jitted = [
        ("multiply", rj.multiply, (p, q)),
        ("rotate", rj.rotate, (q, v)),
        ("as_matrix", rj.as_matrix, (q,)),
        ("from_matrix", rj.from_matrix, (m,)),
        ("as_rotvec", rj.as_rotvec, (q,)),
        ("from_rotvec", rj.from_rotvec, (v,)),
        ("as_euler ZYX", lambda a: rj.as_euler(a, "ZYX"), (q,)),
        ("from_6d", rj.from_6d, (x6,)),
        ("slerp", rj.slerp, (p, q, t)),
        ("nlerp", rj.nlerp, (p, q, t)),
        ("log_lerp", rj.log_lerp, (p, q, t)),
        ("blend_nlerp (N=5)", rj.blend_nlerp, (qs, w)),
        ("mean_karcher (N=5)", rj.mean_karcher, (qs, w)),
        ("from_9d", rj.from_9d, (m9,)),
        ("from_10d", rj.from_10d, (x10,)),
        ("align_vectors (N=8)", rj.align_vectors, (va, vb)),
        ("grad of mean(distance(from_6d(x), q))", jax.grad(rotjax_loss), (x6, q)),
        ("grad of a hand-written Gram–Schmidt loss", jax.grad(gram_schmidt_loss), (x6, q)),
        ("measure.angular_velocity of slerp (1024 pairs × 16 t)",
         jax.vmap(lambda s, a, b: measure.angular_velocity(lambda u: rj.slerp(a, b, u), s),
                  in_axes=(0, None, None)),
         (t[:16], p[:1024], q[:1024])),
    ]
    if "core" in groups:
        for name, fn, a in jitted:
            row(name, *_jit_times(fn, *a))

    rng = np.random.default_rng(0)
    times = _data.uneven_times(rng, K)
    keys = jnp.asarray(_data.random_walk(rng, (TRACKS,), K, 10.0, 90.0), jnp.float32)
    if "splines" in groups:
        for cls in sp.SPLINES:
            comp, run, _ = first_call(lambda c=cls: c(times, keys))
            row(f"{cls.__name__}(times, keys), eager", None, comp, run)
    s = sp.CatmullRom(times, keys)
    ts = jnp.linspace(float(times[0]), float(times[-1]), 1000)
    if "splines" in groups:
        row("spline evaluation (CatmullRom, 1000 t)",
            *_jit_times(lambda spl, u: spl(u), s, ts))
    samples = s(ts)
    if "fit" in groups:
        for cls in (sp.CatmullRom, sp.ExpMapSpline):
            comp, run, _ = first_call(lambda c=cls: fit_spline(c, times, ts, samples, sigma=0.01))
            row(f"fit_spline({cls.__name__}, {TRACKS} tracks × 1000 samples), eager", None,
                comp, run)
    if "torque" in groups:
        with jax.enable_x64(True):
            k60 = _data.random_walk(np.random.default_rng(1), (8,), 60, 20.0, 120.0)
            t60 = _data.uneven_times(np.random.default_rng(1), 60)
            comp, run, _ = first_call(lambda: sp.torque_minimal_spline(t60, k60, 32))
            row("torque_minimal_spline 8 × 60 keys × 32 samples (float64), eager", None, comp,
                run)
    if "affine" in groups:
        from rotjax import affine

        crowd = affine_transforms(CROWD)
        comp, run, logs = first_call(affine.logm, crowd)
        row(f"affine.logm, {CROWD} 4×4 transforms, eager", None, comp, run)
        for name, fn, a in [("expm", affine.expm, (logs,)),
                            ("lerp", affine.lerp, (crowd, crowd[::-1], 0.3))]:
            comp, run, _ = first_call(fn, *a)
            row(f"affine.{name}, {CROWD} 4×4 transforms, eager", None, comp, run)
        row(f"affine.logm, {CROWD} 4×4 transforms, jax.jit", *_jit_times(affine.logm, crowd))
    if audit:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "rotjax", "audit"], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        row("`rotjax audit` (fresh process, spline section included)", None,
            time.perf_counter() - start, 0.0)
    return rows


def _seconds(x: float | None) -> str:
    return "" if x is None else f"{x:.2f} s"


def _run_time(x: float) -> str:
    return "" if x == 0.0 else (f"{x * 1e3:.2f} ms" if x < 1 else f"{x:.2f} s")


#: The settings compared by ``--xla``: XLA_FLAGS for each (any of the user's own settings
#: of these two flags replaced).
SETTINGS = {
    "default": ["--xla_cpu_use_fusion_emitters=true"],
    "classic": [FAST_CPU_COMPILE_FLAG],
    "classic, -O0": [FAST_CPU_COMPILE_FLAG, UNOPTIMIZED_FLAG],
}


def _settings_env(flags: list[str]) -> dict[str, str]:
    env = dict(os.environ)
    names = [f[2:].split("=")[0] for f in (FAST_CPU_COMPILE_FLAG, UNOPTIMIZED_FLAG)]
    kept = [f for f in env.get("XLA_FLAGS", "").split() if not any(n in f for n in names)]
    env["XLA_FLAGS"] = " ".join(kept + flags)
    env["ROTJAX_XLA_DEFAULTS"] = "1"  # the audit's subprocess keeps exactly these flags
    return env


def compare_settings(audit: bool, groups: tuple[str, ...] = GROUPS) -> int:
    """The whole measurement once a setting of :data:`SETTINGS`, each in a fresh process:
    XLA:CPU's default (MLIR) fusion emitters, its classic ones
    (:func:`rotjax.fast_cpu_compile`), and those with LLVM at -O0
    (``fast_cpu_compile(optimize_kernels=False)``), side by side."""
    if not _jaxlib_knows(_FLAG_NAME):
        print(f"this jaxlib has no XLA flag {_FLAG_NAME}: nothing to compare", file=sys.stderr)
        return 2
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, flags in enumerate(SETTINGS.values()):
            path = os.path.join(tmp, f"{i}.json")
            cmd = [sys.executable, "-m", "benchmarks.compile", "--rows-json", path,
                   "--only", *groups]
            subprocess.run(cmd + (["--audit"] if audit else []), check=True,
                           env=_settings_env(flags), stdout=subprocess.DEVNULL)
            with open(path) as f:
                results.append(json.load(f))
    names = list(SETTINGS)
    table = []
    totals = [0.0] * len(names)
    for rows in zip(*results, strict=True):
        comp = [r["compile"] + (r["lower"] or 0.0) for r in rows]
        totals = [a + b for a, b in zip(totals, comp, strict=True)]
        base = rows[0]["run"]
        table.append([rows[0]["name"]]
                     + [f"{c:.2f} s ({c / comp[0]:.2f})" for c in comp]
                     + [_run_time(r["run"]) + (f" ({r['run'] / base:.2f})" if base else "")
                        for r in rows])
    table.append(["all of the above"]
                 + [f"{c:.2f} s ({c / totals[0]:.2f})" for c in totals] + [""] * len(names))
    print("Settings: " + "; ".join(f"{n}: {' '.join(f)}" for n, f in SETTINGS.items())
          + ". In parentheses: the ratio to the default.\n")
    print(markdown_table(["entry point"] + [f"compile, {n}" for n in names]
                         + [f"call, {n}" for n in names], table))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--audit", action="store_true", help="also time `rotjax audit`")
    parser.add_argument("--xla", action="store_true",
                        help="run it all once a setting of XLA:CPU (default emitters, "
                        "classic emitters, classic at -O0; rotjax.fast_cpu_compile), each "
                        "in a fresh process, and print them side by side")
    parser.add_argument("--only", nargs="+", choices=GROUPS, default=list(GROUPS),
                        metavar="GROUP", help=f"only these groups, of {', '.join(GROUPS)}")
    parser.add_argument("--rows-json", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    print("# rotjax compile times\n")
    for line in machine_description():
        print(f"- {line}")
    print(f"- shapes: {N} rotations; splines {TRACKS} tracks × {K} keys; float32")
    print(f"- XLA_FLAGS: {os.environ.get('XLA_FLAGS', '') or '(none)'}\n")
    if args.xla:
        return compare_settings(args.audit, tuple(args.only))
    rows = measure_all(args.audit, tuple(args.only))
    if args.rows_json:
        with open(args.rows_json, "w") as f:
            json.dump(rows, f)
        return 0
    print(markdown_table(
        ["entry point", "trace + lower", "compile", "total", "call after compile"],
        [[r["name"], _seconds(r["lower"]), _seconds(r["compile"]),
          _seconds(r["compile"] + (r["lower"] or 0.0)), _run_time(r["run"])] for r in rows]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
