"""rotjax._data: the float64 reference kernels against scipy, the seeded generators, and
the CMU clips (skipped when absent; ROTJAX_MOCAP_DIR overrides their folder), with
C2Spline on real float32 tracks."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rotjax import _data
from rotjax.spline import C2Spline

CLIPS = _data.mocap_dir()
HAVE_CLIPS = all((CLIPS / c).is_file() for c in _data.MOCAP_CLIPS)
needs_clips = pytest.mark.skipif(not HAVE_CLIPS, reason=f"mocap clips not found in {CLIPS}")


def xyzw(q):
    return np.roll(q, -1, axis=-1)


def test_kernels_against_scipy():
    rng = np.random.default_rng(0)
    p, q = _data.unit(rng.normal(size=(50, 4))), _data.unit(rng.normal(size=(50, 4)))
    want = (Rotation.from_quat(xyzw(p)) * Rotation.from_quat(xyzw(q))).as_matrix()
    got = Rotation.from_quat(xyzw(_data.qmul(p, q))).as_matrix()
    assert np.max(np.abs(got - want)) < 1e-12
    r = rng.normal(size=(50, 3)) * 2.0
    got = Rotation.from_quat(xyzw(_data.qexp(r))).as_rotvec()
    assert np.max(np.abs(Rotation.from_rotvec(r).as_matrix()
                         - Rotation.from_rotvec(got).as_matrix())) < 1e-12
    d = (Rotation.from_quat(xyzw(p)).inv() * Rotation.from_quat(xyzw(q))).magnitude()
    assert np.max(np.abs(_data.distance(p, q) - d)) < 1e-12


def test_random_walk_steps():
    rng = np.random.default_rng(1)
    keys = _data.random_walk(rng, (3,), 9, 40.0, 60.0, start="identity")
    assert keys.shape == (3, 9, 4) and np.allclose(keys[:, 0], [1, 0, 0, 0])
    steps = np.rad2deg(_data.distance(keys[:, :-1], keys[:, 1:]))
    assert np.all((steps > 40.0 - 1e-9) & (steps < 60.0 + 1e-9))


def test_malformed_bvh_names_the_line(tmp_path):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\nCHANNELS 3 Zrotation Xrotation Yrotation\n}\n"
                   "MOTION\nFrames: two\nFrame Time: 0.1\n0 0 0\n")
    with pytest.raises(ValueError, match=r"bad\.bvh:7: expected 'Frames: n'"):
        _data.read_bvh_rotations(bad)
    (tmp_path / "none.bvh").write_text("HIERARCHY\nROOT Hips\n")
    with pytest.raises(ValueError, match="no MOTION section"):
        _data.read_bvh_rotations(tmp_path / "none.bvh")


def test_mocap_dir_override(tmp_path, monkeypatch):
    monkeypatch.setenv("ROTJAX_MOCAP_DIR", str(tmp_path))
    assert _data.mocap_dir() == tmp_path
    assert _data.mocap_tracks() is None  # the clips are not there


@needs_clips
def test_clips_load_as_scipy_reads_the_channels():
    names, frame_time, rots = _data.read_bvh_rotations(CLIPS / _data.MOCAP_CLIPS[0])
    assert len(names) == 31 and rots.shape == (994, 31, 4)
    assert abs(frame_time - 1 / 120) < 1e-6
    assert np.allclose(np.linalg.norm(rots, axis=-1), 1.0)
    # Joint LeftHip's channels are "Zrotation Yrotation Xrotation" (intrinsic ZYX).
    lines = (CLIPS / _data.MOCAP_CLIPS[0]).read_text().splitlines()
    start = lines.index("MOTION") + 3
    frame = np.array([float(x) for x in lines[start + 100].split()])
    j = names.index("LeftHip")
    col = 6 + 3 * (j - 1)  # the root has 6 channels, every other joint 3
    want = Rotation.from_euler("ZYX", frame[col:col + 3], degrees=True)
    got = Rotation.from_quat(xyzw(rots[100, j]))
    assert (want.inv() * got).magnitude() < 1e-12


@needs_clips
def test_c2spline_on_real_tracks_float32():
    """Real tracks at 10 Hz (60 keys), float32: every one converges (the tolerance is
    relative to each track's acceleration scale, so rounding-level residuals pass)."""
    tracks = _data.mocap_tracks(keys=60, stride=12, count=64)
    s = C2Spline(np.arange(60) * 0.1, jnp.asarray(tracks, jnp.float32))
    assert bool(np.all(np.asarray(s.converged)))
    assert np.all(np.isfinite(np.asarray(s.residual)))
