"""Skeletons: BVH motion capture in, forward kinematics batched over characters and frames.

:func:`read_bvh` reads a BVH file (Meredith and Maddock, "Motion capture file formats
explained", 2001) into a :class:`Motion`: the joints that have channels, in file order
(end sites dropped), their parents and offsets, the frame time, the local rotations and
the root's positions. :func:`forward_kinematics` composes local rotations down the tree,

    world_q[j] = world_q[parent(j)] ⊗ q[j]
    world_p[j] = world_p[parent(j)] + rotate(world_q[parent(j)], offsets[j])

with a root at ``root_positions + offsets[root]``, level by level of the tree: one
batched product per level (a skeleton of depth ``D`` is ``D`` steps in the compiled
program whatever its number of joints), batched over any leading axes (characters,
frames), jit-compiled once per tree and shapes, differentiable, and sharding-preserving
(arrays sharded over their batch axes stay so).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from rotjax._arrays import Array, ArrayLike, as_float_array, check_last, promote
from rotjax._data import qmul
from rotjax._dtypes import accept_sixteen_bit
from rotjax._quat import _mul, _rotate

__all__ = ["Motion", "read_bvh", "forward_kinematics"]


@dataclasses.dataclass(frozen=True)
class Motion:
    """A BVH clip, float64 NumPy arrays as read (``jnp.asarray`` them to compute):

    - ``names``: the ``B`` joints with channels, in file order;
    - ``parents (B,)`` int: each joint's parent index (earlier in the list), −1 for a root;
    - ``offsets (B, 3)``: each joint's offset from its parent, in the parent's frame;
    - ``frame_time``: seconds per frame;
    - ``rotations (F, B, 4)``: local rotations (scalar first), each the product of the
      joint's rotation channels in their file order (intrinsic: ``"Zrotation Yrotation
      Xrotation"`` is ``q_Z ⊗ q_Y ⊗ q_X``), angles in degrees in the file;
    - ``root_positions (F, 3)``: the first root's position channels (x, y, z; zeros if it
      has none). Position channels of other joints are read past and not kept.
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    frame_time: float
    rotations: np.ndarray
    root_positions: np.ndarray

    @property
    def num_frames(self) -> int:
        return int(self.rotations.shape[0])


def _elementary(axis: str, deg: np.ndarray) -> np.ndarray:
    half = np.deg2rad(deg) / 2
    q = np.zeros(deg.shape + (4,))
    q[..., 0] = np.cos(half)
    q[..., 1 + "XYZ".index(axis)] = np.sin(half)
    return q


_CHANNELS = {f"{a}{k}" for a in "XYZ" for k in ("position", "rotation")}


