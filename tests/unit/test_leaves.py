"""Leaf RMPs: stable form (1), curvature by autodiff, barrier behaviour on point robots."""

import json

import numpy as np
import pytest
import torch
from helpers import random_learned_leaf, rk4

from rmpcli.rmp.core import resolve
from rmpcli.rmp.leaves import (
    LEAF_TYPES,
    CollisionAvoidance,
    Damping,
    GoalAttractor,
    JointLimit,
    LearnedAdapter,
    VelocityCap,
    leaf_from_params,
)
from rmpcli.rmp.taskmaps import Identity, JointCoordinate, SphereDistance, box, capsule, cylinder, sphere
from rmpcli.rmp.tree import RMPTree

D = torch.float64


# --- goal attractor ----------------------------------------------------------------------------


def _curvature_autodiff(metric_fn, y, yd):
    """ξ_M of eq. (2) from dM = ∂M/∂y by autodiff (vmap(jacfwd)), independent of the leaf's algebra."""
    dm = torch.func.vmap(torch.func.jacfwd(lambda yy: metric_fn(yy[None])[0]))(y)  # (B, m, m, m): ∂M_ij/∂y_k
    t1 = torch.einsum("bijk,bj,bk->bi", dm, yd, yd)
    t2 = torch.einsum("bkij,bj,bk->bi", dm, yd, yd)
    t3 = torch.einsum("bjki,bj,bk->bi", dm, yd, yd)
    return 0.5 * (t1 + t2 - t3)


@pytest.mark.parametrize("scale", [3.0, 0.1, 1e-4])
def test_goal_attractor_stable_form_and_curvature(scale):
    rng = np.random.default_rng(0)
    leaf = GoalAttractor(gain=3.0, alpha=5.0, damping=2.0, metric_scalar=2.0, metric_length=0.2, min_metric=0.1)
    y = torch.as_tensor(rng.normal(size=(16, 3)) * scale)
    yd = torch.as_tensor(rng.normal(size=(16, 3)))
    f, M = leaf(y, yd)
    # metric: directional far away, isotropic near the goal, floor; eigenvalue along û = c + ε
    r = y.norm(dim=1)
    u = y / r[:, None]
    beta = 0.2**2 / (0.2**2 + r**2)
    ref_m = 2.0 * ((1 - beta)[:, None, None] * (u[:, :, None] * u[:, None, :]) + beta[:, None, None] * torch.eye(3))
    torch.testing.assert_close(M, ref_m + 0.1 * torch.eye(3, dtype=D), atol=1e-12, rtol=1e-12)
    torch.testing.assert_close(torch.einsum("bij,bj->bi", M, u), 2.1 * u, atol=1e-12, rtol=1e-12)
    assert torch.linalg.eigvalsh(M).min() >= 0.1 - 1e-12
    # ξ_M vs autodiff of the metric (eq. 2)
    xi = leaf.curvature(y, yd)
    torch.testing.assert_close(xi, _curvature_autodiff(leaf.metric, y, yd), atol=1e-9, rtol=1e-9)
    # f = −∇Φ − damping·M ẏ − ξ_M with ∇Φ by autograd of potential()
    yg = y.clone().requires_grad_(True)
    grad_phi = torch.autograd.grad(leaf.potential(yg).sum(), yg)[0]
    ref_f = -grad_phi - 2.0 * torch.einsum("bij,bj->bi", M, yd) - xi
    torch.testing.assert_close(f, ref_f, atol=1e-9, rtol=1e-9)
    # at rest: a = −gain·tanh(α‖y‖)·û exactly
    f0, m0 = leaf(y, torch.zeros_like(y))
    torch.testing.assert_close(resolve(f0, m0), -3.0 * torch.tanh(5.0 * r)[:, None] * u, atol=1e-10, rtol=1e-10)


