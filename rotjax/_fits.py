"""Fitted polynomial coefficients used by :mod:`rotjax.interpolate`, and the code that
fits them (``python -m rotjax._fits`` prints them again; ``tests/test_interpolate.py``
checks that the stored values reproduce the stated errors).

1. ``ATAN_*`` and ``TAN_*``: near-minimax polynomials (a least-squares fit of the relative
   error on Chebyshev nodes, refined by Lawson's reweighting) for

   - ``atan(T)/T`` as a polynomial in ``u = T²`` on ``[0, tan²(π/8)]``,
   - ``tan(x)/x`` as a polynomial in ``v = x²`` on ``[0, (π/8)²]``,

   in increasing powers. The float32 sets have relative errors 1.8e-8 (atan, degree 4)
   and 1.8e-9 (tan, degree 4), below float32 rounding; the float64 sets 2e-14 or less.

2. ``ONLERP_A``, ``ONLERP_B``: the speed correction of ``onlerp``, in the form of
   Kapoulkine, "Approximating slerp" (2015): ``t' = t + t(t − ½)(t − 1)·K`` with
   ``K = A(d)(t − ½)² + B(d)``, ``d = |q0·q1|``, ``A`` cubic and ``B`` quadratic in ``d``
   (increasing powers). Refit here against the exact retiming (``nlerp_retime``), by
   Lawson-weighted least squares on the rotation-angle error, with keys up to 90° apart
   weighted 5×: the largest error is 5.1e-4 rad over the full range and 1.0e-4 rad for
   keys up to 90° apart (Kapoulkine's published constants: 7.8e-4 and 7.2e-5).
"""

from __future__ import annotations

ATAN_F32 = (
    0.9999999819941908,
    -0.3333279918878679,
    0.19974470188529103,
    -0.1385208666499197,
    0.07986731984898947,
)
TAN_F32 = (
    1.0000000017819242,
    0.33333275746335655,
    0.133362971481404,
    0.053438414419647036,
    0.025667487609920846,
)
ATAN_F64 = (
    0.9999999999999754,
    -0.333333333309037,
    0.19999999616580155,
    -0.14285690955720873,
    0.11110397039696952,
    -0.09078539592441612,
    0.07564711358920809,
    -0.0587809679031467,
    0.030714487761284937,
)
TAN_F64 = (
    0.9999999999999934,
    0.33333333333939125,
    0.13333333250225637,
    0.053968297043685415,
    0.021868397824367447,
    0.008878141733508399,
    0.00348045824693259,
    0.0018805416532428395,
)
ONLERP_A = (
    1.0516630018061066,
    -3.263273996621826,
    4.032808808536767,
    -1.9256933575083879,
)
ONLERP_B = (
    0.8511012557430226,
    -1.0850498553590735,
    0.2429566540899924,
)


def _lawson_fit(f, lo: float, hi: float, deg: int, n: int = 4000):
    """Near-minimax relative-error polynomial fit of ``f`` on ``[lo, hi]``."""
    import numpy as np

    k = np.arange(n)
    x = lo + (hi - lo) * (1 - np.cos(np.pi * (k + 0.5) / n)) / 2
    y = f(x)
    vander = np.vander(x, deg + 1, increasing=True)
    w = np.ones(n)
    for _ in range(60):
        c, *_ = np.linalg.lstsq(vander * (w / np.abs(y))[:, None], y * w / np.abs(y), rcond=None)
        err = (vander @ c - y) / y
        w = w * np.abs(err) ** 0.5 + 1e-300
        w /= w.max()
    return c


def atan_over_t(u):
    import numpy as np

    s = np.sqrt(np.where(u == 0, 1.0, u))
    return np.where(u == 0, 1.0, np.arctan(s) / s)


def tan_over_x(v):
    import numpy as np

    s = np.sqrt(np.where(v == 0, 1.0, v))
    return np.where(v == 0, 1.0, np.tan(s) / s)


def exact_retime(t, d):
    """The exact nlerp retiming in float64 numpy: ``½ + ½ tan((2t − 1)h)/tan(h)``, with
    ``h = acos(d)/2`` (``t`` itself where ``h = 0``)."""
    import numpy as np

    h = np.arccos(np.clip(d, -1.0, 1.0)) / 2
    safe = np.where(h == 0, 1.0, h)
    return np.where(h == 0, t, 0.5 + 0.5 * np.tan((2 * t - 1) * safe) / np.tan(safe))


def fit_onlerp(weight_90: float = 5.0, n: int = 401):
    """Fit ``ONLERP_A`` (cubic) and ``ONLERP_B`` (quadratic) in ``d``."""
    import numpy as np

    t = np.linspace(0, 1, n)[1:-1]
    d = np.linspace(0, 1, n)
    t, d = (a.ravel() for a in np.meshgrid(t, d, indexing="ij"))
    ts = exact_retime(t, d)
    phi = np.arccos(d)
    base = t * (t - 0.5) * (t - 1)
    cols = [(t - 0.5) ** 2 * d**k for k in range(4)] + [d**k for k in range(3)]
    x = np.stack(cols, -1) * base[:, None]
    y = ts - t
    # d(rotation angle)/dt' of nlerp, so the fit weighs errors as angles
    sens = 2 * np.sin(phi) / ((1 - ts) ** 2 + ts**2 + 2 * ts * (1 - ts) * np.cos(phi))
    wt = sens * np.where(d >= np.cos(np.pi / 4), weight_90, 1.0)
    w = np.ones_like(y)
    for _ in range(80):
        c, *_ = np.linalg.lstsq(x * (w * wt)[:, None], y * w * wt, rcond=None)
        e = np.abs((x @ c - y) * wt)
        w = w * np.sqrt(e / e.max() + 1e-12)
        w /= w.max()
    return tuple(c[:4]), tuple(c[4:])


def main() -> None:
    import numpy as np

    t2 = float(np.tan(np.pi / 8) ** 2)
    x2 = float((np.pi / 8) ** 2)
    for name, f, hi, deg in (
        ("ATAN_F32", atan_over_t, t2, 4),
        ("TAN_F32", tan_over_x, x2, 4),
        ("ATAN_F64", atan_over_t, t2, 8),
        ("TAN_F64", tan_over_x, x2, 7),
    ):
        print(f"{name} = {tuple(float(c) for c in _lawson_fit(f, 0.0, hi, deg))}")
    a, b = fit_onlerp()
    print(f"ONLERP_A = {tuple(float(c) for c in a)}")
    print(f"ONLERP_B = {tuple(float(c) for c in b)}")


if __name__ == "__main__":
    main()
