"""Angular speed and angular acceleration of every rotjax spline over the same keys.

Eight seeded keys at uneven times (steps of 40–120°), one track; each spline's ``|ω(t)|``
and ``|ω̇(t)|`` from its own ``angular_velocity`` / ``angular_acceleration`` (autodiff),
with the knots marked. The C¹ splines (Catmull–Rom, squad) show jumps in ``|ω̇|`` at the
knots; the C² ones do not; the cumulative B-spline approximates and is smoothest.

    python examples/splines.py                  # writes examples/splines.png
    python examples/splines.py --out other.png

Needs matplotlib (``pip install -e ".[plot]"``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import rotjax as rj  # noqa: E402
from rotjax import spline as sp  # noqa: E402

CLASSES = [
    sp.CatmullRom,
    sp.QuaternionBSpline,
    sp.Squad,
    sp.ExpMapSpline,
    sp.CumulativeBSpline,
    sp.C2Spline,
]


def keys_and_times(k: int = 8, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 2.0, k - 1))])
    axes = rng.normal(size=(k - 1, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    steps = np.deg2rad(rng.uniform(40, 120, (k - 1, 1))) * axes
    q = [np.array([1.0, 0.0, 0.0, 0.0])]
    for s in steps:
        q.append(np.asarray(rj.multiply(q[-1], rj.from_rotvec(s))))
    return times, np.stack(q)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(Path(__file__).with_suffix(".png")))
    args = parser.parse_args()

    with jax.enable_x64(True):
        times, keys = keys_and_times()
        ts = jnp.linspace(times[0], times[-1], 1201)
        fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 7), dpi=110, sharex=True)
        styles = ["-", "--", "-.", ":", "-", "--"]
        for i, cls in enumerate(CLASSES):
            s = cls(times, keys)
            speed = np.linalg.norm(np.asarray(s.angular_velocity(ts)), axis=-1)
            acc = np.linalg.norm(np.asarray(s.angular_acceleration(ts)), axis=-1)
            energy = float(rj.measure.torque_energy(s, times[0], times[-1], n=2000))
            label = f"{cls.__name__} (∫|ω̇|² = {energy:.3g})"
            top.plot(ts, speed, styles[i], lw=1.2, label=label)
            bottom.plot(ts, acc, styles[i], lw=1.2, label=cls.__name__)
            print(f"{cls.__name__:18s} max |ω| {speed.max():.3f}  max |ω̇| {acc.max():.3f}  "
                  f"∫|ω̇|² dt {energy:.4g}")
    for ax in (top, bottom):
        for t in times:
            ax.axvline(t, color="0.8", lw=0.6, zorder=0)
        ax.grid(alpha=0.3)
    top.set(ylabel="|ω| (rad/s)", title="Angular speed of each spline over the same 8 keys")
    bottom.set(xlabel="t (s)", ylabel="|ω̇| (rad/s²)", title="Angular acceleration")
    top.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
