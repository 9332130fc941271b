"""The stability certificate: a correct learned leaf passes; deliberately broken ones fail."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import assert_names, metric_pack

from rmpcli.engine.metric import MetricPack
from rmpcli.engine.point import LearnedLeaf, PointRollout
from rmpcli.learn.certificate import ENERGY_RATE_LIMIT, convergence_check, energy_rate_check
from rmpcli.learn.metric import CholeskyMetric, min_eigenvalue
from rmpcli.learn.potential import Potential, spurious_minima


def _potential(biases=None) -> Potential:
    t = np.linspace(0, 1, 40)
    centers = np.stack([np.cos(2 * t) - np.cos(2.0), np.sin(3 * t) - np.sin(3.0)], 1)[::-1].copy()  # goal last
    b = np.linspace(1.0, 0.0, 40) if biases is None else biases
    return Potential(centers, b, sigma=0.1, eta=20.0)


def _metric(seed=0) -> MetricPack:
    torch.manual_seed(seed)
    m = CholeskyMetric(2, hidden=(32, 16), shift=np.zeros(2), scale=1.0).double()
    with torch.no_grad():
        for layer in m.layers:
            layer.weight.mul_(10.0)  # a strongly varying metric (eigenvalues 0.05-175 over the starts)
    return metric_pack(m)


STARTS = np.random.default_rng(0).uniform(-1.5, 1.5, (16, 2))


def test_a_correct_leaf_dissipates_energy():
    res = energy_rate_check(LearnedLeaf(_potential(), _metric(), gain=1.0, damping=3.0), STARTS)
    assert res["passed"] and res["value"] <= 1e-9 and res["n_states"] > 1000
    assert res["n_kinks"] < 0.01 * res["n_states"]  # differences straddling a ReLU kink are rare


class _NoCurvature(LearnedLeaf):
    """Broken: the curvature term ξ_M is left out of the dynamics, a = −M⁻¹k∇Φ − γẋ."""

    def accel(self, x, xd):
        M = self.metric_matrix(x)
        return -np.linalg.solve(M, self.gain * self.potential.grad(x)[..., None])[..., 0] - self.damping * xd


class _WrongGradient(LearnedLeaf):
    """Broken: the dynamics descend a bowl around (0.8, 0.8), not the energy's potential."""

    def accel(self, x, xd):
        x = np.asarray(x, dtype=np.float64)
        true_grad = self.gain * self.potential.grad(x)
        return super().accel(x, xd) + np.linalg.solve(self.metric_matrix(x), (true_grad - self.gain * (x - 0.8))[
            ..., None])[..., 0]


def test_a_leaf_without_its_curvature_term_fails():
    res = energy_rate_check(_NoCurvature(_potential(), _metric(), gain=1.0, damping=0.5), STARTS)
    assert not res["passed"] and res["value"] > ENERGY_RATE_LIMIT


def test_dynamics_that_do_not_descend_the_energy_fail():
    res = energy_rate_check(_WrongGradient(_potential(), _metric(), gain=1.0, damping=0.5), STARTS)
    assert not res["passed"]


def test_a_metric_with_a_negative_diagonal_fails_the_eigenvalue_check():
    good = _metric()

    class _NegativeDiagonal(MetricPack):
        """Broken: M = L Lᵀ − 2 I has negative diagonal entries where L is small."""

        def M(self, Y):
            return super().M(Y) - 2.0 * np.eye(2)

    bad = _NegativeDiagonal(good.w, good.layers, good.shift, good.scale, good.clamp, good.eps)
    pts = np.random.default_rng(1).uniform(-10, 10, (2000, 2))
    assert min_eigenvalue(good, pts) > 0
    assert min_eigenvalue(bad, pts) < 0


