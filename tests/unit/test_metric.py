"""The Cholesky metric: the engine's L and ξ_M (rmpcli.engine.metric) against the torch training
model and finite differences; training; the learned leaf's energy along rollouts."""

import numpy as np
import pytest
import torch
from helpers import metric_pack, random_metric, random_potential

from rmpcli.engine.point import LearnedLeaf
from rmpcli.learn.metric import CholeskyMetric, Training, fit_metric, metric_to_arrays, min_eigenvalue


def _random_metric(m=3, seed=0):
    return random_metric(m, seed, scale=2.0, std=0.6)


def test_positive_definite_far_outside_the_data():
    pack = metric_pack(_random_metric())
    pts = np.random.default_rng(0).normal(size=(2000, 3)) * 1e4
    assert min_eigenvalue(pack, pts) > 0


@pytest.mark.parametrize("m", [2, 3])
def test_engine_L_equals_the_torch_training_model(m):
    net = _random_metric(m, seed=m)
    x = np.random.default_rng(m).normal(size=(200, m)) * 3.0  # inside and outside the input clamp
    with torch.no_grad():
        ref = net(torch.as_tensor(x)).numpy()
    np.testing.assert_allclose(metric_pack(net).L(x), ref, atol=1e-12, rtol=1e-12)


@pytest.mark.parametrize("m", [2, 3])
def test_curvature_matches_finite_differences_of_the_metric(m):
    pack = metric_pack(_random_metric(m, seed=10 + m))
    rng = np.random.default_rng(1)
    x = rng.normal(size=(20, m))
    xd = rng.normal(size=(20, m))
    _, xi = pack.L_xi(x, xd)
    h = 1e-6
    # dM[b, i, j, k] = ∂M_ij/∂x_k by central differences of M alone (independent of the network's Jacobian)
    dm = np.stack([(pack.M(x + h * e) - pack.M(x - h * e)) / (2 * h) for e in np.eye(m)], -1)
    ref = 0.5 * (np.einsum("bijk,bj,bk->bi", dm, xd, xd) + np.einsum("bkij,bj,bk->bi", dm, xd, xd)
                 - np.einsum("bjki,bj,bk->bi", dm, xd, xd))
    np.testing.assert_allclose(xi, ref, atol=1e-6, rtol=1e-6)


def test_float32_weights_round_trip_through_the_stored_arrays():
    net = _random_metric().float()
    assert metric_to_arrays(net)["layers"]["00"]["weight"].dtype == np.float32
    pack = metric_pack(net)  # float32 arrays, evaluated in float64
    x = np.random.default_rng(2).normal(size=(5, 3)).astype(np.float32)
    with torch.no_grad():
        ref = net.double()(torch.as_tensor(x, dtype=torch.float64)).numpy()
    np.testing.assert_allclose(pack.L(x), ref, atol=1e-12)


def test_fit_reduces_the_loss_and_is_seeded():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 2))
    u = np.tile([1.0, 0.0], (200, 1))
    g = np.tile([0.0, -1.0], (200, 1))  # -∇Φ points +y; directions want +x: the metric must rotate by 90°
    f1 = fit_metric(x, u, g, Training(n_updates=200, seed=3))
    f2 = fit_metric(x, u, g, Training(n_updates=200, seed=3))
    assert f1.loss_history[-1] < 0.5 * f1.loss_history[0]
    assert np.array_equal(f1.loss_history, f2.loss_history)


def test_energy_never_increases_along_a_finely_integrated_rollout():
    rng = np.random.default_rng(4)
    pot = random_potential(2, 4, n=40, step=0.1, top_bias=3.0, sigma=0.5, eta=4.0)
    leaf = LearnedLeaf(pot, metric_pack(_random_metric(2, seed=5)), gain=2.0, damping=1.5)
    x0 = rng.normal(size=(8, 2)) * 2
    # guard=False: a plain fixed-step integration (the guard would enforce monotonicity itself)
    ro = leaf.rollout(x0, dt=2e-4, n_steps=5000, record_every=10, guard=False)
    e = np.stack([leaf.energy(ro.x[k], ro.xd[k]) for k in range(len(ro.t))])
    de = np.diff(e, axis=0)
    assert np.isfinite(e).all()
    assert de.max() <= 1e-6 * np.abs(e).max()
    assert (e[-1] < e[0]).all()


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

    fit_metric(x, u, -u, Training(n_updates=3, seed=0), progress=progress)
    assert seen == [0.0, 0.0, 0.0]
    assert float(torch.tensor(1e-40, dtype=torch.float32) * 1.0) > 0.0  # torch's default is back


