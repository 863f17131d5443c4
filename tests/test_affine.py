"""rotjax.affine: Alexa's log/exp operators and the decomposed alternative. scipy's
``logm``/``expm`` as the oracle; the algebraic identities (commuting inputs, ``λ ⊙``),
the ``ok`` flags and finite values where no real principal logarithm exists, gradients
against finite differences, polar round trips, bad input. float32 and float64."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg as sl
from _cases import unit
from scipy.spatial.transform import Rotation

import rotjax as rj
from rotjax import affine

TOL = {"float32": 2e-4, "float64": 1e-10}


def _name(dtype) -> str:
    return jnp.dtype(dtype).name


def _has_real_log(m: np.ndarray) -> bool:
    ev = np.linalg.eigvals(m)
    return not np.any((np.abs(ev.imag) <= 1e-9 * np.abs(ev)) & (ev.real <= 0))


def _affine(rng: np.random.Generator, n: int, stretch: float = 0.3, shear: float = 0.2):
    """Random 4×4 affine transforms: rotation · stretch · shear, translation."""
    r = Rotation.random(n, random_state=rng.integers(1 << 31)).as_matrix()
    d = np.exp(rng.uniform(-stretch, stretch, (n, 3)))
    q = Rotation.random(n, random_state=rng.integers(1 << 31)).as_matrix()
    s = q @ (d[:, :, None] * np.swapaxes(q, -1, -2))
    h = np.eye(3) + shear * np.triu(rng.normal(size=(n, 3, 3)), 1)
    m = np.zeros((n, 4, 4))
    m[:, :3, :3] = r @ s @ h
    m[:, :3, 3] = rng.normal(size=(n, 3))
    m[:, 3, 3] = 1.0
    return m


@pytest.fixture(scope="module")
def transforms():
    rng = np.random.default_rng(0)
    m = _affine(rng, 64)
    keep = np.array([_has_real_log(x) for x in m])
    return m[keep]


def test_logm_expm_match_scipy(transforms, dtype):
    m = transforms
    ref_log = np.stack([sl.logm(x).real for x in m])
    log, ok = affine.logm(jnp.asarray(m, dtype), return_ok=True)
    assert log.dtype == dtype and bool(np.all(ok))
    tol = TOL[_name(dtype)]
    np.testing.assert_allclose(np.asarray(log, float), ref_log, atol=tol * 10, rtol=0)
    ref_exp = np.stack([sl.expm(x) for x in ref_log])
    out = affine.expm(jnp.asarray(ref_log, dtype))
    np.testing.assert_allclose(np.asarray(out, float), ref_exp, atol=tol, rtol=tol)
    # affine structure exact: last row 0 for the log, 0 0 0 1 for the exponential
    np.testing.assert_array_equal(np.asarray(log)[:, 3], 0.0)
    last = np.broadcast_to([0.0, 0.0, 0.0, 1.0], (len(m), 4))
    np.testing.assert_array_equal(np.asarray(out)[:, 3], last)


def test_3x3_and_large_norms(x64):
    rng = np.random.default_rng(1)
    m = _affine(rng, 16, stretch=2.0)[:, :3, :3]
    m = m[[_has_real_log(x) for x in m]]
    np.testing.assert_allclose(
        affine.logm(jnp.asarray(m)), np.stack([sl.logm(x).real for x in m]), atol=1e-10
    )
    x = 8.0 * rng.normal(size=(8, 3, 3))  # many squarings
    np.testing.assert_allclose(
        affine.expm(jnp.asarray(x)), np.stack([sl.expm(a) for a in x]), rtol=1e-10, atol=0
    )


def test_closed_form_roots_on_hard_spectra(dtype):
    """The 3×3 square roots come in closed form from the eigenvalues (affine._sqrtm_eig3):
    scipy's logarithm on the spectra where that could go wrong: rotations near a half turn
    (a pair 2δ apart; float64 down to δ = 1e-3, float32 at δ = 0.1), repeated
    eigenvalues (uniform scales, an SPD stretch (2, 2, 5)), and a nearly defective cluster
    ``s(I + N) + 1e-9 E`` (``N`` nilpotent: eigenvalues off by eps^(1/3)), as 3×3 and as
    affine 4×4 input."""
    rng = np.random.default_rng(4)
    axes = unit(rng.normal(size=(6, 3)))
    f64 = _name(dtype) == "float64"
    deltas = (1e-1, 1e-2, 1e-3) if f64 else (1e-1,)
    frame = Rotation.random(4, random_state=7).as_matrix()
    nil = 0.3 * np.triu(rng.normal(size=(4, 3, 3)), 1)
    parts = [Rotation.from_rotvec((np.pi - d) * axes).as_matrix() * 1.5 for d in deltas]
    parts += [
        np.stack([0.2 * np.eye(3), 7.0 * np.eye(3)]),
        frame @ np.diag([2.0, 2.0, 5.0]) @ frame.transpose(0, 2, 1),
        3.0 * (np.eye(3) + nil) + 1e-9 * rng.normal(size=(4, 3, 3)),
        Rotation.from_rotvec([0.0, 2.5, 0.0]).as_matrix() @ (np.eye(3) + nil),
    ]
    m3 = np.concatenate(parts)
    m4 = np.zeros((len(m3), 4, 4))
    m4[:, :3, :3], m4[:, :3, 3], m4[:, 3, 3] = m3, rng.normal(size=(len(m3), 3)), 1.0
    # near a half turn the logarithm's condition number is about 1/δ: within 100 eps/δ
    # (Denman–Beavers roots, and the closed form without its plane and Newton step, left
    # 1.2e-11 and 2.1e-10 at δ = 1e-3 in float64, measured)
    eps = float(jnp.finfo(dtype).eps)
    tol = np.full(len(m3), TOL[_name(dtype)])
    tol[: 6 * len(deltas)] = np.minimum(TOL[_name(dtype)], 100 * eps / np.repeat(deltas, 6))
    for m in (m3, m4):
        x = np.asarray(m, dtype)
        want = np.stack([sl.logm(a).real for a in x.astype(float)])
        log, ok = affine.logm(jnp.asarray(x), return_ok=True)
        assert bool(np.all(ok))
        scale = np.maximum(1.0, np.max(np.abs(want), axis=(1, 2)))
        err = np.max(np.abs(np.asarray(log, float) - want), axis=(1, 2))
        np.testing.assert_array_less(err, tol * scale)


def test_general_4x4_mixed_batches_and_chunks(transforms, dtype, monkeypatch):
    """A batch of affine transforms takes the block form (3×3 roots carrying the
    translation), any other batch the dense 4×4 iteration: both match scipy, agree with
    each other on the affine entries of a mixed batch (whose last rows stay exact)."""
    tol = TOL[_name(dtype)]
    aff = transforms[:5]
    general = aff.copy()
    general[:, 3, :3] = 0.1 * np.random.default_rng(11).normal(size=(5, 3))
    general = general[[_has_real_log(x) for x in general]]
    mixed = np.concatenate([aff, general])  # 8 or fewer: one bucket shape
    log, ok = affine.logm(jnp.asarray(mixed, dtype), return_ok=True)
    assert bool(np.all(ok))
    ref = np.stack([sl.logm(x).real for x in mixed])
    np.testing.assert_allclose(np.asarray(log, float), ref, atol=10 * tol, rtol=0)
    alone = affine.logm(jnp.asarray(aff, dtype))
    np.testing.assert_allclose(np.asarray(log)[:5], np.asarray(alone), atol=10 * tol, rtol=0)
    np.testing.assert_array_equal(np.asarray(log)[:5, 3], 0.0)
    out = affine.expm(log)
    np.testing.assert_allclose(np.asarray(out, float), mixed, atol=10 * tol, rtol=10 * tol)
    np.testing.assert_array_equal(np.asarray(out)[:5, 3], [[0.0, 0.0, 0.0, 1.0]] * 5)


def test_eager_calls_compile_the_branch_they_take(transforms, x64):
    """On concrete input the affine or dense form is read on the host and only that branch
    is compiled; the result is the one of the program that decides by ``lax.cond`` (as
    under ``jit``), for affine, general and mixed batches."""
    aff = jnp.asarray(transforms[:8])
    general = aff.at[:, 3, :3].set(0.05)
    mixed = jnp.concatenate([aff[:4], general[4:]])
    assert affine._form((aff,), (2,), 1.0) == "affine"
    assert affine._form((aff, general), (2, 2), 1.0) == "dense"
    assert affine._form((mixed,), (2,), 1.0) == "dense"
    assert affine._form((jnp.zeros((2, 4, 4)),), (2,), 0.0) == "affine"
    assert affine._form((aff[:, :3, :3],), (2,), 1.0) is None
    # a batch of several chunks: uniform batches still read, a mixed one left to the cond
    assert affine._form((mixed,), (2,), 1.0, chunked=True) is None
    assert affine._form((general,), (2,), 1.0, chunked=True) == "dense"
    assert affine._form((aff,), (2,), 1.0, chunked=True) == "affine"
    assert "case" not in affine._logm_jit.lower(aff, form="affine").as_text()
    assert "case" in affine._logm_jit.lower(aff).as_text()
    for m in (aff, general, mixed):
        want, ok = affine._logm_jit(m)  # form=None: the program's own cond
        np.testing.assert_allclose(affine.logm(m), want, atol=1e-12)
        assert bool(np.all(ok))
        np.testing.assert_allclose(affine.expm(want), affine._expm_jit(want), atol=1e-12)


def test_batches_split_into_chunks(monkeypatch):
    """Above ``_CHUNK`` matrices the batch runs in equal chunks (padded): the result,
    matrices and per-matrix values, is the unsplit one, in the batch's shape."""
    from rotjax._matrix import _mm, _norm1

    def kernel(a):
        return _mm(a, a, True), _norm1(a, True)

    x = jnp.asarray(np.random.default_rng(12).normal(size=(2, 5, 3, 3)), jnp.float32)
    sq, norm = affine._batched(kernel, x, 1.0)
    monkeypatch.setattr(affine, "_CHUNK", 4)  # 10 matrices: 3 chunks of 4, 2 padding
    sq4, norm4 = affine._batched(kernel, x, 1.0)
    assert sq4.shape == (2, 5, 3, 3) and norm4.shape == (2, 5)
    np.testing.assert_allclose(np.asarray(sq4), np.asarray(x @ x), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(sq4), np.asarray(sq), rtol=1e-6, atol=0)
    np.testing.assert_allclose(np.asarray(norm4), np.asarray(norm), rtol=1e-6, atol=0)
    expect = np.max(np.sum(np.abs(np.asarray(x)), axis=-2), axis=-1)
    np.testing.assert_allclose(np.asarray(norm4), expect, rtol=1e-6)


