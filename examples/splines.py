"""Angular speed and angular acceleration of every rotjax spline over the same keys, beside
the torque-minimal reference.

Eight seeded keys at uneven times (steps of 40–120°, :mod:`rotjax._data`), one track; each
spline of ``rotjax.spline.SPLINES``: its ``|ω(t)|`` and ``|ω̇(t)|`` from its own
``angular_velocity`` / ``angular_acceleration`` (autodiff), its ``∫|ω̇|² dt`` and that
energy over the reference's (``rotjax.audit.energy_ratio``); the torque-minimal curve
through the same keys (``rotjax.spline.torque_minimal_spline(times, keys, 32)``) drawn in
black behind them; the knots marked. The C¹ splines (Catmull–Rom, squad) show jumps in
``|ω̇|`` at the knots; the C² ones do not; the cumulative B-spline approximates and is
smoothest (its energy can fall below the reference's, which interpolates).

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
from rotjax import _data  # noqa: E402
from rotjax import spline as sp  # noqa: E402
from rotjax.audit import energy_ratio  # noqa: E402

QUADRATURE = 2048  # Simpson intervals of ∫|ω̇|² dt
REFERENCE_SAMPLES = 32  # samples a segment of the torque-minimal reference


def keys_and_times(k: int = 8, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """``(times (K,), keys (K, 4))``: steps of 0.5–2 s and of 40–120° from the identity."""
    rng = np.random.default_rng(seed)
    times = _data.uneven_times(rng, k, 0.5, 2.0)
    return times, _data.random_walk(rng, (), k, 40.0, 120.0, start="identity")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(Path(__file__).with_suffix(".png")))
    args = parser.parse_args()

    with jax.enable_x64(True):
        times, keys = keys_and_times()
        t0, t1 = float(times[0]), float(times[-1])
        ts = jnp.linspace(t0, t1, 1201)
        fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 7.5), dpi=110, sharex=True)

        def speed_and_acceleration(s):
            speed = np.linalg.norm(np.asarray(s.angular_velocity(ts)), axis=-1)
            acc = np.linalg.norm(np.asarray(s.angular_acceleration(ts)), axis=-1)
            energy = float(rj.measure.torque_energy(s, t0, t1, n=QUADRATURE))
            return speed, acc, energy

        ref = sp.torque_minimal_spline(times, keys, REFERENCE_SAMPLES)
        speed, acc, energy = speed_and_acceleration(ref)
        name = "torque-minimal (reference)"
        ref_style = dict(color="black", lw=3.2, alpha=0.25, zorder=1)
        top.plot(ts, speed, label=f"{name} (∫|ω̇|² = {energy:.3g})", **ref_style)
        bottom.plot(ts, acc, label=name, **ref_style)
        print(f"{name:27s} max |ω| {speed.max():.3f}  max |ω̇| {acc.max():.3f}  "
              f"∫|ω̇|² dt {energy:.4g}  converged {bool(ref.converged)}")

        styles = ["-", "--", "-.", ":", "-", "--"]
        for i, cls in enumerate(sp.SPLINES):
            s = cls(times, keys)
            speed, acc, energy = speed_and_acceleration(s)
            ratio = float(energy_ratio(s, ref, t0, t1, n=QUADRATURE))
            style = dict(ls=styles[i % len(styles)], lw=1.2, zorder=2)
            if cls.continuity == 0:  # ω jumps at the knots: impulses, infinite energy
                text, line = "∫|ω̇|² = ∞: ω jumps at the knots", "∫|ω̇|² dt ∞ (ω jumps at the knots)"
            else:
                text = f"∫|ω̇|² = {energy:.3g}, {ratio:.2f}× reference"
                line = f"∫|ω̇|² dt {energy:.4g}  ({ratio:.3f}× the reference)"
            top.plot(ts, speed, label=f"{cls.__name__} ({text})", **style)
            bottom.plot(ts, acc, label=cls.__name__, **style)
            print(f"{cls.__name__:27s} max |ω| {speed.max():.3f}  max |ω̇| {acc.max():.3f}  "
                  + line)
    for ax in (top, bottom):
        for t in times:
            ax.axvline(t, color="0.8", lw=0.6, zorder=0)
        ax.grid(alpha=0.3)
    top.set(ylabel="|ω| (rad/s)",
            title="Angular speed of each spline over the same 8 keys, and the torque-minimal "
                  "reference")
    bottom.set(xlabel="t (s)", ylabel="|ω̇| (rad/s²)", title="Angular acceleration")
    top.legend(fontsize=7, ncol=2)
    bottom.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
