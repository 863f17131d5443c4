"""rotjax._matrix's eigenvalues of real 3×3 matrices (:func:`_eig3`, :func:`_eig3_pair`),
which :mod:`rotjax.affine`'s closed-form square roots take: against NumPy's ``eigvals``
on generic matrices, all-real spectra, repeated eigenvalues and rotations near a half
turn (a pair ``2δ`` apart, where the characteristic polynomial alone loses ``eps/δ²``).
float32 and float64."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation

from rotjax._matrix import _eig3, _eig3_pair


@jax.jit
def _both(m):
    lam1, c, h = _eig3(m)
    c2, h2, prod2 = _eig3_pair(m, lam1)
    return lam1, c, h, c2, h2, prod2


def _cases(rng: np.random.Generator) -> dict[str, np.ndarray]:
    frame = Rotation.random(40, random_state=3).as_matrix()
    spd = frame @ (np.exp(rng.uniform(-1, 1, (40, 3)))[:, :, None] * frame.transpose(0, 2, 1))
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    return {
        "generic": rng.normal(size=(40, 3, 3)),
        "all real (SPD)": spd,
        "repeated (2, 2, 5) in a frame": frame @ np.diag([2.0, 2.0, 5.0])
        @ frame.transpose(0, 2, 1),
        "uniform scale": np.broadcast_to(3.0 * np.eye(3), (40, 3, 3)),
        "half turn − 1e-2, stretched": Rotation.from_rotvec((np.pi - 1e-2) * axes).as_matrix()
        @ np.diag([1.0, 1.1, 0.9]),
        "half turn − 1e-3": Rotation.from_rotvec((np.pi - 1e-3) * axes).as_matrix(),
    }


def _sorted(ev: np.ndarray) -> np.ndarray:
    return np.sort_complex(np.round(ev, 12))


def test_eigenvalues_match_numpy(dtype):
    """``(λ₁, c ± √h)`` are the eigenvalues; ``λ₁`` is the largest when all are real; the
    pair from the invariant plane has ``π = λ₂λ₃``."""
    eps = float(jnp.finfo(dtype).eps)
    for name, m in _cases(np.random.default_rng(0)).items():
        m = np.asarray(m, dtype)
        want = np.linalg.eigvals(m.astype(np.float64))
        scale = np.max(np.abs(want), axis=-1)
        lam1, c, h, c2, h2, prod2 = (np.asarray(x, np.float64) for x in _both(jnp.asarray(m)))
        root = np.sqrt(h.astype(complex))
        got = np.stack([lam1, c + root, c - root], -1)
        # the polynomial's roots: as sensitive as eps·s/gap for two roots a gap apart,
        # eps^(1/2) for a double root
        tol = 30 * eps
        gaps = np.abs(want[:, :, None] - want[:, None, :]) + np.where(np.eye(3), np.inf, 0)
        gap = np.maximum(np.min(gaps, axis=(1, 2)), eps**0.5 * scale)
        for g, w, s, d in zip(got, want, scale, gap, strict=True):
            err = np.max(np.abs(np.sort_complex(g) - np.sort_complex(w)))
            assert err <= tol * s * max(1.0, s / d), (name, err)
        real = np.all(np.abs(want.imag) == 0, axis=-1)
        np.testing.assert_array_less(np.max(want.real, -1)[real] - lam1[real],
                                     tol * scale[real] + 1e-30)
        # the plane's pair: c agrees, and h² relative to the pair's own spread
        far = (lam1 - c) ** 2 > 4 * np.abs(h)
        pair = np.sqrt(h2.astype(complex))
        got2 = np.stack([lam1, c2 + pair, c2 - pair], -1)
        for g, w, s in zip(got2[far], want[far], scale[far], strict=True):
            assert np.max(np.abs(np.sort_complex(g) - np.sort_complex(w))) <= tol * s, name
        det = np.linalg.det(m.astype(np.float64))
        np.testing.assert_array_less(np.abs(prod2 - det / lam1)[far],
                                     (tol * scale**2)[far] + 1e-30)


def test_the_plane_keeps_a_close_pair_accurate(x64):
    """A rotation by π − δ: ``h = −sin²δ``. From the polynomial its relative error grows
    like ``eps/δ²`` (measured 1.8e-12 at δ = 0.01, 7e-11 at 1e-3); from the invariant
    plane like ``eps/δ``."""
    axes = np.random.default_rng(2).normal(size=(20, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    for delta in (1e-2, 1e-3, 1e-4):
        m = Rotation.from_rotvec((np.pi - delta) * axes).as_matrix()
        _, _, _, _, h2, _ = _both(jnp.asarray(m))
        want = -np.sin(delta) ** 2
        rel = np.max(np.abs(np.asarray(h2) - want)) / abs(want)
        assert rel <= 20 * np.finfo(np.float64).eps / delta, (delta, rel)
