"""The table of public functions for the derivative and fuzz tests: each takes one flat
float array (the input kind says what it holds) and returns an array."""

from __future__ import annotations

from collections.abc import Callable

import jax.numpy as jnp
import numpy as np
from _cases import quat_from_axis_angle, unit

import rotjax as rj

_P = jnp.asarray(unit(np.array([0.3, -0.5, 0.7, 0.4])))
_V = jnp.asarray([0.3, -1.2, 0.8])
# Davenport axes: the second (y) orthogonal to the others, 2.2 rad between those two
_DAVENPORT = np.array([[np.sin(0.6), 0.0, np.cos(0.6)], [0.0, 1.0, 0.0],
                       [np.sin(2.8), 0.0, np.cos(2.8)]])


def _const(x, a):
    return jnp.asarray(a, x.dtype)


def _axis_angle(q):
    axis, ang = rj.as_axis_angle(q)
    return jnp.concatenate([axis, ang[..., None]], -1)


FUNCTIONS: dict[str, tuple[str, Callable]] = {
    # quaternion inputs
    "multiply": ("quat", lambda q: rj.multiply(q, _const(q, _P))),
    "multiply_left": ("quat", lambda q: rj.multiply(_const(q, _P), q)),
    "conjugate": ("quat", rj.conjugate),
    "inverse": ("quat", rj.inverse),
    "normalize": ("quat", rj.normalize),
    "canonicalize": ("quat", rj.canonicalize),
    "rotate": ("quat", lambda q: rj.rotate(q, _const(q, _V))),
    "dot": ("quat", lambda q: rj.dot(q, _const(q, _P))),
    "angle": ("quat", rj.angle),
    "distance_identity": ("quat", lambda q: rj.distance(rj.identity((), q.dtype), q)),
    "distance": ("quat", lambda q: rj.distance(q, _const(q, _P))),
    "power": ("quat", lambda q: rj.power(q, 0.3)),
    "mrp_lerp": ("quat", lambda q: rj.mrp_lerp(q, _const(q, _P), 0.3)),
    "chordal_loss": ("quat", lambda q: rj.chordal_loss(q, _const(q, _P))),
    "geodesic_loss": ("quat", lambda q: rj.geodesic_loss(q, _const(q, _P))),
    "as_matrix": ("quat", rj.as_matrix),
    "as_rotvec": ("quat", rj.as_rotvec),
    "as_axis_angle": ("quat", _axis_angle),
    "as_euler_xyz": ("quat", lambda q: rj.as_euler(q, "xyz")),
    "as_euler_ZXZ": ("quat", lambda q: rj.as_euler(q, "ZXZ")),
    "as_6d": ("quat", rj.as_6d),
    "as_mrp": ("quat", rj.as_mrp),
    "as_davenport": ("quat", lambda q: rj.as_davenport(q, _DAVENPORT, "extrinsic")),
    "as_xyzw": ("quat", rj.as_xyzw),
    "from_xyzw": ("quat", rj.from_xyzw),
    # rotation-vector inputs
    "from_rotvec": ("rotvec", rj.from_rotvec),
    "from_mrp": ("rotvec", rj.from_mrp),
    "hat": ("rotvec", rj.hat),
    "left_jacobian": ("rotvec", rj.left_jacobian),
    "right_jacobian": ("rotvec", rj.right_jacobian),
    "left_jacobian_inverse": ("rotvec", rj.left_jacobian_inverse),
    "right_jacobian_inverse": ("rotvec", rj.right_jacobian_inverse),
    # other inputs
    "from_matrix": ("matrix", lambda m: rj.from_matrix(m.reshape(m.shape[:-1] + (3, 3)))),
    "from_9d": ("matrix", lambda m: rj.from_9d(m.reshape(m.shape[:-1] + (3, 3)))),
    "vee": ("matrix", lambda m: rj.vee(m.reshape(m.shape[:-1] + (3, 3)))),
    "from_euler_xyz": ("euler", lambda e: rj.from_euler("xyz", e)),
    "from_euler_ZXZ": ("euler", lambda e: rj.from_euler("ZXZ", e)),
    "from_davenport": ("euler", lambda e: rj.from_davenport(_DAVENPORT, "intrinsic", e)),
    "from_6d": ("6d", rj.from_6d),
    "from_axis_angle": ("axis_angle", lambda a: rj.from_axis_angle(a[..., :3], a[..., 3])),
}

_AX = unit(np.array([0.48, -0.6, 0.64]))
_X = np.array([1.0, 0.0, 0.0])


def special_quats() -> np.ndarray:
    """The identity (both signs), near it, near π, exactly π, gimbal lock, non-unit."""
    q = [
        [1.0, 0.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0, 0.0],
        quat_from_axis_angle(_AX, 1e-20),
        quat_from_axis_angle(_AX, 1e-13),
        quat_from_axis_angle(_AX, 1e-6),
        quat_from_axis_angle(_AX, 1e-3),
        [1.95e-3, -6.6e-22, -3.3e-22, 1.6e-22],  # non-unit, a hair from the identity
        quat_from_axis_angle(_AX, np.pi - 1e-3),
        quat_from_axis_angle(_AX, np.pi - 1e-6),
        quat_from_axis_angle(_AX, np.pi),
        quat_from_axis_angle(_X, np.pi),
        quat_from_axis_angle(-_X, np.pi),
        quat_from_axis_angle(_AX, 2.0),
        2.5 * quat_from_axis_angle(_AX, 1.0),
        0.01 * quat_from_axis_angle(_AX, np.pi),
        # gimbal lock of "xyz" (middle π/2) and "ZXZ" (middle π)
        np.asarray(rj.from_euler("xyz", jnp.asarray([0.3, np.pi / 2, 0.2]))),
        np.asarray(rj.from_euler("ZXZ", jnp.asarray([0.3, np.pi, 0.2]))),
    ]
    return np.asarray(q, float)


def special_inputs(kind: str) -> np.ndarray:
    q = special_quats()
    if kind == "quat":
        return q
    if kind == "rotvec":
        return np.array(
            [
                np.zeros(3),
                1e-20 * _AX,
                1e-7 * _AX,
                1e-3 * _AX,
                0.05 * _AX,
                (np.pi - 1e-4) * _AX,
                np.pi * _AX,
                np.pi * _X,
                (2 * np.pi - 1e-3) * _AX,
                2 * np.pi * _AX,
                np.array([0.3, -2.0, 1.0]),
                50.0 * _AX,
            ]
        )
    if kind == "matrix":
        return np.asarray(rj.as_matrix(jnp.asarray(q))).reshape(-1, 9)
    if kind == "euler":
        return np.array(
            [
                [0.0, 0.0, 0.0],
                [0.3, np.pi / 2, 0.2],
                [np.pi, 0.0, -np.pi],
                [0.4, np.pi, -0.3],
                [-2.0, 1.0, 3.0],
            ]
        )
    if kind == "6d":
        good = np.asarray(rj.as_6d(jnp.asarray(q)))
        bad = np.array([[0.0] * 6, [1.0, 0, 0, 2.0, 0, 0], [0.0, 0, 0, 0, 1.0, 0]])
        return np.concatenate([good, bad])
    if kind == "axis_angle":
        return np.array(
            [
                [1.0, 0.0, 0.0, 0.0],
                [*_AX, np.pi],
                [*_AX, np.pi - 1e-4],
                [*_AX, 1e-6],
                [0.0, 0.0, 0.0, 0.5],
                [*(3 * _AX), 2.0],
            ]
        )
    raise KeyError(kind)
