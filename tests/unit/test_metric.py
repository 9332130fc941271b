"""The Cholesky metric, its analytic Jacobian, the curvature term and the learned leaf."""

import numpy as np
import torch
from helpers import random_metric

from rmpcli.learn.metric import (
    CholeskyMetric,
    curvature,
    fit_metric,
    metric_from_arrays,
    metric_from_cholesky,
    metric_to_arrays,
    min_eigenvalue,
    solve_metric,
)
from rmpcli.learn.potential import Potential
from rmpcli.rmp.learned import LearnedLeaf
from rmpcli.sim.point import rollout


def _random_metric(m=3, seed=0):
    return random_metric(m, seed, scale=2.0, std=0.6)


def test_positive_definite_far_outside_the_data():
    net = _random_metric()
    pts = np.random.default_rng(0).normal(size=(2000, 3)) * 1e4
    assert min_eigenvalue(net, pts) > 0


def test_analytic_jacobian_matches_autograd():
    net = _random_metric()
    x = torch.randn(6, 3, dtype=torch.float64)
    _, dlow = net.with_jacobian(x)
    ref = torch.func.vmap(torch.func.jacrev(lambda xx: net(xx[None])[0]))(x)
    assert torch.allclose(dlow, ref, atol=1e-12)


def test_curvature_matches_finite_differences_of_the_metric():
    net = _random_metric()
    rng = np.random.default_rng(1)
    x = torch.tensor(rng.normal(size=(5, 3)))
    xd = torch.tensor(rng.normal(size=(5, 3)))
    low, dlow = net.with_jacobian(x)
    xi = curvature(low, dlow, xd)
    h = 1e-6

    def mfun(p):
        return metric_from_cholesky(net(p))

    # dM[b, i, j, k] = ∂M_ij/∂x_k by central differences (independent of the analytic Jacobian)
    dm = torch.stack([(mfun(x + h * e) - mfun(x - h * e)) / (2 * h) for e in torch.eye(3, dtype=x.dtype)], -1)
    ref = 0.5 * (torch.einsum("bijk,bj,bk->bi", dm, xd, xd) + torch.einsum("bkij,bj,bk->bi", dm, xd, xd)
                 - torch.einsum("bjki,bj,bk->bi", dm, xd, xd))
    assert torch.allclose(xi, ref, atol=1e-6, rtol=1e-6)


def test_solve_matches_a_direct_solve():
    net = _random_metric()
    x = torch.randn(4, 3, dtype=torch.float64)
    g = torch.randn(4, 3, dtype=torch.float64)
    low = net(x)
    ref = torch.linalg.solve(metric_from_cholesky(low), g[..., None])[..., 0]
    assert torch.allclose(solve_metric(low, g), ref, atol=1e-10)


def test_weights_round_trip_through_arrays():
    net = _random_metric().float()
    arrays = metric_to_arrays(net)
    back = metric_from_arrays(net.architecture(), arrays, torch.float32)
    x = torch.randn(5, 3)
    assert torch.equal(back(x), net(x))


def test_fit_reduces_the_loss_and_is_seeded():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 2))
    u = np.tile([1.0, 0.0], (200, 1))
    g = np.tile([0.0, -1.0], (200, 1))  # -∇Φ points +y; directions want +x: the metric must rotate by 90°
    f1 = fit_metric(x, u, g, n_updates=200, seed=3)
    f2 = fit_metric(x, u, g, n_updates=200, seed=3)
    assert f1.loss_history[-1] < 0.5 * f1.loss_history[0]
    assert np.array_equal(f1.loss_history, f2.loss_history)


def test_energy_never_increases_along_a_finely_integrated_rollout():
    rng = np.random.default_rng(4)
    centers = np.stack([np.linspace(-3, 0, 40), np.sin(np.linspace(0, 3, 40))], 1)
    centers -= centers[-1]
    biases = np.linspace(3, 0, 40)
    pot = Potential(torch.tensor(centers), torch.tensor(biases), 0.5, 4.0)
    leaf = LearnedLeaf(pot, _random_metric(2, seed=5), gain=2.0, damping=1.5)
    x0 = rng.normal(size=(8, 2)) * 2
    # max_halvings=0: a plain fixed-step integration (the guard would enforce monotonicity itself)
    ro = rollout(leaf.accel, x0, dt=2e-4, n_steps=5000, energy=leaf.energy, record_every=10, max_halvings=0)
    de = np.diff(ro.energy, axis=0)
    assert np.isfinite(ro.energy).all()
    assert de.max() <= 1e-6 * np.abs(ro.energy).max()
    assert (ro.energy[-1] < ro.energy[0]).all()


def test_the_training_solve_matches_the_assembled_one():
    """solve_raw (substitution on L's entries, used in training) vs triangular solves on L."""
    for dim in (2, 3):
        torch.manual_seed(dim)
        model = CholeskyMetric(dim, hidden=(16, 8), shift=np.zeros(dim), scale=1.0).double()
        x = torch.randn(50, dim, dtype=torch.float64)
        rhs = torch.randn(50, dim, dtype=torch.float64)
        with torch.no_grad():
            a = model.solve_raw(model.raw_outputs(x), rhs)
            L = model(x)
            b = torch.linalg.solve(L @ L.transpose(-1, -2), rhs[..., None])[..., 0]  # a direct solve
        assert torch.allclose(a, b, rtol=1e-9, atol=1e-12)


def test_training_flushes_denormals_only_while_it_runs():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(50, 2))
    u = np.tile([1.0, 0.0], (50, 1))
    seen = []

    def progress(step, loss):
        # inside training a float32 subnormal (1e-40 < 1.18e-38) is flushed to zero
        seen.append(float(torch.tensor(1e-40, dtype=torch.float32) * 1.0))

    fit_metric(x, u, -u, n_updates=3, seed=0, progress=progress)
    assert seen == [0.0, 0.0, 0.0]
    assert float(torch.tensor(1e-40, dtype=torch.float32) * 1.0) > 0.0  # torch's default is back


def test_alignment_mask_keeps_what_a_positive_definite_metric_can_fit():
    from rmpcli.stages.fit_metric import alignment_mask

    grad = np.array([[-1.0, 0.0]] * 5 + [[0.0, 0.0]])  # -∇Φ = +x; the last point is the goal (∇Φ = 0)
    deg = np.radians([0.0, 60.0, 89.0, 91.0, 180.0, 0.0])
    u = np.stack([np.cos(deg), np.sin(deg)], axis=1)
    assert alignment_mask(grad, u, 180.0).all()  # the paper: every point
    assert alignment_mask(grad, u, 90.0).tolist() == [True, True, True, False, False, False]
    assert alignment_mask(grad, u, 45.0).tolist() == [True, False, False, False, False, False]


def test_no_positive_definite_metric_turns_the_gradient_by_90_degrees_or_more():
    # why the mask's 90°: for random SPD M and random g, (-M⁻¹g)·(-g) > 0 always
    rng = np.random.default_rng(0)
    a = rng.normal(size=(2000, 3, 3))
    m = a @ a.transpose(0, 2, 1) + 1e-6 * np.eye(3)
    g = rng.normal(size=(2000, 3))
    p = -np.linalg.solve(m, g[..., None])[..., 0]
    assert ((p * -g).sum(1) > 0).all()