def test_rotations_log_is_hat_of_rotvec(dtype):
    """On rotations the principal log is ``hat(θ n)`` for θ < π, including near 0 (exactly
    0: the zero matrix) and near π; within ``eps^{1/4}`` of π it is flagged (module
    docstring), and at π − 1e-3 in float64 still accurate (error ~ eps/δ)."""
    rng = np.random.default_rng(2)
    axes = unit(rng.normal(size=(9, 3)))
    near = 1e-3 if dtype == jnp.float64 else 0.05
    angles = np.array([0.0, 1e-7, 1e-3, 1.0, 2.5, np.pi - near, np.pi - 1e-5, np.pi - 1e-7,
                       np.pi])
    r = Rotation.from_rotvec(axes * angles[:, None]).as_matrix()
    log, ok = affine.logm(jnp.asarray(r, dtype), return_ok=True)
    np.testing.assert_array_equal(np.asarray(ok), [True] * 6 + [False] * 3)
    expect = np.asarray(rj.hat(jnp.asarray(axes * angles[:, None])))
    # near π the logarithm's condition number grows like 1/(π − θ)
    tol = np.array([1, 1, 1, 1, 1, 1e3])[:, None, None] * TOL[_name(dtype)]
    assert np.all(np.abs(np.asarray(log, float)[:6] - expect[:6]) <= tol)
    np.testing.assert_array_equal(np.asarray(log)[6:], 0.0)


