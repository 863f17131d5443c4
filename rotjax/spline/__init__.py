"""Rotation splines: equinox Modules over one shared base (:mod:`rotjax.spline._base`).

Every spline is built as ``Cls(times (K,), keys (..., K, 4), **options)``, evaluates as
``spline(t)`` for a scalar or ``(T,)`` ``t`` (``(..., 4)`` or ``(..., T, 4)``), and has
``angular_velocity(t, frame)`` and ``angular_acceleration(t, frame)``.

=====================  ====================================================  ==========
class                  curve                                                  continuity
=====================  ====================================================  ==========
``CatmullRom``         Hermite on R⁴, non-uniform Catmull–Rom tangents         C¹
``QuaternionCubic``    natural cubic spline on R⁴, normalized                  C²
``Squad``              Shoemake's squad, non-uniform inner points              C¹
``ExpMapSpline``       natural cubic spline of unwrapped rotation vectors      C²
``CumulativeBSpline``  Kim–Kim–Shin cumulative B-spline (approximating)        C²
``C2Spline``           ``q_i exp(r_i)``, rates by Newton; natural/clamped/     C²
                       periodic ends
``Slerp``              piecewise slerp between consecutive keys (scipy's       C⁰
                       ``Slerp``)
=====================  ====================================================  ==========

:data:`SPLINES` is the one tuple of these classes, in this order, that the audit, the
tests, the benchmarks and the examples iterate over: a new spline class is added there.
The torque-minimal reference (:func:`torque_minimal_spline`, an optimization rather than
a class built from keys alone) is not in it. ``QuaternionBSpline`` is the first
release's name of ``QuaternionCubic``, kept as an alias.
"""

from rotjax.spline._base import AbstractSpline
from rotjax.spline.c2 import C2Spline
from rotjax.spline.catmull_rom import CatmullRom
from rotjax.spline.cumulative import CumulativeBSpline
from rotjax.spline.expmap import ExpMapSpline
from rotjax.spline.quaternion_cubic import QuaternionBSpline, QuaternionCubic
from rotjax.spline.slerp import Slerp
from rotjax.spline.squad import Squad
from rotjax.spline.torque_minimal import TorqueMinimalSpline, torque_minimal_spline

SPLINES: tuple[type[AbstractSpline], ...] = (
    CatmullRom,
    QuaternionCubic,
    Squad,
    ExpMapSpline,
    CumulativeBSpline,
    C2Spline,
    Slerp,
)

__all__ = [
    "AbstractSpline",
    "SPLINES",
    "CatmullRom",
    "QuaternionCubic",
    "QuaternionBSpline",
    "Squad",
    "ExpMapSpline",
    "CumulativeBSpline",
    "C2Spline",
    "Slerp",
    "torque_minimal_spline",
    "TorqueMinimalSpline",
]
