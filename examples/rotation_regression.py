r"""Which output representation should a network use to predict a rotation?

A small MLP (equinox) sees a point cloud after a random rotation and predicts that
rotation, once per output representation, each decoded to a quaternion by rotjax:

==============  ====  ==========================================================
representation  dims  decoder
==============  ====  ==========================================================
Euler angles    3     ``rotjax.from_euler("xyz", y)``
rotation vec.   3     ``rotjax.from_rotvec(y)``
quaternion      4     ``rotjax.normalize(y)``
6D              6     ``rotjax.from_6d(y)`` (Gram–Schmidt, Zhou et al. 2019)
9D              9     ``rotjax.from_9d(y)`` (SVD projection, Levinson et al. 2020)
10D             10    ``rotjax.from_10d(y)`` (smallest eigenvector, Peretroukhin et al. 2020)
==============  ====  ==========================================================

All are trained under ``jit`` with ``jax.grad`` of the same loss, the mean geodesic angle
``rotjax.geodesic_loss`` between the prediction and the truth, by the same hand-written
Adam (Kingma and Ba 2015, Algorithm 1), for the same steps, on the same batches (one
seed) from the same initial hidden layers. The rotations are Haar-random (``rotjax.random``)
and the cloud is one fixed set of points (seeded), so each input determines its rotation.

Printed and saved (``--out DIR``, default ``examples/``): the test errors in degrees on
rotations the networks never saw (mean, median, 99th percentile, max) as a markdown table
(``rotation_regression.md``) and the learning curves (``rotation_regression.png``, when
matplotlib is installed).

Then the same training step with ``jax.scipy.spatial.transform.Rotation`` in the loss
(rotation vectors out, ``(R_pred⁻¹ R).magnitude()``) from a zero-initialised last layer,
a common choice for residual or "start at the identity" heads: jax.scipy's derivative at
``from_rotvec(0)`` is NaN, so its first gradient, and with it every parameter after the
first update, is NaN; rotjax's gradient is finite and training proceeds.

Published findings to compare with: Zhou et al. (CVPR 2019, "On the continuity of rotation
representations in neural networks") find the continuous representations (6D and above)
beat quaternions and Euler angles; Levinson et al. (NeurIPS 2020, "An analysis of SVD for
deep rotation estimation") find 9D SVD at least as good as 6D. README's "In ML pipelines"
section reports this script's measured table beside them.

Run (from the repository root)::

    python examples/rotation_regression.py                 # 3000 steps each, ~1 minute
    python examples/rotation_regression.py --steps 200     # a quick look
"""

from __future__ import annotations

import argparse
import pathlib
import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import rotjax as rj

REPRESENTATIONS: dict[str, tuple[int, Callable]] = {
    "Euler angles (xyz)": (3, lambda y: rj.from_euler("xyz", y)),
    "rotation vector": (3, rj.from_rotvec),
    "quaternion": (4, rj.normalize),
    "6D (Gram–Schmidt)": (6, rj.from_6d),
    "9D (SVD)": (9, lambda y: rj.from_9d(y.reshape(y.shape[:-1] + (3, 3)))),
    "10D (eigenvector)": (10, rj.from_10d),
}
POINTS = 32  # points in the cloud
WIDTH = 128
DEPTH = 2


def make_cloud(seed: int) -> jax.Array:
    """The fixed point cloud ``(POINTS, 3)``: standard normal, seeded."""
    return jnp.asarray(np.random.default_rng(seed).normal(size=(POINTS, 3)), jnp.float32)