def test_add_is_the_product_for_commuting_inputs(dtype):
    """Rotations about one axis with uniform scales commute: ``a ⊕ b = a b``."""
    a = 1.3 * Rotation.from_rotvec([0.0, 0.0, 0.7]).as_matrix()
    b = 0.6 * Rotation.from_rotvec([0.0, 0.0, 1.9]).as_matrix()
    out = affine.add(jnp.asarray(a, dtype), jnp.asarray(b, dtype))
    np.testing.assert_allclose(np.asarray(out, float), a @ b, atol=10 * TOL[_name(dtype)])
    # and it is commutative where the product is not
    c = Rotation.from_rotvec([1.0, 0.0, 0.0]).as_matrix()
    ab = affine.add(jnp.asarray(a, dtype), jnp.asarray(c, dtype))
    ba = affine.add(jnp.asarray(c, dtype), jnp.asarray(a, dtype))
    np.testing.assert_allclose(ab, ba, atol=10 * TOL[_name(dtype)])
    assert np.abs(a @ c - c @ a).max() > 0.1


def test_scale_of_a_rotation_scales_its_angle(dtype):
    rng = np.random.default_rng(3)
    axes = unit(rng.normal(size=(5, 3)))
    theta = np.array([0.3, 1.0, 2.0, 2.9, 3.1])
    lam = np.array([0.5, -1.5, 1.4, 0.3, -0.9])  # |λθ| < π
    r = Rotation.from_rotvec(axes * theta[:, None]).as_matrix()
    out = affine.scale(jnp.asarray(lam, dtype), jnp.asarray(r, dtype))
    expect = Rotation.from_rotvec(axes * (lam * theta)[:, None]).as_matrix()
    np.testing.assert_allclose(np.asarray(out, float), expect, atol=100 * TOL[_name(dtype)])


