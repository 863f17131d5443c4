"""The ``rotjax`` command line (console script and ``python -m rotjax``).

Until the property audit lands, the default job is ``rotjax demo``: a few conversions,
checked against each other, printed.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def _demo() -> int:
    import jax.numpy as jnp
    import numpy as np

    import rotjax as rj

    np.set_printoptions(precision=6, suppress=True)
    q = rj.from_axis_angle(jnp.asarray([0.0, 0.0, 1.0]), jnp.pi / 2)
    print("rotjax demo: a quarter turn about z, scalar first (w, x, y, z)")
    print("  q                  ", np.asarray(q))
    print("  rotate(q, x)       ", np.asarray(rj.rotate(q, jnp.asarray([1.0, 0.0, 0.0]))))
    print("  as_rotvec(q)       ", np.asarray(rj.as_rotvec(q)))
    print("  as_euler(q, 'ZYX') ", np.asarray(rj.as_euler(q, "ZYX")))
    print("  as_matrix(q)\n", np.asarray(rj.as_matrix(q)))
    p = rj.from_euler("xyz", jnp.asarray([0.3, -1.2, 2.5]))
    pq = rj.multiply(p, q)
    err = float(jnp.max(jnp.abs(rj.as_matrix(pq) - rj.as_matrix(p) @ rj.as_matrix(q))))
    print(f"  |R(p⊗q) − R(p)R(q)| = {err:.2e}")
    back = rj.from_matrix(rj.as_matrix(p))
    print(f"  distance(p, from_matrix(as_matrix(p))) = {float(rj.distance(p, back)):.2e} rad")
    print(f"  distance(p, q) = {float(rj.distance(p, q)):.6f} rad")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    from rotjax import __version__

    parser = argparse.ArgumentParser(
        prog="rotjax",
        description="3D rotations in JAX: exact, batched, differentiable everywhere.",
    )
    parser.add_argument("--version", action="version", version=f"rotjax {__version__}")
    sub = parser.add_subparsers(dest="command")
    sub.add_parser("demo", help="print a few conversions (the default)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    if args.command in (None, "demo"):
        return _demo()
    parser.error(f"unknown command {args.command!r}")  # pragma: no cover
    return 2
