"""Gradient throughput in ML pipelines: rotjax beside jax.scipy and jaxlie, in one run.

Two tables, float32, every function ``jax.jit``-compiled ahead of the timing (its compile
time is a column: a cost paid once per shape):

1. **Geodesic loss and its gradient** over ``N`` pairs (default 10⁶): ``mean(θ(p, q))``
   and ``jax.grad`` of it with respect to ``p``, for ``rotjax.geodesic_loss``,
   ``jax.scipy.spatial.transform.Rotation`` (``(R_p⁻¹ R_q).magnitude()``), jaxlie
   (``‖(SO3(p)⁻¹ SO3(q)).log()‖``, when installed: ``pip install jaxlie``) and a
   hand-written jnp loss (``2·atan2(|v|, |w|)`` of ``p* ⊗ q``, no guards: the floor a
   library can reach); the NaN count of each gradient on these random pairs, and on the
   pairs ``p = q`` (the loss's minimum, where a trained network ends up). jaxlie has no
   geodesic distance, so its loss is the norm of its ``log``, as a user would write it:
   at ``p = q`` that log is exactly 0 and the gradient of ``jnp.linalg.norm`` there is
   NaN (jaxlie's ``log`` itself has a finite derivative there).
2. **Decoders forward and backward** over ``N`` network outputs (default 2¹⁸): the
   value and ``jax.value_and_grad`` of ``mean(θ(decode(x), q))`` for ``rotjax.from_6d``,
   ``from_9d`` and ``from_10d``, beside the same decoders written with jnp and the
   peers' conversion to a quaternion: 6D by Gram–Schmidt, then jax.scipy's or jaxlie's
   ``from_matrix``; 9D by ``jnp.linalg.svd`` (its own derivative) with the determinant
   fixed; 10D by ``jnp.linalg.eigh`` (its own derivative), the smallest eigenvector. The
   NaN column counts non-finite gradient entries; ``x`` is standard normal, so no input
   is degenerate (the degenerate points: ``python -m benchmarks.nan_gradients`` and the
   tests).

Throughput is pairs (or outputs) per second of one call; ratios are against rotjax in the
same run. Run: from the repository root::

    python -m benchmarks.gradients            # 10^6 pairs and 2^18 outputs, ~2 minutes
    python -m benchmarks.gradients --quick    # 2^16 and 2^14, < 1 minute
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.spatial.transform import Rotation as R

import rotjax as rj
from benchmarks._timing import format_ratio, markdown_table, print_header, time_calls

try:
    import jaxlie
except ImportError:  # an optional peer
    jaxlie = None


# ------------------------------------------------------------------------- the losses


def _rotjax_loss(p, q):
    return jnp.mean(rj.geodesic_loss(p, q))


def _jax_scipy_loss(p, q):
    return jnp.mean((R.from_quat(rj.as_xyzw(p)).inv() * R.from_quat(rj.as_xyzw(q))).magnitude())


def _jaxlie_loss(p, q):
    log = (jaxlie.SO3(p).inverse() @ jaxlie.SO3(q)).log()
    return jnp.mean(jnp.linalg.norm(log, axis=-1))


def _naive_loss(p, q):
    pw, pv = p[..., :1], -p[..., 1:]
    qw, qv = q[..., :1], q[..., 1:]
    w = pw[..., 0] * qw[..., 0] - jnp.sum(pv * qv, axis=-1)
    v = pw * qv + qw * pv + jnp.cross(pv, qv)
    return jnp.mean(2.0 * jnp.arctan2(jnp.linalg.norm(v, axis=-1), jnp.abs(w)))


def losses() -> list[tuple[str, Callable]]:
    out = [("rotjax.geodesic_loss", _rotjax_loss),
           ("jax.scipy Rotation: (R_p⁻¹ R_q).magnitude()", _jax_scipy_loss)]
    if jaxlie is not None:
        out.append(("jaxlie: ‖(SO3(p)⁻¹ SO3(q)).log()‖", _jaxlie_loss))
    out.append(("hand-written jnp, no guards", _naive_loss))
    return out


# ----------------------------------------------------------------------- the decoders


def _gram_schmidt(x):
    a1, a2 = x[..., :3], x[..., 3:]
    b1 = a1 / jnp.linalg.norm(a1, axis=-1, keepdims=True)
    b2 = a2 - jnp.sum(b1 * a2, axis=-1, keepdims=True) * b1
    b2 = b2 / jnp.linalg.norm(b2, axis=-1, keepdims=True)
    return jnp.stack([b1, b2, jnp.cross(b1, b2)], axis=-1)


def _svd_projection(x):
    m = x.reshape(x.shape[:-1] + (3, 3))
    u, _, vt = jnp.linalg.svd(m)
    d = jnp.linalg.det(u @ vt)
    u = u.at[..., :, 2].multiply(d[..., None])
    return u @ vt


def _eigh_quaternion(x):
    i, j = np.triu_indices(4)
    a = jnp.zeros(x.shape[:-1] + (4, 4), x.dtype).at[..., i, j].set(x)
    a = a + jnp.swapaxes(a, -1, -2) - a * jnp.eye(4, dtype=x.dtype)
    return jnp.linalg.eigh(a)[1][..., 0]


def _scipy_quat(m):
    return rj.from_xyzw(R.from_matrix(m).as_quat())


def _jaxlie_quat(m):
    return jaxlie.SO3.from_matrix(m).wxyz


def decoders() -> list[tuple[str, int, Callable]]:
    """``(name, input dimension, decoder)``: rotjax's, then the hand-written projection
    decoded by jax.scipy (and by jaxlie when installed), for 6D and 9D; 10D has no matrix
    step."""
    out = []
    for dim, ours, how, project in (
        (6, rj.from_6d, "jnp Gram–Schmidt", _gram_schmidt),
        (9, lambda x: rj.from_9d(x.reshape(x.shape[:-1] + (3, 3))), "jnp.linalg.svd",
         _svd_projection),
    ):
        out.append((f"rotjax.from_{dim}d", dim, ours))
        out.append((f"{dim}D: {how} → jax.scipy from_matrix", dim,
                    lambda x, p=project: _scipy_quat(p(x))))
        if jaxlie is not None:
            out.append((f"{dim}D: {how} → jaxlie from_matrix", dim,
                        lambda x, p=project: _jaxlie_quat(p(x))))
    out += [
        ("rotjax.from_10d", 10, rj.from_10d),
        ("10D: jnp.linalg.eigh, smallest eigenvector", 10, _eigh_quaternion),
    ]
    return out


# ------------------------------------------------------------------------ measurement


def _compiled(fn: Callable, *args) -> tuple[Callable, float]:
    start = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    return compiled, time.perf_counter() - start


def _nans(tree) -> int:
    return int(sum(np.sum(~np.isfinite(np.asarray(g))) for g in jax.tree.leaves(tree)))


def loss_table(n: int, repeats: int) -> str:
    key = jax.random.key(0)
    p, q = rj.random(jax.random.fold_in(key, 0), (n,)), rj.random(jax.random.fold_in(key, 1), (n,))
    rows, calls, compile_s, nans = [], [], [], []
    for _, fn in losses():
        grad = jax.grad(fn)
        f, cf = _compiled(fn, p, q)
        g, cg = _compiled(grad, p, q)
        calls += [(f, (p, q)), (g, (p, q))]
        compile_s.append((cf, cg))
        nans.append((_nans(g(p, q)), _nans(g(q, q))))
    secs = time_calls(calls, repeats=repeats)
    base_f, base_g = secs[0], secs[1]
    for i, (name, _) in enumerate(losses()):
        sf, sg = secs[2 * i], secs[2 * i + 1]
        rows.append([name, f"{n / sf / 1e6:.1f} M/s", f"{n / sg / 1e6:.1f} M/s",
                     format_ratio(sg / base_g), f"{compile_s[i][0]:.2f} s",
                     f"{compile_s[i][1]:.2f} s", f"{nans[i][0]:,}", f"{nans[i][1]:,}"])
    del base_f
    return markdown_table(
        ["geodesic loss", "loss, pairs/s", "grad, pairs/s", "grad time / rotjax's",
         "compile loss", "compile grad", "NaN in grad (random pairs)", "NaN in grad (p = q)"],
        rows)


def decoder_table(n: int, repeats: int) -> str:
    key = jax.random.key(2)
    q = rj.random(jax.random.fold_in(key, 0), (n,))
    rows, calls, meta = [], [], []
    by_dims: dict[int, float] = {}
    for name, dims, decode in decoders():
        x = jax.random.normal(jax.random.fold_in(key, dims), (n, dims))

        def loss(x, decode=decode):
            return jnp.mean(rj.geodesic_loss(decode(x), q))

        f, cf = _compiled(loss, x)
        g, cg = _compiled(jax.value_and_grad(loss), x)
        calls += [(f, (x,)), (g, (x,))]
        meta.append((name, dims, cf, cg, _nans(g(x)[1])))
    secs = time_calls(calls, repeats=repeats)
    for i, (name, dims, cf, cg, nan) in enumerate(meta):
        sf, sg = secs[2 * i], secs[2 * i + 1]
        by_dims.setdefault(dims, sg)  # the first of each width is rotjax's
        rows.append([name, f"{n / sf / 1e6:.2f} M/s", f"{n / sg / 1e6:.2f} M/s",
                     format_ratio(sg / by_dims[dims]), f"{cf:.2f} s", f"{cg:.2f} s", f"{nan:,}"])
    return markdown_table(
        ["decoder → mean geodesic loss", "forward, outputs/s", "value and grad, outputs/s",
         "grad time / rotjax's", "compile forward", "compile grad", "non-finite in grad"],
        rows)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, default=10**6)
    parser.add_argument("--outputs", type=int, default=1 << 18)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="2^16 pairs, 2^14 outputs, 3 repeats")
    args = parser.parse_args(argv)
    if args.quick:
        args.pairs, args.outputs, args.repeats = 1 << 16, 1 << 14, 3
    peers = "jaxlie " + ("installed" if jaxlie else "not installed (pip install jaxlie)")
    print_header("rotjax gradient benchmark: geodesic losses and rotation decoders",
                 f"float32; {args.pairs:,} pairs, {args.outputs:,} decoder outputs; best of "
                 f"{args.repeats} interleaved samples; {peers}")
    start = time.perf_counter()
    print(f"## Geodesic loss over {args.pairs:,} pairs\n")
    print(loss_table(args.pairs, args.repeats))
    print(f"\n## Decoders forward and backward over {args.outputs:,} outputs\n")
    print(decoder_table(args.outputs, args.repeats))
    print(f"\n(total run time: {time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
