"""The metric's path loss (rmpcli/learn/path.py) against independent answers: the engine's potential
gradient and finite differences of Φ, brute-force point-to-segment distances, Euler rollouts of the
engine's field in float64, and a fine-tune that must bring rollouts closer to their demos."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rmpcli.engine.metric import MetricPack
from rmpcli.learn.metric import CholeskyMetric, Training, direction_objective, fit_metric, metric_to_arrays
from rmpcli.learn.path import PathSettings, fine_tune, potential_grad, segment_distance, shoot, window_starts
from rmpcli.learn.potential import Potential


def _potential(seed: int = 0) -> Potential:
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, 40)
    centers = np.stack([np.cos(2.5 * s), np.sin(2.5 * s), 0.3 * s], 1) * 0.5
    centers -= centers[-1]
    biases = np.linspace(0.8, 0.0, 40) + rng.uniform(0, 0.01, 40)
    return Potential(centers, np.maximum.accumulate(biases[::-1])[::-1], sigma=0.05, eta=40.0,
                     tilt=rng.normal(0, 1e-3, 3))


def _t(a) -> torch.Tensor:
    return torch.as_tensor(np.asarray(a), dtype=torch.float64)


def test_potential_grad_matches_the_engine_and_finite_differences():
    pot = _potential()
    rng = np.random.default_rng(1)
    x = pot.centers[rng.integers(0, 40, 64)] + rng.normal(0, 0.05, (64, 3))
    g = potential_grad(_t(x), _t(pot.centers), _t(pot.biases), _t(pot.tilt), pot.sigma, pot.eta).numpy()
    np.testing.assert_allclose(g, pot.grad(x), atol=1e-7)
    h = 1e-6
    fd = np.stack([(pot.value(x + h * e) - pot.value(x - h * e)) / (2 * h) for e in np.eye(3)], 1)
    np.testing.assert_allclose(g, fd, atol=1e-6)
    # at a centre exactly: finite, and its derivative in x too (float32 used to give 0/0 there)
    xc = torch.tensor(pot.centers[5:6], dtype=torch.float32, requires_grad=True)
    gc = potential_grad(xc, torch.as_tensor(pot.centers, dtype=torch.float32),
                        torch.as_tensor(pot.biases, dtype=torch.float32),
                        torch.as_tensor(pot.tilt, dtype=torch.float32), pot.sigma, pot.eta)
    gc.sum().backward()
    assert torch.isfinite(gc).all() and torch.isfinite(xc.grad).all()


def test_segment_distance_is_the_nearest_segment_by_brute_force():
    rng = np.random.default_rng(2)
    poly = np.cumsum(rng.normal(0, 1, (2, 12, 3)), axis=1)  # two rows' polylines
    pts = rng.normal(0, 3, (5, 2, 3))
    got = segment_distance(_t(pts), _t(poly[:, :-1]), _t(poly[:, 1:])).numpy()
    lam = np.linspace(0, 1, 20001)
    for s in range(5):
        for b in range(2):
            dense = (poly[b, :-1, None, :] + lam[None, :, None] * np.diff(poly[b], axis=0)[:, None, :]).reshape(-1, 3)
            want = np.linalg.norm(dense - pts[s, b], axis=1).min()
            assert got[s, b] == pytest.approx(want, abs=2e-4)
            assert got[s, b] <= want + 1e-12  # exact nearest point: never beyond the sampled one


def _model(dim: int = 3, seed: int = 0) -> CholeskyMetric:
    torch.manual_seed(seed)
    model = CholeskyMetric(dim, (16, 8), 1e-3, np.zeros(dim), 0.5)
    with torch.no_grad():  # a metric far from the identity, so the test sees the warp
        model.layers[-1].weight.normal_(0, 0.5)
    return model.double()


def test_shoot_is_euler_on_the_engine_field_with_the_speed_capped():
    pot, model = _potential(), _model()
    pack = MetricPack.from_arrays(model.architecture(), metric_to_arrays(model))
    starts = pot.centers[[0, 10, 20]] + 0.01
    h, n = 0.01, 15
    with torch.no_grad():
        got = shoot(model, _t(starts), lambda x: potential_grad(x, _t(pot.centers), _t(pot.biases), _t(pot.tilt),
                                                                pot.sigma, pot.eta), h, n).numpy()
    x = starts.copy()
    for k in range(n):  # the engine: M from the stored weights, ∇Φ from the numba potential, a direct solve
        f = -np.linalg.solve(pack.M(x), pot.grad(x)[..., None])[..., 0]
        x = x + h * f / np.maximum(np.linalg.norm(f, axis=1, keepdims=True), 1.0)
        np.testing.assert_allclose(got[k], x, atol=1e-5)  # the stored weights are float32


def test_window_starts_are_spread_along_each_demo():
    x = np.arange(30, dtype=float)[:, None] * np.ones((1, 2))
    starts, owner = window_starts(x, np.array([0, 10, 30]), 4)
    assert owner.tolist() == [0, 0, 0, 0, 1, 1, 1, 1]
    assert starts[:, 0].tolist() == [0, 3, 5, 8, 10, 16, 22, 28]  # never the last point (the goal)


def _arc_demos(n_demos: int = 3, n: int = 80) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quarter circles of radius 1 ± 0.05 ending at the origin, (K·n, 2), offsets, unit directions."""
    xs, us = [], []
    for r in np.linspace(0.95, 1.05, n_demos):
        a = np.linspace(0, np.pi / 2, n)
        p = np.stack([r * np.cos(a) - r * 0, r * np.sin(a)], 1)
        p = p - p[-1]
        d = np.gradient(p, axis=0)
        xs.append(p)
        us.append(d / np.linalg.norm(d, axis=1, keepdims=True))
    return np.concatenate(xs), np.arange(0, n_demos * n + 1, n), np.concatenate(us)


def test_fine_tune_brings_rollouts_closer_to_their_demos_and_keeps_m_positive_definite():
    x, off, u = _arc_demos()
    # the nominal (middle demo) as the potential's centres; a large σ makes −∇Φ cut the corner
    nominal = x[off[1]:off[2]]
    pot = Potential(nominal, np.linspace(1.6, 0, len(nominal)), sigma=0.3, eta=20.0)
    grad = pot.grad(x)
    fit = fit_metric(x, u, grad, Training(hidden=(32, 16), n_updates=150, seed=0))
    settings = PathSettings(updates=60, lr=2e-3, window=0.3, step=0.03, starts_per_demo=6, direction_weight=0.01)

    def tuned():
        model = CholeskyMetric(2, (32, 16), 1e-3, fit.model.shift.numpy(), float(fit.model.scale))
        model.load_state_dict(fit.model.state_dict())
        return model, fine_tune(model, x, off, direction_objective(model, x, u, grad, "l2"), pot, settings, 3e-5)

    model, pf = tuned()
    assert pf.n_windows == 18 and pf.n_steps == 10
    assert pf.path_error_history[-1] < 0.7 * pf.path_error_history[0], pf.path_error_history[[0, -1]]
    _, again = tuned()
    np.testing.assert_array_equal(pf.loss_history, again.loss_history)  # deterministic
    pack = MetricPack.from_arrays(model.architecture(), metric_to_arrays(model))
    grid = np.stack(np.meshgrid(np.linspace(-3, 3, 40), np.linspace(-3, 3, 40)), -1).reshape(-1, 2)
    assert np.linalg.eigvalsh(pack.M(grid)).min() > 0
