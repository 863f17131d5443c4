"""The property audit as a picture: angular speed over t for every interpolant on the
audit's widest ordinary pair (170° apart), and each method's speed variation and
geodesic deviation over all pairs.

    python examples/property_audit.py                  # writes examples/property_audit.png
    python examples/property_audit.py --out other.png

Needs matplotlib (``pip install -e ".[plot]"``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rotjax.audit import audit, format_markdown  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(Path(__file__).with_suffix(".png")))
    args = parser.parse_args()

    result = audit(progress=lambda msg: print(f"audit: {msg}", flush=True))
    print(format_markdown(result))

    k = next(i for i, p in enumerate(result.pairs) if p.startswith("170"))
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.4), dpi=110)
    styles = ["-", "--", "-.", ":"]
    for i, row in enumerate(result.rows):
        speed = np.asarray(row["per_pair"]["speed_profile"][k])
        ts = np.linspace(0, 1, len(speed))
        left.plot(ts, speed, styles[i % 4], label=row["method"])
    left.set(xlabel="t", ylabel="|ω| (rad per unit t)", title=f"Angular speed, {result.pairs[k]}")
    left.grid(alpha=0.3)
    left.legend(fontsize=7, ncol=2)

    names = [r["method"] for r in result.rows]
    floor = 1e-17
    speed_var = [max(r["speed_max_over_min_minus_1"], floor) for r in result.rows]
    off_path = [max(r["geodesic_max_angle"], floor) for r in result.rows]
    x = np.arange(len(names))
    right.bar(x - 0.2, speed_var, 0.4, label="speed max/min − 1")
    right.bar(x + 0.2, off_path, 0.4, label="largest angle off the geodesic (rad)")
    right.axhline(result.tolerances["speed"], color="k", lw=0.8, ls="--", label="tolerance 1e-6")
    right.set_yscale("log")
    right.set_xticks(x)
    right.set_xticklabels(names, rotation=35, ha="right", fontsize=8)
    right.set_title("Worst case over the audit's key pairs (float64)")
    right.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
