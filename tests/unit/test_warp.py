"""The residual warp ψ(y) = y + δ(y) of a learned leaf (rmpcli.engine.warp, rmpcli.learn.warp).

Independent answers: the Jacobian and the curvature term against central differences of ψ
itself; the inverse against ψ; the certificate's sampled Lipschitz constant against the closed-form
one of a single Gaussian bump (|w|/(ℓ√e)); the fit against the displacements it was asked for;
the warped tree's pullback against an assembly from finite differences of the composed task map.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from helpers import assert_energy_falls_along_rk4, assert_names

from rmpcli.bench.synthetic import READY_Q, synthetic_policy
from rmpcli.engine.leaves import learned_row
from rmpcli.engine.warp import apply, displacement_batch, inverse, max_slope, warp_into
from rmpcli.learn.warp import LIP_LIMIT, certify, fit_warp


def _random_warp(rng, K=12, ell=0.08, scale=0.01):
    return rng.normal(size=(K, 3)) * 0.1, rng.normal(size=(K, 3)) * scale, ell


@pytest.mark.parametrize("seed", range(4))
def test_the_warped_map_its_jacobian_and_curvature_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    C, W, ell = _random_warp(rng)
    y, yd, a = rng.normal(size=3) * 0.1, rng.normal(size=3), rng.normal(size=3)
    n = 7
    J, hh = rng.normal(size=(3, n)), rng.normal(size=3)
    y1, yd1, J1, hh1 = y.copy(), yd.copy(), J.copy(), hh.copy()
    warp_into(y1, yd1, J1, hh1, C, W, ell)
    np.testing.assert_allclose(y1, apply(y, C, W, ell)[0], atol=1e-15)
    h = 1e-6
    Jpsi = np.stack([(apply(y + h * e, C, W, ell)[0] - apply(y - h * e, C, W, ell)[0]) / (2 * h) for e in np.eye(3)],
                    1)
    np.testing.assert_allclose(J1, Jpsi @ J, atol=1e-8)
    np.testing.assert_allclose(yd1, Jpsi @ yd, atol=1e-8)
    # d²/dt² ψ(y(t)) along y(t) = y + t ẏ + t²/2 a is J_ψ a + ẏᵀ∇²ψẏ: with hh = a the kernel gives it
    h2 = 1e-4

    def path(t):
        return apply(y + t * yd + 0.5 * t * t * a, C, W, ell)[0]
    fd = (path(h2) - 2 * path(0.0) + path(-h2)) / h2**2
    y2, yd2, J2, hh2 = y.copy(), yd.copy(), J.copy(), a.copy()
    warp_into(y2, yd2, J2, hh2, C, W, ell)
    np.testing.assert_allclose(hh2, fd, atol=1e-5 * (1 + np.abs(fd).max()))


def test_the_inverse_undoes_the_warp_and_refuses_a_warp_that_is_not_a_contraction():
    rng = np.random.default_rng(5)
    C, W, ell = _random_warp(rng)
    assert max_slope(rng.normal(size=(2000, 3)) * 0.15, C, W, ell) < 0.5
    Y = rng.normal(size=(50, 3)) * 0.15
    np.testing.assert_allclose(inverse(apply(Y, C, W, ell), C, W, ell), Y, atol=1e-11)
    with pytest.raises(ValueError) as exc:
        inverse(Y, C[:1], np.full((1, 3), 5.0), 0.05, max_iter=50)
    assert_names(exc.value, re.compile(r"\b50\b"), "contraction")  # the iterations spent, and why


def test_the_certificate_finds_the_closed_form_slope_of_one_bump():
    ell, w = 0.05, np.array([[0.02, -0.01, 0.015]])
    C = np.zeros((1, 3))
    exact = np.linalg.norm(w) / (ell * np.sqrt(np.e))  # max_r |w| r/ℓ² e^{−r²/2ℓ²}, at r = ℓ
    cert = certify(C, w, ell, np.array([[0.1, 0.0, 0.0], [-0.1, 0.05, 0.02]]))
    assert exact * 0.97 <= cert["value"] <= exact * (1 + 1e-9)
    assert cert["passed"] == (exact < LIP_LIMIT)
    assert certify(C, w * 3.0, ell, C)["passed"] is False
    assert 3.0 * exact > LIP_LIMIT


def _crossing_demos(rng):
    """Five 0.6 m demos converging to the origin (training frame), two of which cross, and end
    offsets of up to 25 mm (recorded frame = training frame + offset)."""
    t = np.linspace(0.0, 1.0, 200)[:, None]
    paths = []
    for k in range(5):
        start = np.array([0.5, 0.3 * (k - 2) / 2, 0.1 + 0.02 * k])
        bend = np.array([0.0, 0.08 * (-1) ** k, 0.05]) * np.sin(np.pi * t)
        paths.append((1 - t) ** 1.5 * start + bend * (1 - t))
    offsets = rng.normal(size=(5, 3)) * 0.012
    return paths, offsets - offsets.mean(0)


def test_the_fit_keeps_the_goal_meets_the_starts_and_stays_invertible():
    rng = np.random.default_rng(0)
    paths, offsets = _crossing_demos(rng)
    w = fit_warp(paths, offsets, length=0.08, ramp=4.0, slope=0.3)
    C, W, ell = w.centers, w.weights, w.length
    d0, _ = displacement_batch(np.zeros((1, 3)), C, W, ell)
    assert np.abs(d0).max() < 1e-7  # δ(0) = 0: the goal is where it was
    starts = np.stack([p[0] + offsets[k] for k, p in enumerate(paths)])
    got = apply(starts, C, W, ell)
    want = np.stack([p[0] for p in paths])  # each recorded start lands on its training start
    assert np.linalg.norm(got - want, axis=1).max() < 0.25 * np.linalg.norm(offsets, axis=1).max()
    assert w.info["certificate"]["passed"]
    # a dense random check beyond the certificate's grid agrees it is a contraction
    pts = np.concatenate(paths) + rng.normal(0.0, 0.05, (len(paths) * 200, 3))
    assert max_slope(pts, C, W, ell) < 1.0
    # so the recorded starts come back from the training ones
    np.testing.assert_allclose(inverse(got, C, W, ell), starts, atol=1e-9)


def test_a_steeper_request_is_refitted_until_it_is_certified():
    rng = np.random.default_rng(1)
    paths, offsets = _crossing_demos(rng)
    w = fit_warp(paths, offsets * 6.0, length=0.04, ramp=8.0, slope=0.95)  # offsets of ~15 cm ending abruptly
    assert w.info["certificate"]["passed"]
    assert w.info["slope_bound"] < 0.95


@pytest.fixture(scope="module")
def warped():
    return synthetic_policy(warp=True)


def test_a_warped_learned_leaf_pulls_back_like_its_composed_task_map(warped):
    rng = np.random.default_rng(3)
    q = np.asarray(READY_Q) + rng.normal(0, 0.2, (6, 7))
    qd = rng.normal(0, 0.5, (6, 7))
    pol = warped
    chain = pol.model.chain
    T = pol.object_pose[0]
    a = pol.program.arrays
    g0 = pol.program.leaf_index["finger_left"]
    li, lf = a[3][g0], a[4][g0]
    kp, c0, nc, l0, nl, _, k0, nk = li
    C, W, ell = a[27][k0:k0 + nk], a[28][k0:k0 + nk], lf[10]
    assert nk > 0

    def ymap(qq):  # ψ(Rᵀ(x − t) − shift), ψ by rmpcli.engine.warp.apply (not the kernel under test)
        return apply((chain.forward(qq)[0][:, kp] - T[:3, 3]) @ T[:3, :3] - lf[7:10], C, W, ell)
    h, h2 = 1e-6, 1e-4
    J = np.stack([(ymap(q + h * e) - ymap(q - h * e)) / (2 * h) for e in np.eye(7)], -1)
    jd = (ymap(q + h2 * qd) - 2 * ymap(q) + ymap(q - h2 * qd)) / h2**2
    y, yd = ymap(q), np.einsum("bij,bj->bi", J, qd)
    f, M = np.empty((len(q), 3)), np.empty((len(q), 3, 3))
    for b in range(len(q)):
        learned_row(y[b], yd[b], a[7][c0:c0 + nc], a[8][c0:c0 + nc], a[6][g0], lf[2], lf[3], True, a[9],
                    a[10][l0:l0 + nl], a[5][g0], lf[4], lf[5], lf[6], lf[0], lf[1], f[b], M[b])
    g = f - np.einsum("bij,bj->bi", M, jd)
    ref = (np.einsum("bij,bi->bj", J, g), np.einsum("bki,bkl,blj->bij", J, M, J))
    got = pol.root_rmp(q, qd, leaves=["finger_left"])
    for x, r in zip(got, ref, strict=True):
        np.testing.assert_allclose(x, r, rtol=1e-4, atol=1e-4 * np.abs(r).max())
    plain = synthetic_policy()  # the warp changes the leaf (the test is not vacuous)
    assert np.abs(plain.root_rmp(q, qd, leaves=["finger_left"])[0] - got[0]).max() > 1e-3 * np.abs(got[0]).max()


def test_energy_never_increases_along_rollouts_of_a_warped_tree(warped):
    rng = np.random.default_rng(4)
    q = np.clip(np.asarray(READY_Q) + rng.normal(0, 0.2, (4, 7)), warped.model.lower + 0.05,
                warped.model.upper - 0.05)
    assert_energy_falls_along_rk4(warped, q, rng.normal(0, 0.5, (4, 7)), 1e-3, 300)