def make_batch(key: jax.Array, size: int, cloud: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Haar-random rotations ``q (size, 4)`` and the rotated clouds, flattened
    ``(size, 3·POINTS)``."""
    q = rj.random(key, (size,))
    x = rj.rotate(q[:, None, :], cloud[None])
    return x.reshape(size, -1), q


def make_model(dims: int, key: jax.Array, zero_head: bool = False) -> eqx.nn.MLP:
    """An MLP ``3·POINTS → WIDTH → WIDTH → dims`` (ReLU). The hidden layers come from
    ``key`` alone, so every representation starts from the same ones; ``zero_head``
    zeroes the last layer (its outputs start at 0)."""
    model = eqx.nn.MLP(3 * POINTS, dims, WIDTH, DEPTH, activation=jax.nn.relu, key=key)
    if zero_head:
        last = model.layers[-1]
        model = eqx.tree_at(lambda m: (m.layers[-1].weight, m.layers[-1].bias), model,
                            (jnp.zeros_like(last.weight), jnp.zeros_like(last.bias)))
    return model


def predict(model: eqx.nn.MLP, decode: Callable, x: jax.Array) -> jax.Array:
    return decode(jax.vmap(model)(x))


def adam_init(params):
    zeros = jax.tree.map(jnp.zeros_like, params)
    return (zeros, zeros, jnp.zeros((), jnp.int32))


def adam_update(grads, state, params, lr: float, b1: float = 0.9, b2: float = 0.999,
                eps: float = 1e-8):
    """Adam (Kingma and Ba 2015, Algorithm 1) on the array leaves."""
    m, v, k = state
    k = k + 1
    m = jax.tree.map(lambda a, g: b1 * a + (1 - b1) * g, m, grads)
    v = jax.tree.map(lambda a, g: b2 * a + (1 - b2) * g * g, v, grads)
    c1, c2 = 1 - b1 ** k.astype(jnp.float32), 1 - b2 ** k.astype(jnp.float32)
    params = jax.tree.map(lambda p, a, b: p - lr * (a / c1) / (jnp.sqrt(b / c2) + eps),
                          params, m, v)
    return params, (m, v, k)


def rotjax_loss(model, decode, x, q):
    """The mean geodesic angle (radians) between predictions and truths."""
    return jnp.mean(rj.geodesic_loss(predict(model, decode, x), q))


def jax_scipy_loss(model, decode, x, q):
    """The same loss through ``jax.scipy.spatial.transform.Rotation`` (rotation vectors
    out; ``decode`` unused)."""
    from jax.scipy.spatial.transform import Rotation

    del decode
    y = jax.vmap(model)(x)
    pred = Rotation.from_rotvec(y)
    truth = Rotation.from_quat(rj.as_xyzw(q))
    return jnp.mean((pred.inv() * truth).magnitude())


def make_step(loss: Callable, decode: Callable, lr: float, batch: int, cloud: jax.Array):
    """One jitted training step ``(params, static, opt, key) → (params, opt, loss,
    finite)``: the data for step ``k`` come from ``key``, so every representation sees
    the same batches."""

    @eqx.filter_jit
    def step(params, static, opt, key):
        x, q = make_batch(key, batch, cloud)

        def f(p):
            return loss(eqx.combine(p, static), decode, x, q)

        value, grads = jax.value_and_grad(f)(params)
        finite = jnp.all(jnp.asarray([jnp.all(jnp.isfinite(g))
                                      for g in jax.tree.leaves(grads)]))
        params, opt = adam_update(grads, opt, params, lr)
        return params, opt, value, finite

    return step


def train(name: str, steps: int, batch: int, lr: float, seed: int, loss: Callable = rotjax_loss,
          zero_head: bool = False, log_every: int = 50):
    """Train one representation; returns ``(model, curve (steps // log_every,) mean loss in
    degrees over each stretch, first step with a non-finite gradient or None, seconds)``."""
    dims, decode = REPRESENTATIONS[name]
    key = jax.random.key(seed)
    model = make_model(dims, jax.random.fold_in(key, 0), zero_head)
    params, static = eqx.partition(model, eqx.is_array)
    cloud = make_cloud(seed)
    step = make_step(loss, decode, lr, batch, cloud)
    opt = adam_init(params)
    data = jax.random.fold_in(key, 1)
    curve, acc, first_bad = [], [], None
    start = time.perf_counter()
    for k in range(steps):
        params, opt, value, finite = step(params, static, opt, jax.random.fold_in(data, k))
        acc.append(value)
        if (k + 1) % log_every == 0 or k + 1 == steps:
            vals = np.asarray(jnp.stack(acc))
            curve.append(float(np.degrees(np.mean(vals))))
            acc = []
        if first_bad is None and not bool(finite):
            first_bad = k
    seconds = time.perf_counter() - start
    return eqx.combine(params, static), np.asarray(curve), first_bad, seconds


def test_errors(model, name: str, seed: int, size: int = 4096) -> np.ndarray:
    """Angular errors in degrees on ``size`` rotations from a held-out key."""
    cloud = make_cloud(seed)
    x, q = make_batch(jax.random.fold_in(jax.random.key(seed), 2), size, cloud)
    pred = predict(model, REPRESENTATIONS[name][1], x)
    return np.degrees(np.asarray(rj.distance(pred, q)))


def table(results: dict[str, np.ndarray], seconds: dict[str, float]) -> str:
    lines = ["| output representation | mean (°) | median (°) | 99th pct (°) | max (°) | "
             "train time |", "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for name, err in results.items():
        lines.append(f"| {name} | {err.mean():.2f} | {np.median(err):.2f} | "
                     f"{np.percentile(err, 99):.2f} | {err.max():.1f} | {seconds[name]:.1f} s |")
    return "\n".join(lines)


def plot(curves: dict[str, np.ndarray], log_every: int, path: pathlib.Path) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, c in curves.items():
        ax.plot(np.arange(1, len(c) + 1) * log_every, c, label=name)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel(f"training loss (mean geodesic angle, °, per {log_every} steps)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def main(argv: list[str] | None = None) -> dict[str, np.ndarray]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--log-every", type=int, default=50)
    parser.add_argument("--test-size", type=int, default=4096)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path(__file__).parent)
    args = parser.parse_args(argv)
    log_every = max(1, min(args.log_every, args.steps))
    print(f"# rotation regression: {args.steps} steps of {args.batch}, Adam lr {args.lr}, "
          f"seed {args.seed}, a {POINTS}-point cloud, MLP {WIDTH}×{DEPTH}, float32, "
          f"JAX {jax.__version__} on {jax.default_backend()}\n")
    results, curves, seconds = {}, {}, {}
    for name in REPRESENTATIONS:
        model, curve, bad, secs = train(name, args.steps, args.batch, args.lr, args.seed,
                                        log_every=log_every)
        results[name] = test_errors(model, name, args.seed, args.test_size)
        curves[name], seconds[name] = curve, secs
        if bad is not None:
            print(f"  {name}: non-finite gradient at step {bad}")
    text = table(results, seconds)
    print(f"Test angular error on {args.test_size} unseen rotations (train time includes "
          f"compiling):\n\n{text}\n")
    # jax.scipy against rotjax from a zero-initialised head (rotation vectors out)
    nan_lines = []
    for label, loss in (("rotjax", rotjax_loss), ("jax.scipy.spatial.transform", jax_scipy_loss)):
        steps = min(args.steps, 20)
        model, curve, bad, _ = train("rotation vector", steps, args.batch, args.lr, args.seed,
                                     loss=loss, zero_head=True, log_every=steps)
        leaves = jax.tree.leaves(eqx.filter(model, eqx.is_array))
        params_ok = all(bool(jnp.all(jnp.isfinite(p))) for p in leaves)
        nan_lines.append(
            f"- {label}: first non-finite gradient at step "
            f"{'none' if bad is None else bad} of {steps}; parameters finite after training: "
            f"{'yes' if params_ok else 'no'}; loss over the run {curve[-1]:.1f}°")
    print("Zero-initialised last layer, rotation vectors out, the same steps with each "
          "library's loss:\n\n" + "\n".join(nan_lines) + "\n")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "rotation_regression.md").write_text(
        f"{text}\n\n" + "\n".join(nan_lines) + "\n")
    if plot(curves, log_every, args.out / "rotation_regression.png"):
        print(f"wrote {args.out / 'rotation_regression.png'}")
    print(f"wrote {args.out / 'rotation_regression.md'}")
    return results


if __name__ == "__main__":
    main()
