"""Test inputs shared across test modules: seeded rotations, the shells near θ = 0 and
θ = π (exact 0 and π included), sign flips, and helpers to compare with scipy."""

from __future__ import annotations

import numpy as np

TOL = {"float32": 2e-6, "float64": 1e-12}


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def quat_from_axis_angle(axis: np.ndarray, theta: np.ndarray) -> np.ndarray:
    axis = unit(np.asarray(axis, float))
    theta = np.asarray(theta, float)
    return np.concatenate([np.cos(theta / 2)[..., None], np.sin(theta / 2)[..., None] * axis], -1)


def shell_angles(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Angles near 0 and near π: ``10**u`` and ``π − 10**u`` for ``u ∈ [−12, −1]``, with
    exactly 0 and π first."""
    small = np.concatenate([[0.0], 10.0 ** rng.uniform(-12, -1, n - 1)])
    near_pi = np.concatenate([[np.pi], np.pi - 10.0 ** rng.uniform(-12, -1, n - 1)])
    return small, near_pi


def quats(seed: int = 0, n: int = 200, flips: bool = True) -> np.ndarray:
    """Float64 unit quaternions ``(M, 4)``: uniform random, the two shells (random axes and
    the coordinate axes), exact half turns about coordinate axes, random sign flips."""
    rng = np.random.default_rng(seed)
    uniform = unit(rng.normal(size=(n, 4)))
    small, near_pi = shell_angles(rng, n)
    axes = unit(rng.normal(size=(2 * n, 3)))
    shell = quat_from_axis_angle(axes, np.concatenate([small, near_pi]))
    eye = np.eye(3)
    special = np.concatenate(
        [
            quat_from_axis_angle(eye, np.full(3, np.pi)),
            quat_from_axis_angle(eye, np.full(3, np.pi - 1e-7)),
            quat_from_axis_angle(-eye, np.full(3, np.pi)),
            quat_from_axis_angle(eye, np.full(3, 1e-7)),
            [[1.0, 0.0, 0.0, 0.0]],
        ]
    )
    q = np.concatenate([uniform, shell, special])
    if flips:
        q = q * rng.choice([-1.0, 1.0], size=(len(q), 1))
    return q


def to_xyzw(q: np.ndarray) -> np.ndarray:
    return np.roll(np.asarray(q), -1, axis=-1)


def from_xyzw(q: np.ndarray) -> np.ndarray:
    return np.roll(np.asarray(q), 1, axis=-1)


def quat_err(a, b) -> float:
    """Largest component error of quaternions up to sign (as rotations)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    s = np.where(np.sum(a * b, -1, keepdims=True) < 0, -1.0, 1.0)
    return float(np.max(np.abs(a * s - b)))


def rot_dist(a, b) -> float:
    """Largest geodesic distance (rad) between quaternion arrays, in float64 numpy."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    w = np.sum(a * b, -1)
    # vec(a* ⊗ b) = a_w b_v − b_w a_v − a_v × b_v
    v = a[..., :1] * b[..., 1:] - b[..., :1] * a[..., 1:] - np.cross(a[..., 1:], b[..., 1:])
    return float(np.max(2 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(w))))
