"""rotjax.skeleton: read_bvh on both CMU clips (and any well-formed file; malformed ones
name their line), forward kinematics against a plain loop over joints (float64 and
float32), its batch shapes and gradient, and bad input."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _cases import from_xyzw, rot_dist, to_xyzw, unit
from scipy.spatial.transform import Rotation

from rotjax import _data, skeleton

CLIPS = _data.mocap_dir()
needs_clips = pytest.mark.skipif(
    not all((CLIPS / c).is_file() for c in _data.MOCAP_CLIPS),
    reason=f"the CMU clips are not in {CLIPS} (set ROTJAX_MOCAP_DIR)",
)

SMALL = """HIERARCHY
ROOT Hips
{
  OFFSET 0.0 1.0 0.0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0.0 2.0 0.0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT Head
    {
      OFFSET 0.5 1.0 0.0
      CHANNELS 3 zrotation yrotation xrotation
      End Site
      {
        OFFSET 0.0 1.0 0.0
      }
    }
  }
  JOINT Leg
  {
    OFFSET 1.0 -1.0 0.0
    CHANNELS 3 Yrotation Xrotation Zrotation
  }
}
MOTION
Frames: 2
Frame Time: 0.05
1 2 3 10 20 30 40 50 60 70 80 90 5 15 25
-1 0 1 0 0 0 0 0 0 0 0 0 0 0 0
"""


def _fk_loop(parents, offsets, rotations, root_positions):
    """World transforms by a plain loop over the joints (float64 NumPy, scipy)."""
    b = len(parents)
    wr: list[Rotation] = [None] * b
    wp = np.zeros(rotations.shape[:-1][:-1] + (b, 3))
    for j in range(b):
        local = Rotation.from_quat(to_xyzw(rotations[..., j, :]))
        if parents[j] < 0:
            wr[j], wp[..., j, :] = local, root_positions + offsets[j]
        else:
            p = parents[j]
            wr[j] = wr[p] * local
            wp[..., j, :] = wp[..., p, :] + wr[p].apply(offsets[j])
    wq = np.stack([from_xyzw(r.as_quat()) for r in wr], axis=-2)
    return wq, wp


def test_read_bvh_small_file(tmp_path):
    path = tmp_path / "small.bvh"
    path.write_text(SMALL)
    m = skeleton.read_bvh(path)
    assert m.names == ["Hips", "Spine", "Head", "Leg"]
    np.testing.assert_array_equal(m.parents, [-1, 0, 1, 0])
    np.testing.assert_allclose(m.offsets, [[0, 1, 0], [0, 2, 0], [0.5, 1, 0], [1, -1, 0]])
    assert m.frame_time == 0.05 and m.num_frames == 2
    np.testing.assert_allclose(m.root_positions, [[1, 2, 3], [-1, 0, 1]])
    # each joint: its channels in file order, intrinsic (lower-case names accepted)
    for j, (seq, cols) in enumerate([("ZXY", [3, 4, 5]), ("XYZ", [6, 7, 8]),
                                     ("ZYX", [9, 10, 11]), ("YXZ", [12, 13, 14])]):
        want = from_xyzw(Rotation.from_euler(seq, np.array([[10, 20, 30, 40, 50, 60, 70, 80,
                                                              90, 5, 15, 25]])[0, np.array(
                                                                  cols) - 3],
                                             degrees=True).as_quat())
        assert rot_dist(m.rotations[0, j], want) < 1e-12
    np.testing.assert_allclose(m.rotations[1], np.tile([1.0, 0, 0, 0], (4, 1)))


@pytest.mark.parametrize(
    "text, line, match",
    [
        (SMALL.replace("HIERARCHY", "HIERARCH"), 1, "expected HIERARCHY"),
        (SMALL.split("MOTION")[0], 26, "no MOTION section"),  # line 26: the file's end
        (SMALL.replace("Frames: 2", "Frames: two"), 27, "expected 'Frames: n'"),
        (SMALL.replace("-1 0 1 0 0 0 0 0 0 0 0 0 0 0 0\n", ""), 30, "expected 2 frames"),
        (SMALL.replace("5 15 25", "5 15"), 29, "expected 15 values a frame, got 14"),
        (SMALL.replace("CHANNELS 3 Xrotation", "CHANNELS 3 Wrotation"), 9, "expected 3 chan"),
        (SMALL.replace("  }\n}\nMOTION", "  }\nMOTION"), 25, "the hierarchy is not closed"),
    ],
    ids=["header", "no-motion", "frames", "truncated", "short-frame", "channel", "braces"],
)
def test_malformed_bvh_names_the_line(tmp_path, text, line, match):
    path = tmp_path / "bad.bvh"
    path.write_text(text)
    with pytest.raises(ValueError, match=rf"bad\.bvh:{line}: {match}"):
        skeleton.read_bvh(path)


@needs_clips
def test_both_clips_load_and_round_trip_the_file_angles():
    for clip, frames in zip(_data.MOCAP_CLIPS, (994, 1102), strict=True):
        m = skeleton.read_bvh(CLIPS / clip)
        assert len(m.names) == 31 and m.rotations.shape == (frames, 31, 4)
        assert m.parents[0] == -1 and np.all(m.parents[1:] < np.arange(1, 31))
        assert m.names[:3] == ["Hips", "LHipJoint", "LeftHip"]
        assert abs(m.frame_time - 1 / 120) < 1e-6
        lines = (CLIPS / clip).read_text().splitlines()
        start = lines.index("MOTION") + 3
        frame = np.array([float(x) for x in lines[start + 100].split()])
        np.testing.assert_allclose(m.root_positions[100], frame[:3])
        # each joint's rotation channels in its own order, intrinsic (the clips mix
        # "Zrotation Yrotation Xrotation" and "Zrotation Xrotation Yrotation"): the
        # rotations are the file's, and so are the angles where the file's are canonical
        # (middle angle inside ±90°; outside it another triple gives the same rotation)
        seqs = ["".join(c[0] for c in ln.split()[2:] if c.endswith("rotation"))
                for ln in lines if ln.split()[:1] == ["CHANNELS"]]
        assert len(seqs) == 31 and {"ZYX", "ZXY"} <= set(seqs)
        want = frame[3:].reshape(31, 3)
        for j, seq in enumerate(seqs):
            ref = from_xyzw(Rotation.from_euler(seq, want[j], degrees=True).as_quat())
            assert rot_dist(m.rotations[100, j], ref) < 1e-12, m.names[j]
            got = Rotation.from_quat(to_xyzw(m.rotations[100, j])).as_euler(seq, degrees=True)
            if abs(want[j, 1]) < 90:
                wrapped = np.remainder(got - want[j] + 180, 360) - 180
                assert np.max(np.abs(wrapped)) < 1e-9, m.names[j]


def test_forward_kinematics_matches_a_loop(x64):
    rng = np.random.default_rng(0)
    parents = np.array([-1, 0, 1, 2, 1, 0, 5, -1, 7])
    b = len(parents)
    offsets = rng.normal(size=(b, 3))
    rot = unit(rng.normal(size=(2, 5, b, 4)))
    root = rng.normal(size=(2, 5, 3))
    wq, wp = skeleton.forward_kinematics(parents, offsets, jnp.asarray(rot), jnp.asarray(root))
    assert wq.shape == (2, 5, b, 4) and wp.shape == (2, 5, b, 3)
    want_q, want_p = _fk_loop(parents, offsets, rot, root)
    assert rot_dist(wq, want_q) < 1e-12
    np.testing.assert_allclose(wp, want_p, rtol=1e-12, atol=1e-12)
    # broadcasting: one root position and per-character offsets
    wq2, wp2 = skeleton.forward_kinematics(parents, offsets[None], rot[0], root[0, 0])
    assert wp2.shape == (5, b, 3)
    np.testing.assert_allclose(wp2[0], _fk_loop(parents, offsets, rot[0, 0], root[0, 0])[1],
                               rtol=1e-12, atol=1e-12)


@needs_clips
def test_forward_kinematics_of_a_clip(dtype):
    m = skeleton.read_bvh(CLIPS / _data.MOCAP_CLIPS[0])
    rot, root = m.rotations[::97], m.root_positions[::97]
    wq, wp = skeleton.forward_kinematics(m.parents, m.offsets.astype(dtype),
                                         jnp.asarray(rot, dtype), jnp.asarray(root, dtype))
    assert wq.dtype == dtype and wp.dtype == dtype
    want_q, want_p = _fk_loop(m.parents, m.offsets, rot, root)
    tol = 1e-5 if dtype == jnp.float32 else 1e-12
    scale = np.max(np.abs(want_p))
    assert np.max(np.abs(np.asarray(wp, float) - want_p)) < tol * scale
    assert rot_dist(wq, want_q) < 10 * tol


def test_forward_kinematics_gradient(x64, debug_nans):
    parents = np.array([-1, 0, 1, 1])
    offsets = jnp.asarray([[0.0, 0, 0], [0, 1, 0], [1, 0, 0], [0, 0, 1]])
    rot = jnp.asarray(np.tile([1.0, 0, 0, 0], (4, 1)))  # the identity pose: θ = 0
    target = jnp.asarray([0.3, 1.5, 0.2])

    def loss(rot, offsets):
        _, wp = skeleton.forward_kinematics(parents, offsets, rot, jnp.zeros(3))
        return jnp.sum((wp[2] - target) ** 2)

    g_rot, g_off = jax.jit(jax.grad(loss, argnums=(0, 1)))(rot, offsets)
    assert np.all(np.isfinite(g_rot)) and np.all(np.isfinite(g_off))
    h = 1e-6
    e = np.zeros((4, 3))
    e[1, 0] = h
    fd = (loss(rot, offsets + e) - loss(rot, offsets - e)) / (2 * h)
    np.testing.assert_allclose(g_off[1, 0], fd, rtol=1e-6)


def test_forward_kinematics_bad_input():
    q = jnp.tile(jnp.asarray([1.0, 0, 0, 0]), (3, 1))
    off = jnp.zeros((3, 3))
    with pytest.raises(ValueError, match=r"^parents: expected a tree in order.*parents\[1\] = 2"):
        skeleton.forward_kinematics(np.array([-1, 2, 0]), off, q, jnp.zeros(3))
    with pytest.raises(TypeError, match="^parents: expected a concrete 1-D integer array"):
        skeleton.forward_kinematics(np.array([-1.0, 0, 0]), off, q, jnp.zeros(3))
    with pytest.raises(ValueError, match=r"^rotations: expected shape \(\.\.\., 3, 4\)"):
        skeleton.forward_kinematics(np.array([-1, 0, 0]), off, q[:2], jnp.zeros(3))
    with pytest.raises(ValueError, match="^rotations, offsets and root_positions: batch"):
        skeleton.forward_kinematics(np.array([-1, 0, 0]), off, jnp.broadcast_to(q, (2, 3, 4)),
                                    jnp.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"^offsets: expected shape \(\.\.\., 3\)"):
        skeleton.forward_kinematics(np.array([-1, 0, 0]), jnp.zeros((3, 2)), q, jnp.zeros(3))
    with pytest.raises(TypeError, match="^parents: expected a concrete"):
        jax.jit(lambda p: skeleton.forward_kinematics(p, off, q, jnp.zeros(3)))(
            jnp.asarray([-1, 0, 0]))