def test_scale_composes(transforms, x64):
    """``λ ⊙ (μ ⊙ A) = (λμ) ⊙ A`` while ``μ log A`` stays on the principal branch (small
    ``|μ|``)."""
    a = jnp.asarray(transforms[:16])
    lam, mu = 1.7, 0.4
    lhs = affine.scale(lam, affine.scale(mu, a))
    rhs = affine.scale(lam * mu, a)
    np.testing.assert_allclose(lhs, rhs, atol=1e-10)


def test_combine_and_lerp(transforms, dtype):
    m = jnp.asarray(transforms[:12].reshape(4, 3, 4, 4), dtype)
    w = jnp.asarray([[0.2, 0.5, 0.3]] * 4, dtype)
    out, ok = affine.combine(m, w, return_ok=True)
    assert out.shape == (4, 4, 4) and ok.shape == (4,) and bool(np.all(ok))
    logs = [[sl.logm(np.asarray(x, float)).real for x in row] for row in m]
    expect = [sl.expm(sum(wi * li for wi, li in zip(np.asarray(w[i], float), logs[i],
                                                     strict=True))) for i in range(4)]
    np.testing.assert_allclose(np.asarray(out, float), np.stack(expect),
                               atol=50 * TOL[_name(dtype)])
    # the sequence along another axis
    out2 = affine.combine(jnp.moveaxis(m, 1, 0), w.T, axis=0)
    np.testing.assert_allclose(out2, out, atol=10 * TOL[_name(dtype)])
    # lerp is combine with weights 1 − t, t; the end points are the inputs
    t = jnp.asarray([0.0, 0.25, 0.5, 1.0], dtype)
    le = affine.lerp(m[:, 0], m[:, 1], t)
    co = affine.combine(m[:, :2], jnp.stack([1 - t, t], -1))
    np.testing.assert_allclose(le, co, atol=10 * TOL[_name(dtype)])
    np.testing.assert_allclose(le[0], m[0, 0], atol=50 * TOL[_name(dtype)])
    np.testing.assert_allclose(le[3], m[3, 1], atol=50 * TOL[_name(dtype)])


def test_lerp_on_rotations_is_expmap_interpolation(dtype):
    """The seed's §3: on pure rotations Alexa's lerp *is* exponential-map interpolation
    with the principal logs, no neighbourhood handling (:func:`rotjax.log_lerp`,
    ``neighborhood="none"``)."""
    q = rj.random(jax.random.key(4), (32, 2), dtype)
    t = jnp.linspace(0.0, 1.0, 32, dtype=dtype)
    r = rj.as_matrix(q)
    alexa, ok = affine.lerp(r[:, 0], r[:, 1], t, return_ok=True)
    # ok except for keys within eps^(1/4) of a half turn (float32: 0.019 rad)
    far = np.all(np.asarray(rj.angle(q)) < np.pi - 0.05, axis=-1)
    assert far.sum() >= 20 and np.all(np.asarray(ok)[far])
    expmap = rj.as_matrix(rj.log_lerp(q[:, 0], q[:, 1], t, neighborhood="none"))
    np.testing.assert_allclose(np.asarray(alexa, float)[far], np.asarray(expmap, float)[far],
                               atol=100 * TOL[_name(dtype)])


def test_flags_where_no_real_principal_log_exists(dtype):
    bad = np.stack(
        [
            np.diag([-1.0, 1.0, 1.0]),  # reflection
            Rotation.from_rotvec([np.pi, 0.0, 0.0]).as_matrix(),  # half turn
            Rotation.from_rotvec(np.pi * unit(np.array([1.0, 2.0, -0.5]))).as_matrix(),
            np.diag([-1.0, -2.0, 1.0]),  # a stretch flipping two axes
            np.zeros((3, 3)),  # singular
            np.diag([1.0, 2.0, 0.5]),  # fine, for contrast
        ]
    )
    log, ok = affine.logm(jnp.asarray(bad, dtype), return_ok=True)
    np.testing.assert_array_equal(np.asarray(ok), [False] * 5 + [True])
    assert np.all(np.isfinite(np.asarray(log)))
    np.testing.assert_array_equal(np.asarray(log)[:5], 0.0)
    out, ok2 = affine.lerp(jnp.asarray(bad[:5], dtype), jnp.asarray(bad[5], dtype), 0.5,
                           return_ok=True)
    assert not np.any(ok2) and np.all(np.isfinite(np.asarray(out)))


