"""Plots of the property audit (matplotlib, the ``plot`` extra), used by
``rotjax audit --plot`` and ``examples/property_audit.py``."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_audit(result, out_dir: str | Path, pair: str | None = None) -> list[Path]:
    """Write ``speed.png`` (angular speed over ``t`` for each method on one wide pair,
    default the 170° pair) and ``deviation.png`` (each method's geodesic deviation and
    speed variation over all pairs, log scale). Returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pair = pair or next(p for p in result.pairs if p.startswith("170"))
    k = result.pairs.index(pair)
    n_t = len(result.rows[0]["per_pair"]["speed_profile"][k])
    ts = np.linspace(0, 1, n_t)

    fig, ax = plt.subplots(figsize=(7.5, 4.2), dpi=120)
    styles = ["-", "--", "-.", ":"]
    for i, row in enumerate(result.rows):
        ax.plot(ts, row["per_pair"]["speed_profile"][k], styles[i % 4], label=row["method"])
    ax.set_xlabel("t")
    ax.set_ylabel("angular speed |ω| (rad per unit t)")
    ax.set_title(f"Angular speed, keys {pair}")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    speed_path = out / "speed.png"
    fig.savefig(speed_path)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), dpi=120, sharey=False)
    x = np.arange(len(result.pairs))
    floor = 1e-17
    for i, row in enumerate(result.rows):
        pp = row["per_pair"]
        axes[0].semilogy(x, np.maximum(pp["geodesic_max_angle"], floor), styles[i % 4] + "o",
                         ms=3, label=row["method"])
        axes[1].semilogy(x, np.maximum(pp["speed_max_over_min_minus_1"], floor),
                         styles[i % 4] + "o", ms=3, label=row["method"])
    tol = result.tolerances
    axes[0].axhline(tol["path"], color="k", lw=0.8)
    axes[1].axhline(tol["speed"], color="k", lw=0.8)
    axes[0].set_title("largest angle off the geodesic (rad)")
    axes[1].set_title("speed max/min − 1")
    for a in axes:
        a.set_xticks(x)
        a.set_xticklabels([p.split(" (")[0][:18] for p in result.pairs], rotation=70, fontsize=6)
        a.grid(alpha=0.3)
    axes[1].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    dev_path = out / "deviation.png"
    fig.savefig(dev_path)
    plt.close(fig)
    return [speed_path, dev_path]


def plot_crowd(result: dict, out_dir: str | Path) -> list[Path]:
    """Write ``crowd.png`` for ``rotjax bench --plot``: ms a frame against bones a frame
    (characters × bones), log-log, one line per path, with the 60 Hz frame budget and the
    memory-bandwidth bound of each size. Returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = result["rows"]
    fig, ax = plt.subplots(figsize=(7.5, 4.6), dpi=120)
    markers = "osD^v<>p"
    for i, path in enumerate(dict.fromkeys(r["path"] for r in rows)):
        mine = sorted((r["characters"] * r["bones"], r["ms_per_frame"]) for r in rows
                      if r["path"] == path)
        ax.plot(*zip(*mine, strict=True), marker=markers[i % len(markers)], label=path)
    bound = sorted({(r["characters"] * r["bones"], r["bound_ms"]) for r in rows})
    ax.plot(*zip(*bound, strict=True), "k:", label="bandwidth bound (measured copy rate)")
    ax.axhline(1000.0 / 60.0, color="r", ls="--", lw=1, label="60 Hz frame (16.7 ms)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("bones a frame (characters × bones)")
    ax.set_ylabel("ms a frame")
    ax.set_title(f"Crowd: sample, blend, forward kinematics ({result['backend']}, "
                 f"{max(r['devices'] for r in rows)} device(s))")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    path = out / "crowd.png"
    fig.savefig(path)
    plt.close(fig)
    return [path]