def read_bvh(path: str | Path) -> Motion:
    """Read a BVH file into a :class:`Motion` (the class docstring says what each field
    holds). Raises ValueError naming the file and the line it cannot parse (a truncated
    hierarchy, unknown channels, a frame with the wrong number of values, …)."""
    path = Path(path)
    lines = path.read_text().splitlines()

    def fail(i: int, why: str):
        text = lines[i].strip() if i < len(lines) else "<end of file>"
        raise ValueError(f"{path}:{i + 1}: {why}: {text!r}")

    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[list[str]] = []
    stack: list[int | None] = []  # the enclosing joints' indices (None: an end site)
    pending: str | None = None  # "joint" or "end" once its name is read, until "{"
    current: int | None = None
    i = 0
    if not lines or lines[0].strip() != "HIERARCHY":
        fail(0, "expected HIERARCHY")
    for i in range(1, len(lines)):
        tok = lines[i].split()
        if not tok:
            continue
        head = tok[0]
        if head in ("ROOT", "JOINT"):
            if len(tok) < 2 or (head == "JOINT" and not stack):
                fail(i, f"{head} without a name or outside a joint")
            parent = next((j for j in reversed(stack) if j is not None), -1) if stack else -1
            names.append(tok[1])
            parents.append(parent)
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
            pending, current = "joint", len(names) - 1
        elif head == "End":
            pending, current = "end", None
        elif head == "{":
            if pending is None:
                fail(i, "unexpected '{'")
            stack.append(current)
            pending = None
        elif head == "}":
            if not stack:
                fail(i, "unbalanced '}'")
            stack.pop()
            current = next((j for j in reversed(stack) if j is not None), None)
        elif head == "OFFSET":
            if len(tok) != 4:
                fail(i, "expected OFFSET x y z")
            if stack and stack[-1] is not None:
                try:
                    offsets[stack[-1]] = [float(v) for v in tok[1:]]
                except ValueError:
                    fail(i, "expected numbers")
        elif head == "CHANNELS":
            if not stack or stack[-1] is None:
                fail(i, "CHANNELS outside a joint")
            try:
                count = int(tok[1])
            except (IndexError, ValueError):
                fail(i, "expected CHANNELS n names…")
            chans = [c[:1].upper() + c[1:].lower() for c in tok[2:]]
            if len(chans) != count or not all(c in _CHANNELS for c in chans):
                fail(i, f"expected {count} channels among Xposition … Zrotation")
            channels[stack[-1]] = chans
        elif head == "MOTION":
            break
        else:
            fail(i, "unexpected keyword")
    else:
        fail(len(lines), "no MOTION section")
    if stack:
        fail(i, "the hierarchy is not closed before MOTION")
    if not names:
        fail(i, "no joints")
    try:
        frames = int(lines[i + 1].split(":")[1])
    except (IndexError, ValueError):
        fail(i + 1, "expected 'Frames: n'")
    try:
        frame_time = float(lines[i + 2].split(":")[1])
    except (IndexError, ValueError):
        fail(i + 2, "expected 'Frame Time: seconds'")
    width = sum(len(c) for c in channels)
    data = np.empty((frames, width))
    for f in range(frames):
        k = i + 3 + f
        if k >= len(lines):
            fail(k, f"expected {frames} frames, the file ends after {f}")
        try:
            row = [float(v) for v in lines[k].split()]
        except ValueError:
            fail(k, "expected numbers")
        if len(row) != width:
            fail(k, f"expected {width} values a frame, got {len(row)}")
        data[f] = row
    # keep only the joints with channels (as the motion data does), re-indexing parents
    keep = [j for j, c in enumerate(channels) if c]
    index = {j: n for n, j in enumerate(keep)}

    def kept_parent(j: int) -> int:
        p = parents[j]
        while p != -1 and p not in index:
            p = parents[p]
        return index.get(p, -1)

    rots, root_pos, col = [], np.zeros((frames, 3)), 0
    root = keep[0] if keep else None
    for j, chans in enumerate(channels):
        q = np.broadcast_to(np.array([1.0, 0.0, 0.0, 0.0]), (frames, 4))
        for c in chans:
            if c.endswith("rotation"):
                q = qmul(q, _elementary(c[0], data[:, col]))
            elif j == root:
                root_pos[:, "XYZ".index(c[0])] = data[:, col]
            col += 1
        if chans:
            rots.append(q)
    return Motion(
        names=[names[j] for j in keep],
        parents=np.array([kept_parent(j) for j in keep], dtype=np.int64),
        offsets=np.array([offsets[j] for j in keep], dtype=np.float64),
        frame_time=frame_time,
        rotations=np.stack(rots, axis=1),
        root_positions=root_pos,
    )


# ------------------------------------------------------------------ forward kinematics


def _levels(parents: object):
    """Validate ``parents`` (concrete ints, each −1 or an earlier joint) and group the
    joints by depth: ``(levels, roots)``, ``levels`` a tuple of ``(joints, their
    parents)`` per depth below the roots (hashable: a static argument of the kernel)."""
    try:
        p = np.asarray(parents)
    except Exception:  # a tracer
        p = None
    if p is None or not np.issubdtype(p.dtype, np.integer) or p.ndim != 1 or p.size == 0:
        raise TypeError(
            f"parents: expected a concrete 1-D integer array (B,), each joint's parent "
            f"index or −1, got {type(parents).__name__} "
            f"{getattr(parents, 'shape', '')} {getattr(parents, 'dtype', '')}".rstrip()
        )
    bad = [j for j, q in enumerate(p) if not -1 <= q < j]
    if bad:
        j = bad[0]
        raise ValueError(
            f"parents: expected a tree in order (each parent −1 or an earlier joint), got "
            f"parents[{j}] = {int(p[j])}"
        )
    depth = np.zeros(p.size, dtype=int)
    for j, q in enumerate(p):
        depth[j] = 0 if q < 0 else depth[q] + 1
    return tuple(
        (tuple(int(j) for j in np.flatnonzero(depth == d)),
         tuple(int(p[j]) for j in np.flatnonzero(depth == d)))
        for d in range(1, int(depth.max()) + 1)
    ), tuple(int(j) for j in np.flatnonzero(p < 0))