def test_a_potential_with_its_minimum_away_from_the_goal_fails():
    """Biases that fall to a minimum half-way along the nominal, then rise towards the goal."""
    b = np.abs(np.linspace(-1.0, 1.0, 40))[::-1].copy() * 0.5
    bad = _potential(b)
    good = _potential()
    goal = bad.centers[-1:].copy()
    assert float(np.linalg.norm(good.grad(goal))) < float(np.linalg.norm(bad.grad(goal)))
    starts = np.random.default_rng(2).uniform(-1.0, 1.5, (200, 2))
    kw = {"step": 0.05, "n_iter": 400, "goal_tol": 0.2}
    assert len(spurious_minima(good, starts, **kw)) == 0
    stuck = spurious_minima(bad, starts, **kw)
    assert len(stuck) > 0 and np.linalg.norm(stuck - goal, axis=1).min() > 0.2


def _scaled_metric(factor: float) -> MetricPack:
    """A constant metric factor² · I (the last layer's weights zeroed, its diagonal bias set)."""
    m = CholeskyMetric(2, hidden=(8,), eps=1e-3, shift=np.zeros(2), scale=1.0).double()
    with torch.no_grad():
        m.layers[-1].weight.zero_()
        m.layers[-1].bias.zero_()
        m.layers[-1].bias[:2] = factor - 1e-3
    return metric_pack(m)


def test_a_leaf_that_crawls_passes_the_energy_check_and_fails_the_convergence_check():
    """M = 1e6 I: −M⁻¹∇Φ is a millionth of ∇Φ, so the state barely moves, yet energy falls as it should."""
    s = np.linspace(1.0, 0.0, 30)[:, None]
    pot = Potential(s * np.array([[1.0, 0.5]]), s[:, 0].copy(), sigma=0.1, eta=20.0)  # a line into the origin
    starts = pot.centers[[0, 10]]
    horizon = np.array([20.0, 20.0])  # s
    crawl = LearnedLeaf(pot, _scaled_metric(1e3), gain=1.0, damping=3.0)
    assert energy_rate_check(crawl, starts)["passed"]
    ro = crawl.rollout(starts, dt=0.01, n_steps=2000)
    res = convergence_check(ro, horizon, tolerance=0.02)
    start_dist = float(np.linalg.norm(starts, axis=1).max())
    assert not res["passed"] and res["n_converged"] == 0 and res["value"] == pytest.approx(start_dist, rel=1e-3)
    good = LearnedLeaf(pot, _scaled_metric(1.0), gain=1.0, damping=3.0)
    res = convergence_check(good.rollout(starts, dt=0.01, n_steps=2000), horizon, tolerance=0.02)
    assert res["passed"] and res["n_converged"] == 2 and res["value"] < 0.02


def test_convergence_is_read_at_each_rollouts_own_horizon():
    t = np.arange(11) * 0.1  # s
    x = np.zeros((11, 2, 1))
    x[:, 0, 0] = np.maximum(0.0, 1.0 - 2 * t)  # at the goal from t = 0.5
    x[:, 1, 0] = np.maximum(0.0, 1.0 - t)  # at the goal only at t = 1.0
    x[9:, 0, 0] = np.nan  # an unfinished tail is skipped
    ro = PointRollout(t, x, np.zeros_like(x), np.zeros((11, 2)), ["timeout", "timeout"])
    res = convergence_check(ro, np.array([1.0, 0.7]), tolerance=0.05)
    assert res["value"] == pytest.approx(0.3) and res["n_converged"] == 1 and not res["passed"]
    assert convergence_check(ro, np.array([1.0, 1.0]), tolerance=0.05)["passed"]


