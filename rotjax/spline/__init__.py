"""Rotation splines: equinox Modules over one shared base (:mod:`rotjax.spline._base`).

Every spline is built as ``Cls(times (K,), keys (..., K, 4), **options)``, evaluates as
``spline(t)`` for a scalar or ``(T,)`` ``t`` (``(..., 4)`` or ``(..., T, 4)``), and has
``angular_velocity(t, frame)`` and ``angular_acceleration(t, frame)``.

=====================  ====================================================  ==========
class                  curve                                                  continuity
=====================  ====================================================  ==========
``CatmullRom``         Hermite on R⁴, non-uniform Catmull–Rom tangents         C¹
``QuaternionBSpline``  natural cubic spline on R⁴, normalized                  C²
``Squad``              Shoemake's squad, non-uniform inner points              C¹
``ExpMapSpline``       natural cubic spline of unwrapped rotation vectors      C²
``CumulativeBSpline``  Kim–Kim–Shin cumulative B-spline (approximating)        C²
``C2Spline``           ``q_i exp(r_i)``, rates by Newton; natural/clamped/     C²
                       periodic ends
=====================  ====================================================  ==========
"""

from rotjax.spline._base import AbstractSpline
from rotjax.spline.c2 import C2Spline
from rotjax.spline.catmull_rom import CatmullRom
from rotjax.spline.cumulative import CumulativeBSpline
from rotjax.spline.expmap import ExpMapSpline
from rotjax.spline.quaternion_bspline import QuaternionBSpline
from rotjax.spline.squad import Squad

__all__ = [
    "AbstractSpline",
    "CatmullRom",
    "QuaternionBSpline",
    "Squad",
    "ExpMapSpline",
    "CumulativeBSpline",
    "C2Spline",
]