def test_hawkins_grimm_keys(x64):
    """Rotations by π/2…π with non-uniform stretch (where Alexa's iteration failed for
    Hawkins and Grimm): ok exactly where a real principal log exists, and scipy's there."""
    rng = np.random.default_rng(5)
    n = 200
    angle = rng.uniform(np.pi / 2, np.pi, n)
    r = Rotation.from_rotvec(unit(rng.normal(size=(n, 3))) * angle[:, None]).as_matrix()
    q = Rotation.random(n, random_state=6).as_matrix()
    s = q @ (np.exp(rng.uniform(-1.5, 1.5, (n, 3)))[:, :, None] * np.swapaxes(q, -1, -2))
    m = r @ s
    exists = np.array([_has_real_log(x) for x in m])
    assert 0 < exists.sum() < n
    log, ok = affine.logm(jnp.asarray(m), return_ok=True)
    np.testing.assert_array_equal(np.asarray(ok), exists)
    ref = np.stack([sl.logm(x).real for x in m[exists]])
    np.testing.assert_allclose(np.asarray(log)[exists], ref, atol=1e-8)


# ------------------------------------------------------------------- derivatives


def _fd(f, x, h=1e-6):
    f = jax.jit(f)  # one compile for the 2·size evaluations
    x = np.asarray(x, float)
    out = []
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        e = e.reshape(x.shape)
        hi, lo = np.asarray(f(jnp.asarray(x + e))), np.asarray(f(jnp.asarray(x - e)))
        out.append((hi - lo) / (2 * h))
    return np.stack(out, -1).reshape(np.shape(f(jnp.asarray(x))) + x.shape)


def test_gradients_against_finite_differences(transforms, x64, debug_nans):
    m0, m1 = jnp.asarray(transforms[0]), jnp.asarray(transforms[1])
    c = jnp.asarray(np.random.default_rng(7).normal(size=(4, 4)))

    def loss_lerp(m):
        return jnp.sum(c * affine.lerp(m, m1, 0.3))

    g = jax.jit(jax.grad(loss_lerp))(m0)
    np.testing.assert_allclose(g, _fd(loss_lerp, m0), atol=1e-6)
    ms = jnp.asarray(transforms[:3])

    def loss_combine(w):
        return jnp.sum(c * affine.combine(ms, w))

    w = jnp.asarray([0.2, 0.5, 0.3])
    np.testing.assert_allclose(jax.jit(jax.grad(loss_combine))(w), _fd(loss_combine, w),
                               atol=1e-6)
    # jacfwd and jacrev agree, for logm and expm
    jf = jax.jit(jax.jacfwd(affine.logm))(m0)
    jr = jax.jit(jax.jacrev(affine.logm))(m0)
    np.testing.assert_allclose(jf, jr, atol=1e-9)
    np.testing.assert_allclose(jf, _fd(affine.logm, m0), atol=1e-6)
    x = affine.logm(m0)
    np.testing.assert_allclose(jax.jit(jax.jacrev(affine.expm))(x), _fd(affine.expm, x),
                               atol=1e-6)


def test_derivatives_finite_at_identity_and_failures(dtype, debug_nans):
    eye = jnp.eye(4, dtype=dtype)
    near = eye.at[0, 1].add(1e-6)
    half = jnp.asarray(Rotation.from_rotvec([np.pi, 0, 0]).as_matrix(), dtype)
    for m in (eye, near):
        for jac in (jax.jacfwd, jax.jacrev):
            j = jac(affine.logm)(m)
            assert np.all(np.isfinite(np.asarray(j)))
            # at the identity the Fréchet derivative of log is the identity map
            np.testing.assert_allclose(
                np.asarray(j, float).reshape(16, 16), np.eye(16), atol=1e-3
            )
    assert np.all(np.isfinite(np.asarray(jax.jacrev(affine.logm)(half))))
    assert np.all(np.isfinite(np.asarray(jax.grad(lambda x: jnp.sum(affine.expm(x)))(eye))))