def _compose_tree(levels, roots, local: list, compose, place) -> list:
    """World values of every joint from its local one (``local``: one pytree per joint),
    level by level: ``place(local[r])`` for each root, then for each level
    ``compose(parents' world values, joints' local values)`` on the level's joints stacked
    along a new leading axis. Joints are picked by static indices (slices and stacks, no
    gather or scatter), so that arrays sharded over their batch axes (``jax.sharding``,
    explicit axes) keep their sharding. The one tree composition: quaternions here, 4×4
    matrices and dual quaternions in ``rotjax bench``."""

    def stacked(values):
        return jax.tree.map(lambda *xs: jnp.stack(xs), *values)

    world = list(local)
    for r in roots:
        world[r] = place(local[r])
    for joints, parents in levels:  # one batched step per level of the tree (static)
        out = compose(stacked([world[p] for p in parents]), stacked([local[j] for j in joints]))
        for n, j in enumerate(joints):
            world[j] = jax.tree.map(lambda x, n=n: x[n], out)
    return world


@functools.partial(jax.jit, static_argnums=(0, 1))
def _fk(levels, roots, offsets, rotations, root_positions):
    batch = rotations.shape[:-2]
    offsets = jnp.broadcast_to(offsets, batch + offsets.shape[-2:])
    local = [(rotations[..., j, :], offsets[..., j, :]) for j in range(rotations.shape[-2])]

    def compose(parent, child):
        (pq, pp), (lq, lo) = parent, child
        return _mul(pq, lq), pp + _rotate(pq, lo)

    def place(child):
        return child[0], root_positions + child[1]

    world = _compose_tree(levels, roots, local, compose, place)
    return (jnp.stack([q for q, _ in world], axis=-2),
            jnp.stack([p for _, p in world], axis=-2))


def forward_kinematics(
    parents: ArrayLike, offsets: ArrayLike, rotations: ArrayLike, root_positions: ArrayLike
) -> tuple[Array, Array]:
    """World rotations ``(..., B, 4)`` and positions ``(..., B, 3)`` of a skeleton (module
    docstring for the recursion).

    ``parents (B,)``: concrete ints, each joint's parent, an earlier joint or −1 for a
    root (a tree in order, as :func:`read_bvh` gives; it fixes the compiled program, like
    a static argument). ``offsets (B, 3)`` (or ``(..., B, 3)``, broadcasting),
    ``rotations (..., B, 4)`` local unit quaternions, ``root_positions (..., 3)``; the
    leading axes broadcast (characters, frames). Each root is placed at
    ``root_positions + offsets[root]``. Differentiable in the offsets, rotations and root
    positions; one compilation per tree, shapes and dtype.
    """
    levels, roots = _levels(parents)
    b = len(np.asarray(parents))
    rotations = check_last(rotations, 4, "rotations")
    offsets = check_last(offsets, 3, "offsets", "one offset per joint")
    root_positions = check_last(root_positions, 3, "root_positions")
    for name, arr in (("rotations", rotations), ("offsets", offsets)):
        if arr.ndim < 2 or arr.shape[-2] != b:
            raise ValueError(
                f"{name}: expected shape (..., {b}, {arr.shape[-1]}) for {b} joints (the "
                f"length of parents), got shape {arr.shape}"
            )
    try:
        batch = np.broadcast_shapes(rotations.shape[:-2], offsets.shape[:-2],
                                    root_positions.shape[:-1])
    except ValueError:
        raise ValueError(
            f"rotations, offsets and root_positions: batch shapes {rotations.shape[:-2]}, "
            f"{offsets.shape[:-2]} and {root_positions.shape[:-1]} do not broadcast"
        ) from None
    offsets, rotations, root_positions = promote(
        as_float_array(offsets, "offsets"), rotations, root_positions)
    rotations = jnp.broadcast_to(rotations, batch + rotations.shape[-2:])
    root_positions = jnp.broadcast_to(root_positions, batch + (3,))
    return _fk(levels, roots, offsets, rotations, root_positions)


# bfloat16 and float16 compute in float32 (rotjax._dtypes)
accept_sixteen_bit(globals(), ["forward_kinematics"])