def test_alignment_mask_keeps_what_a_positive_definite_metric_can_fit():
    from rmpcli.learn.metric import alignment_mask

    grad = np.array([[-1.0, 0.0]] * 5 + [[0.0, 0.0]])  # -∇Φ = +x; the last point is the goal (∇Φ = 0)
    deg = np.radians([0.0, 60.0, 89.0, 91.0, 180.0, 0.0])
    u = np.stack([np.cos(deg), np.sin(deg)], axis=1)
    assert alignment_mask(grad, u, 180.0).all()  # the paper: every point
    assert alignment_mask(grad, u, 90.0).tolist() == [True, True, True, False, False, False]
    assert alignment_mask(grad, u, 45.0).tolist() == [True, False, False, False, False, False]


def test_no_positive_definite_metric_turns_the_gradient_by_90_degrees_or_more():
    # why the mask's 90°: the learned leaf at rest accelerates along -M⁻¹∇Φ, which is within 90° of
    # -∇Φ for every positive-definite M (here: strongly varying random metrics, the engine's leaf)
    rng = np.random.default_rng(0)
    pot = random_potential(3, 1, n=30, step=0.3, top_bias=2.0, sigma=0.4, eta=3.0)
    for seed in range(5):
        leaf = LearnedLeaf(pot, metric_pack(random_metric(3, seed, scale=1.0, std=1.5)), gain=1.0, damping=0.0)
        x = rng.normal(size=(400, 3)) * 1.5
        a = leaf.accel(x, np.zeros_like(x))
        assert ((a * -pot.grad(x)).sum(1) > 0).all()


@pytest.mark.parametrize("hidden", [(128, 64), (256, 256), (7,)])
def test_a_block_of_rows_gives_what_each_row_gives_alone(hidden):
    """Blocks of rows go through BLAS products, a row alone through the per-row loops that skip
    the off units: the same maths summed in another order, for batches across block boundaries."""
    pack = metric_pack(random_metric(3, seed=4, hidden=hidden))
    rng = np.random.default_rng(5)
    x = rng.normal(size=(37, 3)) * 2.5
    xd = rng.normal(size=(37, 3))
    L, xi = pack.L_xi(x, xd)
    for b in (1, 3, 4, 17):  # below, at and above the rows that switch to matrix products
        Lb, xib = pack.L_xi(x[:b], xd[:b])
        np.testing.assert_allclose(Lb, L[:b], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(xib, xi[:b], rtol=1e-12, atol=1e-12)
    one = [pack.L_xi(x[i:i + 1], xd[i:i + 1]) for i in range(len(x))]
    np.testing.assert_allclose(np.concatenate([o[0] for o in one]), L, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.concatenate([o[1] for o in one]), xi, rtol=1e-12, atol=1e-12)


def test_the_metric_fit_adam_gives_torch_adams_floats():
    """rmpcli's Adam (written to avoid torch.optim's import cost) against torch.optim.Adam: 50
    updates of the same network on the same loss, weight decay on, bit for bit."""
    from rmpcli.learn.metric import Adam

    nets = [random_metric(3, seed=8).float().requires_grad_(True) for _ in range(2)]
    opts = [Adam(list(nets[0].parameters()), lr=5e-3, weight_decay=1e-4),
            torch.optim.Adam(nets[1].parameters(), lr=5e-3, weight_decay=1e-4)]
    x = torch.as_tensor(np.random.default_rng(3).normal(size=(64, 3)), dtype=torch.float32)
    for _ in range(50):
        for net, opt in zip(nets, opts, strict=True):
            opt.zero_grad()
            (net(x) ** 2).sum().backward()
            opt.step()
    for a, b in zip(nets[0].parameters(), nets[1].parameters(), strict=True):
        assert torch.equal(a, b)
    assert not torch.equal(nets[0].layers[0].weight, random_metric(3, seed=8).float().layers[0].weight)
