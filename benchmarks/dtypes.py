"""Accuracy per dtype: bfloat16, float16 and float32 against float64 on the same inputs.

For each function: the inputs (seeded; Haar-random rotations, standard normal rotation
vectors and 6D vectors, Euler angles in [−π, π], rotation matrices of random rotations,
pairs with ``t ~ U[0, 1]``, blends of 4 rotations with weights in [0.1, 1]) are rounded to
the dtype; the function runs in that dtype (16-bit floats compute in float32 and round the
result: ``rotjax._dtypes``); the reference is the float64 run on the *same* rounded
inputs, so each number is the function's own error. The error is the largest
``|out − ref| / max(1, |ref|)`` over the outputs' entries, in units of the dtype's
``ε`` (bfloat16 2⁻⁷, float16 2⁻¹⁰, float32 2⁻²³); for outputs that are rotations (the
blends, the means, Wahba) it is the geodesic distance in rad over ``ε``, since their sign
is a convention.

Run: ``python -m benchmarks.dtypes`` (``--n`` inputs per function; a few seconds).
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)  # this process only: the float64 references

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import rotjax as rj  # noqa: E402
from benchmarks._timing import markdown_table, print_header  # noqa: E402

DTYPES = (jnp.bfloat16, jnp.float16, jnp.float32)


def inputs(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)

    def quats(k):
        q = rng.normal(size=(k, 4))
        return q / np.linalg.norm(q, axis=-1, keepdims=True)

    return {
        "quat": quats(n), "quat2": quats(n), "rotvec": rng.normal(size=(n, 3)),
        "euler": rng.uniform(-np.pi, np.pi, (n, 3)), "6d": rng.normal(size=(n, 6)),
        "matrix": np.asarray(rj.as_matrix(jnp.asarray(quats(n)))), "t": rng.uniform(0, 1, n),
        "stack": quats(4 * n).reshape(n, 4, 4), "w": rng.uniform(0.1, 1, (n, 4)),
        "a": rng.normal(size=(n, 6, 3)), "b": rng.normal(size=(n, 6, 3)),
    }


CASES = [  # (name, inputs used, function, output is a rotation up to sign)
    ("multiply", ("quat", "quat2"), rj.multiply, False),
    ("rotate", ("quat", "rotvec"), rj.rotate, False),
    ("distance", ("quat", "quat2"), rj.distance, False),
    ("as_matrix", ("quat",), rj.as_matrix, False),
    ("from_matrix", ("matrix",), rj.from_matrix, True),
    ("as_rotvec", ("quat",), rj.as_rotvec, False),
    ("from_rotvec", ("rotvec",), rj.from_rotvec, False),
    ("as_euler xyz", ("quat",), lambda q: rj.as_euler(q, "xyz"), False),
    ("from_euler xyz", ("euler",), lambda e: rj.from_euler("xyz", e), False),
    ("from_6d", ("6d",), rj.from_6d, True),
    ("as_mrp", ("quat",), rj.as_mrp, False),
    ("slerp", ("quat", "quat2", "t"), rj.slerp, False),
    ("nlerp", ("quat", "quat2", "t"), rj.nlerp, False),
    ("log_lerp", ("quat", "quat2", "t"), rj.log_lerp, False),
    ("blend_nlerp", ("stack", "w"), rj.blend_nlerp, True),
    ("mean_chordal", ("stack", "w"), rj.mean_chordal, True),
    ("mean_karcher", ("stack", "w"), rj.mean_karcher, True),
    ("align_vectors", ("a", "b"), lambda a, b: rj.align_vectors(a, b)[0], True),
]


def error(name, used, fn, rotation, data, dtype) -> float:
    args = [jnp.asarray(data[k], dtype) for k in used]
    out = fn(*args)
    if out.dtype != dtype:
        raise AssertionError(f"{name} in {jnp.dtype(dtype).name} returned {out.dtype}")
    ref = fn(*(jnp.asarray(a, jnp.float64) for a in args))
    eps = float(jnp.finfo(dtype).eps)
    if rotation:
        return float(jnp.max(rj.distance(out.astype(jnp.float64), ref))) / eps
    out, ref = np.asarray(out, np.float64), np.asarray(ref)
    return float(np.max(np.abs(out - ref) / np.maximum(1.0, np.abs(ref)))) / eps


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print_header("rotjax accuracy per dtype", f"{args.n:,} inputs per function, seed {args.seed}")
    start = time.perf_counter()
    data = inputs(args.n, args.seed)
    rows = []
    for name, used, fn, rotation in CASES:
        cells = [f"{error(name, used, fn, rotation, data, d):.2f}" for d in DTYPES]
        rows.append([name + (" (rad)" if rotation else ""), *cells])
    heads = [f"{jnp.dtype(d).name} (ε = {float(jnp.finfo(d).eps):.3g})" for d in DTYPES]
    print("Largest error over ε of the dtype (see the docstring):\n")
    print(markdown_table(["function", *heads], rows))
    print(f"\n(total run time: {time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