def test_a_collapsed_metric_fails_the_flow_gain_check_that_the_energy_check_passes():
    """M = 16 I gives ‖M⁻¹∇Φ‖ / ‖∇Φ‖ = 1/16 at every point (the exact answer), below the limit; the identity
    gives 1; a varying metric gives the median of the per-point ratios, computed here by a direct solve."""
    from rmpcli.learn.certificate import FLOW_GAIN_LIMIT, flow_gain_check

    pot = _potential()
    x = pot.centers[:-1] + 0.01
    collapsed = flow_gain_check(pot, _scaled_metric(4.0), x)
    assert collapsed["value"] == pytest.approx(1 / 16, rel=1e-6) and not collapsed["passed"]
    assert flow_gain_check(pot, _scaled_metric(1.5), x)["passed"]  # 1/2.25 = 0.44 > 0.3
    assert collapsed["limit"] == FLOW_GAIN_LIMIT and collapsed["n_points"] == len(x)
    assert energy_rate_check(LearnedLeaf(pot, _scaled_metric(4.0), gain=1.0, damping=3.0), STARTS)["passed"]
    assert flow_gain_check(pot, None, x)["value"] == 1.0
    assert flow_gain_check(pot, _scaled_metric(1.0), x)["value"] == pytest.approx(1.0, rel=1e-5)
    met = _metric(1)
    g = pot.grad(x)
    ratios = [np.linalg.norm(np.linalg.solve(met.M(xi[None])[0], gi)) / np.linalg.norm(gi)
              for xi, gi in zip(x, g, strict=True)]
    assert flow_gain_check(pot, met, x)["value"] == pytest.approx(float(np.median(ratios)), rel=1e-9)


def test_build_tree_refuses_a_failed_stability_certificate_and_keeps_a_failed_advisory_check(caplog):
    from rmpcli.errors import FitError
    from rmpcli.io import Artifact
    from rmpcli.learn.stored import leaf_certificate

    ok = {"value": 0.0, "limit": 1e-6, "passed": True}
    pot = Artifact("potential", 1, {"certificate": {"g": {"spurious_minima": ok}}})
    slow = {"value": 0.2, "limit": 0.3, "passed": False, "advisory": True}
    met = Artifact("metric", 1, {"certificate": {"g": {"energy_rate": ok, "flow_gain": slow}}})
    cert = leaf_certificate(pot, met, "g", "tree.leaves.g")
    assert cert["metric_flow_gain"] == slow
    warned = [r.getMessage() for r in caplog.records if "metric_flow_gain" in r.getMessage()]
    assert len(warned) == 1 and assert_names(warned[0], "tree.leaves.g", "0.2", "0.3")  # the leaf, value, limit
    met.attrs["certificate"]["g"]["energy_rate"] = {"value": 0.1, "limit": 1e-6, "passed": False}
    with pytest.raises(FitError) as exc:
        leaf_certificate(pot, met, "g", "tree.leaves.g")
    assert_names(exc.value, "tree.leaves.g", "metric_energy_rate", "0.1", "--allow-uncertified")
    kept = leaf_certificate(pot, met, "g", "tree.leaves.g", allow_uncertified=True)
    assert kept["metric_energy_rate"]["value"] == 0.1


def test_tracking_compares_the_leaf_alone_with_its_potential_alone_on_each_demo():
    """Rollouts equal to their demos score 0; ones shifted off the demos' plane by a constant score that distance
    per point (the exact DTW of two equally resampled paths a constant normal offset apart)."""
    from rmpcli.learn.certificate import TRACKING_LIMIT, tracking_check

    s = np.linspace(0.0, 1.0, 300)
    demos = [np.stack([1.0 - s, 0.2 * np.sin(np.pi * s) * k, 0 * s], 1) for k in (1, 2)]

    def ro(shift):
        x = np.stack(demos, 1) + np.asarray(shift)
        return PointRollout(t=np.arange(300) * 0.01, x=x, xd=np.zeros_like(x), energy=np.full((300, 2), np.nan),
                            stop_reason=["timeout", "timeout"])

    good = tracking_check(ro([0.0, 0.0, 0.0]), ro([0.0, 0.0, 0.02]), demos)
    assert good["learned"] == pytest.approx(0.0, abs=1e-12) and good["identity"] == pytest.approx(0.02, rel=1e-6)
    assert good["passed"] and good["advisory"] and good["limit"] == TRACKING_LIMIT
    bad = tracking_check(ro([0.0, 0.0, 0.02]), ro([0.0, 0.0, 0.01]), demos)
    assert bad["value"] == pytest.approx(2.0, rel=1e-6) and not bad["passed"]