def test_goal_attractor_goal_float32_and_potential():
    leaf = GoalAttractor(goal=[0.5, -0.2])
    y = torch.tensor([[0.5, -0.2], [1.0, 1.0], [0.0, 0.0]], dtype=D)
    pot = leaf.potential(y)
    assert pot[0].abs() < 1e-15 and torch.all(pot[1:] > 0)
    f, M = leaf(y, torch.zeros_like(y))
    assert f[0].abs().max() < 1e-15
    f32, m32 = leaf(y.float(), torch.ones_like(y).float())
    f64, m64 = leaf(y, torch.ones_like(y))
    assert f32.dtype == torch.float32
    torch.testing.assert_close(f32.double(), f64, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(m32.double(), m64, atol=1e-5, rtol=1e-5)


# --- barrier leaves ----------------------------------------------------------------------------


def _energy_rate_check(leaf, y, yd):
    """Leaf alone (ÿ = M⁻¹ f): d/dt energy by autograd equals −damping·G·ẏ² ≤ 0 (B = damping·G)."""
    f, M = leaf(y, yd)
    ydd = f[..., 0] / M[..., 0, 0]
    yg, ydg = y.clone().requires_grad_(True), yd.clone().requires_grad_(True)
    e = leaf.energy(yg, ydg).sum()
    de_dy, de_dyd = torch.autograd.grad(e, (yg, ydg))
    rate = de_dy[:, 0] * yd[:, 0] + de_dyd[:, 0] * ydd
    return rate


def test_collision_leaf_is_a_dissipative_gds():
    rng = np.random.default_rng(1)
    leaf = CollisionAvoidance(active_distance=0.1, damping=3.0, epsilon=0.05)
    s = torch.as_tensor(rng.uniform(0.005, 0.099, size=(200, 1)))
    sd = torch.as_tensor(rng.normal(size=(200, 1)) * 0.3)
    f, M = leaf(s, sd)
    assert torch.all(M > 0)
    rate = _energy_rate_check(leaf, s, sd)
    # independent: with G = ½-energy weight 2(E − Φ)/ṡ², the dissipation is −damping·G·ṡ²
    G = 2 * (leaf.energy(s, sd) - leaf.potential(s)) / sd[:, 0] ** 2
    torch.testing.assert_close(rate, -3.0 * G * sd[:, 0] ** 2, atol=1e-8, rtol=1e-8)
    assert torch.all(rate <= 1e-12)
    # metric active only within active_distance and when approaching
    far = leaf(torch.full((2, 1), 0.2, dtype=D), torch.tensor([[-1.0], [1.0]], dtype=D))
    assert torch.all(far.f == 0) and torch.all(far.M == 0)
    m_app = leaf(torch.full((1, 1), 0.05, dtype=D), torch.full((1, 1), -1.0, dtype=D)).M
    m_away = leaf(torch.full((1, 1), 0.05, dtype=D), torch.full((1, 1), 1.0, dtype=D)).M
    assert m_app.item() > 10 * m_away.item()
    # at rest the force repels; it keeps repelling at penetration
    f_rest = leaf(torch.tensor([[0.05], [0.001], [-0.01]], dtype=D), torch.zeros(3, 1, dtype=D)).f
    assert torch.all(f_rest > 0)


def test_joint_limit_leaf_two_sided_and_dissipative():
    rng = np.random.default_rng(2)
    leaf = JointLimit([-1.0, -2.0], [1.0, 0.5], active_distance=0.3)
    y = torch.as_tensor(np.stack([rng.uniform(-0.99, 0.99, 100), rng.uniform(-1.99, 0.49, 100)], 1))
    yd = torch.as_tensor(rng.normal(size=(100, 2)))
    f, M = leaf(y, yd)
    assert M.shape == (100, 2, 2) and torch.all(M[:, 0, 1] == 0)
    assert torch.all(torch.diagonal(M, dim1=1, dim2=2) >= 0)
    # 1-D version on each coordinate: the energy identity
    one = JointLimit(-1.0, 1.0, active_distance=0.3, damping=2.0)
    yy = torch.as_tensor(rng.uniform(-0.99, 0.99, size=(200, 1)))
    ydd = torch.as_tensor(rng.normal(size=(200, 1)))
    active = (yy.abs() > 0.7)[:, 0]
    ya, yda = yy[active], ydd[active]
    rate = _energy_rate_check(one, ya, yda)
    G = 2 * (one.energy(ya, yda) - one.potential(ya)) / yda[:, 0] ** 2
    torch.testing.assert_close(rate, -2.0 * G * yda[:, 0] ** 2, atol=1e-8, rtol=1e-8)
    assert torch.all(rate <= 1e-12)
    f_rest = one(torch.tensor([[-0.9], [0.9]], dtype=D), torch.zeros(2, 1, dtype=D)).f
    assert f_rest[0, 0] > 0 and f_rest[1, 0] < 0


def test_joint_limit_keeps_a_1d_robot_inside_its_limit():
    """A goal beyond the upper limit pushes the point robot into the limit; it stops inside."""
    tree = RMPTree(1)
    tree.add_leaf("push", Identity(), GoalAttractor(gain=5.0, damping=1.0, goal=[1.5], metric_scalar=1.0))
    tree.add_leaf("limit", JointCoordinate(0), JointLimit(-1.0, 1.0, active_distance=0.2))
    tree.add_leaf("damping", Identity(), Damping(gain=1.0, weight=0.01))
    q = torch.tensor([[0.0], [0.5], [0.9]], dtype=D)
    qd = torch.tensor([[1.0], [3.0], [2.0]], dtype=D)
    qmax = [q.max().item()]
    q, qd = rk4(tree, q, qd, 2e-3, 2000, record=lambda qq, _: qmax.append(qq.max().item()))
    assert max(qmax) < 1.0
    assert torch.all(q > 0.8) and torch.all(q < 1.0) and qd.abs().max() < 1e-2


@pytest.mark.parametrize("shape", ["sphere", "box", "cylinder", "capsule"])
def test_collision_keeps_a_point_robot_out_of_an_obstacle(shape):
    """Goal behind the obstacle: the robot approaches head-on and never penetrates."""
    obst = {"sphere": sphere([0, 0, 0], 0.3), "box": box([0, 0, 0], [0.2, 0.3, 0.3]),
            "cylinder": cylinder([0, 0, 0], [0, 0, 1.0], 0.25, 0.4), "capsule": capsule([0, 0, -0.3], [0, 0, 0.3], 0.2)}
    dist = SphereDistance(obst[shape], radius=0.05)
    tree = RMPTree(3)
    tree.add_leaf("goal", Identity(), GoalAttractor(gain=4.0, damping=2.0, goal=[1.0, 0.0, 0.0]))
    tree.add_leaf("obstacle", dist, CollisionAvoidance(active_distance=0.15, gain=1.0))
    tree.add_leaf("damping", Identity(), Damping())
    q = torch.tensor([[-1.0, 0.0, 0.0], [-1.0, 0.05, 0.0], [-0.8, 0.0, 0.1]], dtype=D)
    qd = torch.tensor([[2.0, 0.0, 0.0], [1.0, 0.0, 0.0], [3.0, 0.0, 0.0]], dtype=D)
    clear = []
    rk4(tree, q, qd, 2e-3, 1250, record=lambda qq, qqd: clear.append(dist(qq, qqd).y.min().item()))
    assert min(clear) > 0.0


# --- damping, velocity cap, learned adapter, registry ----------------------------------------------


def test_damping_and_velocity_cap():
    yd = torch.tensor([[0.1, -0.5, 0.95, 2.0]], dtype=D)
    f, M = Damping(gain=2.0, weight=0.5)(torch.zeros_like(yd), yd)
    torch.testing.assert_close(f, -1.0 * yd)
    torch.testing.assert_close(M, 0.5 * torch.eye(4, dtype=D)[None])
    cap = VelocityCap(1.0, gain=10.0, weight=0.5)
    f, M = cap(torch.zeros_like(yd), yd)
    assert torch.all(f * yd <= 0)  # dissipative
    b = -f[0] / (0.5 * 10.0 * yd[0])
    assert b[0] < 0.02 and b[2] > 9.0 and b[3] == b[3]  # grows sharply near the limit, finite beyond it


def _learned_leaf(m=3, seed=0):
    return random_learned_leaf(m, seed, scale=2.0, std=0.4, n=50, step=0.05, top_bias=1.0, sigma=0.1, eta=10.0,
                               gain=2.0, damping=3.0)


def test_learned_adapter_is_m_times_a():
    inner = _learned_leaf()
    leaf = LearnedAdapter(inner)
    y, yd = torch.randn(5, 3, dtype=D), torch.randn(5, 3, dtype=D)
    f, M = leaf(y, yd)
    a, m_ref = inner.accel_and_metric(y, yd)
    torch.testing.assert_close(M, m_ref)
    torch.testing.assert_close(resolve(f, M), a, atol=1e-9, rtol=1e-9)
    torch.testing.assert_close(leaf.energy(y, yd), inner.energy(y, yd))


def test_params_registry_roundtrip():
    assert set(LEAF_TYPES) == {"goal_attractor", "joint_limit", "collision", "damping", "velocity_cap", "learned"}
    leaves = [GoalAttractor(goal=[0.0, 1.0, 2.0]), JointLimit([-1.0, -2.0], [1.0, 2.0]), CollisionAvoidance(0.2),
              Damping(3.0), VelocityCap([1.0, 2.0])]
    for leaf in leaves:
        p = json.loads(json.dumps(leaf.params()))
        assert LEAF_TYPES[p["type"]] is type(leaf)
        assert leaf_from_params(p).params() == leaf.params()
    p = json.loads(json.dumps(LearnedAdapter(_learned_leaf()).params()))
    assert p["type"] == "learned" and p["dim"] == 3
    with pytest.raises(ValueError):
        leaf_from_params(p)
    with pytest.raises(ValueError):
        JointLimit(1.0, -1.0)
