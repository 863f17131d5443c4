"""Fit every joint of a CMU motion-capture clip with one call, and compare the angular
speed of the raw samples with the fitted curve's.

All 31 joints' local rotations of ``cmu_131_01_walk.bvh`` (120 Hz, from
``$ROTJAX_MOCAP_DIR`` or ``../shared/data/mocap``) are fitted by
``rotjax.fit.fit_spline`` with a ``CumulativeBSpline`` (breakpoints every 0.1 s),
``loss="cauchy"``, ``σ = 0.01`` rad, in one vmapped call. The picture shows, for the
joints ``--joints`` (default ``RThumb``, whose track has the clip's one-frame 179° flip,
and ``LeftHip``): the angular speed of the raw samples by finite differences
(``|log(q_i* q_{i+1})| / Δt``: noisy, and a spike at the glitch) against the fitted
curve's ``|ω(t)|`` from autodiff (``spline.angular_velocity``), and the per-joint RMS
residual of the fit.

    python examples/fit_mocap.py            # writes examples/fit_mocap.png
    python examples/fit_mocap.py --out other.png

Needs matplotlib (``pip install -e ".[plot]"``) and the clips (it exits with a note when
they are absent).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import rotjax as rj  # noqa: E402
from rotjax import spline as sp  # noqa: E402
from rotjax._data import mocap_dir, read_bvh_rotations  # noqa: E402
from rotjax.fit import fit_spline  # noqa: E402

CLIP = "cmu_131_01_walk.bvh"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).with_suffix(".png"))
    parser.add_argument("--joints", nargs="+", default=["RThumb", "LeftHip"])
    parser.add_argument("--frames", type=int, default=None, help="first frames only")
    args = parser.parse_args(argv)
    path = mocap_dir() / CLIP
    if not path.is_file():
        print(f"fit_mocap: {path} not found; set ROTJAX_MOCAP_DIR")
        sys.exit(0)
    names, frame_time, rots = read_bvh_rotations(path)
    rots = np.moveaxis(rots, 1, 0).astype(np.float32)[:, : args.frames]  # (B, F, 4)
    ts = np.arange(rots.shape[1]) * frame_time
    breaks = np.append(np.arange(0, ts[-1], 0.1), ts[-1])
    knots = np.asarray(sp.CumulativeBSpline.times_for(breaks))
    res = fit_spline(sp.CumulativeBSpline, knots, ts, rots, sigma=0.01, loss="cauchy")
    print(f"{CLIP}: {rots.shape[0]} joints × {rots.shape[1]} frames, "
          f"{int(np.sum(res.converged))} converged, median RMS residual "
          f"{float(np.median(res.rms)):.4f} rad")

    fig, axes = plt.subplots(len(args.joints) + 1, 1, figsize=(9, 3 * (len(args.joints) + 1)))
    omega = np.asarray(res.spline.angular_velocity(ts))  # (B, F, 3)
    step = np.asarray(rj.angle(rj.multiply(rj.conjugate(rots[:, :-1]), rots[:, 1:])))
    for ax, name in zip(axes, args.joints, strict=False):
        j = names.index(name)
        ax.plot(ts[:-1] + frame_time / 2, step[j] / frame_time, lw=0.6, color="0.6",
                label="samples, finite differences")
        ax.plot(ts, np.linalg.norm(omega[j], axis=-1), lw=1.2, color="C0",
                label="fitted CumulativeBSpline, autodiff")
        ax.set_ylim(0, max(1.0, 1.5 * float(np.quantile(step[j] / frame_time, 0.99))))
        ax.set_ylabel("|ω| (rad/s)")
        ax.set_title(f"{name}: RMS residual {float(res.rms[j]):.4f} rad")
        ax.legend(loc="upper right", fontsize=8)
    axes[-2].set_xlabel("t (s)")
    ax = axes[-1]
    ax.bar(np.arange(len(names)), np.maximum(np.asarray(res.rms), 1e-5), color="C1")
    ax.set_xticks(np.arange(len(names)), names, rotation=90, fontsize=7)
    ax.set_ylabel("RMS residual (rad)")
    ax.set_yscale("log")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