def test_hessians_against_finite_differences(x64, debug_nans):
    """Second derivatives (``jax.hessian``: forward over reverse) of scalar losses of
    ``logm`` and ``expm``, against finite differences of their gradients, near the
    identity and at a rotation by 3 rad."""
    rng = np.random.default_rng(9)
    c = jnp.asarray(rng.normal(size=(3, 3)))
    points = [np.eye(3) + 0.2 * rng.normal(size=(3, 3)),
              Rotation.from_rotvec([0.0, 3.0, 0.0]).as_matrix()]
    for fn in (affine.logm, affine.expm):
        def loss(x, fn=fn):
            return jnp.sum(c * fn(x))

        for m in points:
            m = jnp.asarray(m)
            h = np.asarray(jax.jit(jax.hessian(loss))(m)).reshape(9, 9)
            fd = _fd(jax.grad(loss), m, h=1e-5).reshape(9, 9)
            np.testing.assert_allclose(h, fd, atol=1e-7)


# --------------------------------------------------------------------- polar


def test_polar_round_trip(transforms, dtype):
    m = jnp.asarray(transforms, dtype)
    q, s, t = affine.polar(m)
    tol = 10 * TOL[_name(dtype)]
    np.testing.assert_allclose(affine.from_polar(q, s, t), m, atol=tol)
    np.testing.assert_allclose(np.asarray(s), np.swapaxes(np.asarray(s), -1, -2), atol=tol)
    assert np.all(np.linalg.eigvalsh(np.asarray(s, float)) > 0)
    np.testing.assert_allclose(np.asarray(jnp.linalg.norm(q, axis=-1)), 1.0, atol=tol)
    q3, s3, t3 = affine.polar(m[:, :3, :3])
    np.testing.assert_array_equal(np.asarray(t3), 0.0)
    np.testing.assert_allclose(affine.from_polar(q3, s3), m[:, :3, :3], atol=tol)
    # a pure rotation: stretch I
    r = rj.as_matrix(rj.random(jax.random.key(8), (4,), dtype))
    _, s_r, _ = affine.polar(r)
    np.testing.assert_allclose(s_r, jnp.broadcast_to(jnp.eye(3, dtype=dtype), (4, 3, 3)),
                               atol=tol)


def test_decomposed_interpolation(transforms, dtype):
    m = jnp.asarray(transforms[:8], dtype)
    m0, m1 = m[:4], m[4:]
    t = jnp.asarray([0.0, 0.3, 0.7, 1.0], dtype)
    out = affine.decomposed_lerp(m0, m1, t)
    tol = 50 * TOL[_name(dtype)]
    np.testing.assert_allclose(out[0], m0[0], atol=tol)
    np.testing.assert_allclose(out[3], m1[3], atol=tol)
    q0, _, t0 = affine.polar(m0)
    q1, _, t1 = affine.polar(m1)
    q, _, tr = affine.polar(out)
    np.testing.assert_allclose(
        rj.distance(q, rj.slerp(q0, q1, t)), 0.0, atol=tol
    )
    np.testing.assert_allclose(tr, (1 - t)[:, None] * t0 + t[:, None] * t1, atol=tol)
    # decomposed_combine with one weight 1 gives that transform back
    stack = jnp.stack([m0, m1], axis=1)
    w = jnp.asarray([[1.0, 0.0]] * 4, dtype)
    np.testing.assert_allclose(affine.decomposed_combine(stack, w), m0, atol=tol)


# -------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: affine.logm(jnp.ones((3, 4))), "m: expected square"),
        (lambda: affine.expm(jnp.ones((5, 5))), "x: expected 3×3 or 4×4"),
        (lambda: affine.logm(jnp.full((3, 3), jnp.nan)), "m: expected finite"),
        (lambda: affine.add(jnp.eye(3), jnp.eye(4)), "a and b"),
        (lambda: affine.combine(jnp.ones((2, 3, 3)), jnp.ones(3)), "weights"),
        (lambda: affine.combine(jnp.eye(3), jnp.ones(1)), "ms: expected shape"),
        (lambda: affine.polar(jnp.diag(jnp.asarray([-1.0, 1.0, 1.0]))), "positive determinant"),
        (lambda: affine.from_polar(jnp.ones(4), jnp.ones((2, 2))), "stretch"),
        (lambda: affine.logm("a"), "m"),
    ],
)
def test_bad_input(call, match):
    with pytest.raises((ValueError, TypeError), match=match):
        call()
