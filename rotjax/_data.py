"""Seeded data for the audit, the tests, the benchmarks and the examples (private): one
float64 reference set of quaternion kernels in NumPy, random tracks on uneven times, and
the CMU motion-capture clips.

Everything here is NumPy float64 (no JAX work at import or call time), so that a
generator gives the same numbers whatever JAX's dtype settings, and the audit can build
its suite without compiling anything.

The clips: ``mocap_dir()`` is ``$ROTJAX_MOCAP_DIR`` when set, else
``<repository>/../shared/data/mocap``; :func:`mocap_tracks` reads the BVH files there
(:func:`rotjax.skeleton.read_bvh`: Euler channels in degrees, intrinsic in each joint's
channel order, the BVH convention)
and returns ``None`` when they are absent, so that a test can skip.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

MOCAP_CLIPS = ("cmu_131_01_walk.bvh", "cmu_131_03_hop.bvh")


# ---------------------------------------------------------- float64 reference kernels


def unit(v: np.ndarray) -> np.ndarray:
    """``v / |v|`` along the last axis."""
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p ⊗ q`` of scalar-first quaternions (NumPy; float64 for the
    references here, float32 kept for the crowd benchmark's NumPy path)."""
    dt = np.result_type(np.asarray(p).dtype, np.asarray(q).dtype, np.float32)
    pw, px, py, pz = np.moveaxis(np.asarray(p, dt), -1, 0)
    qw, qx, qy, qz = np.moveaxis(np.asarray(q, dt), -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def qconj(q: np.ndarray) -> np.ndarray:
    """The conjugate ``(w, −x, −y, −z)``."""
    return np.asarray(q, float) * np.array([1.0, -1.0, -1.0, -1.0])


def qexp(r: np.ndarray) -> np.ndarray:
    """The unit quaternion of rotation vectors ``r (..., 3)`` (``θ = |r|``)."""
    r = np.asarray(r, float)
    theta = np.linalg.norm(r, axis=-1, keepdims=True)
    k = np.where(theta > 0, np.sin(theta / 2) / np.where(theta > 0, theta, 1.0), 0.5)
    return np.concatenate([np.cos(theta / 2), k * r], axis=-1)


def from_axis_angle(axis: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Quaternions of rotations by ``theta`` about ``axis`` (normalized here)."""
    theta = np.asarray(theta, float)[..., None]
    return np.concatenate([np.cos(theta / 2), np.sin(theta / 2) * unit(axis)], axis=-1)


def distance(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Geodesic rotation angle between quaternions (``q`` and ``−q`` alike)."""
    d = qmul(qconj(p), q)
    return 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))


# ------------------------------------------------------------------------- tracks


def uneven_times(rng: np.random.Generator, k: int, lo: float = 0.5, hi: float = 1.5):
    """``(K,)`` knot times from 0 with steps uniform in ``[lo, hi]``."""
    return np.concatenate([[0.0], np.cumsum(rng.uniform(lo, hi, k - 1))])


def random_walk(
    rng: np.random.Generator,
    batch: tuple[int, ...],
    k: int,
    lo_deg: float,
    hi_deg: float,
    start: str = "random",
) -> np.ndarray:
    """Keys ``(*batch, K, 4)``: a random walk whose steps are rotations by an angle uniform
    in ``[lo_deg, hi_deg]`` degrees about uniformly random axes (body frame, ``q_{i+1} =
    q_i ⊗ exp(step)``), from a uniformly random first key (``start="random"``) or the
    identity (``"identity"``)."""
    axes = unit(rng.normal(size=batch + (k - 1, 3)))
    steps = np.deg2rad(rng.uniform(lo_deg, hi_deg, batch + (k - 1, 1))) * axes
    if start == "identity":
        q = np.broadcast_to(np.array([1.0, 0.0, 0.0, 0.0]), batch + (4,))
    else:
        q = unit(rng.normal(size=batch + (4,)))
    out = [q]
    for i in range(k - 1):
        out.append(qmul(out[-1], qexp(steps[..., i, :])))
    return np.stack(out, axis=-2)


# ------------------------------------------------------------------------- mocap


def mocap_dir() -> Path:
    """``$ROTJAX_MOCAP_DIR``, or ``../shared/data/mocap`` beside the repository."""
    env = os.environ.get("ROTJAX_MOCAP_DIR")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "shared" / "data" / "mocap"


def read_bvh_rotations(path: str | Path) -> tuple[list[str], float, np.ndarray]:
    """``(names, frame_time, rotations (F, B, 4))`` of a BVH file: the fields of
    :func:`rotjax.skeleton.read_bvh` (the one parser) that the tracks, the fit benchmark and
    the examples use."""
    from rotjax.skeleton import read_bvh  # on use: rotjax.skeleton imports the kernels

    motion = read_bvh(path)
    return motion.names, motion.frame_time, motion.rotations


def mocap_tracks(
    keys: int = 60, stride: int = 12, count: int | None = None
) -> np.ndarray | None:
    """Real tracks ``(N, keys, 4)`` (float64) from the clips: for each clip, joint and start
    frame, ``keys`` local rotations ``stride`` frames apart (120 Hz / 12 = 10 Hz), then the
    same windows reversed in time; the first ``count`` of them (all when None). ``None``
    when the clips are absent."""
    d = mocap_dir()
    if not all((d / c).is_file() for c in MOCAP_CLIPS):
        return None
    out = []
    span = (keys - 1) * stride + 1
    for clip in MOCAP_CLIPS:
        _, _, rots = read_bvh_rotations(d / clip)  # (F, B, 4)
        starts = np.arange(rots.shape[0] - span + 1)
        idx = starts[:, None] + stride * np.arange(keys)[None, :]  # (S, keys)
        out.append(np.moveaxis(rots[idx], 2, 1).reshape(-1, keys, 4))  # (S·B, keys, 4)
    tracks = np.concatenate(out)
    tracks = np.concatenate([tracks, tracks[:, ::-1]])
    return tracks if count is None else tracks[:count]
