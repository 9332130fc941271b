"""The RMP-tree: resolve against a stacked least-squares solve, shared maps, energy along rollouts."""

import numpy as np
import pytest
import torch
from helpers import random_learned_leaf, rk4

from rmpcli.rmp.core import pullback
from rmpcli.rmp.leaves import (
    CollisionAvoidance,
    Damping,
    GoalAttractor,
    JointLimit,
    LearnedAdapter,
    VelocityCap,
)
from rmpcli.rmp.taskmaps import Compose, Identity, JointCoordinate, MapOutput, RigidTransform, SphereDistance, sphere
from rmpcli.rmp.tree import RMPTree

D = torch.float64
N = 7


class FakeFK:
    """Smooth stand-in for forward kinematics of P points: x_p = W2_p tanh(W1 q + b1) + b2_p.

    Returns x (B, P, 3), J (B, P, 3, n), J̇q̇ (B, P, 3) in closed form. ``free_joint``: a joint
    the points do not depend on (column of W1 set to 0).
    """

    def __init__(self, n=N, points=4, hidden=12, seed=0, free_joint=None):
        g = torch.Generator().manual_seed(seed)
        self.w1 = torch.randn(hidden, n, generator=g, dtype=D) * 0.6
        if free_joint is not None:
            self.w1[:, free_joint] = 0.0
        self.b1 = torch.randn(hidden, generator=g, dtype=D) * 0.3
        self.w2 = torch.randn(points, 3, hidden, generator=g, dtype=D) * 0.3
        self.b2 = torch.randn(points, 3, generator=g, dtype=D) * 0.1

    def __call__(self, q, qd):
        w1, w2 = self.w1.to(q.dtype), self.w2.to(q.dtype)
        t = torch.tanh(q @ w1.T + self.b1.to(q.dtype))
        s = 1 - t * t
        v = qd @ w1.T
        x = torch.einsum("pdh,bh->bpd", w2, t) + self.b2.to(q.dtype)
        jac = torch.einsum("pdh,bh,hn->bpdn", w2, s, w1)
        jd = torch.einsum("pdh,bh->bpd", w2, -2 * t * s * v * v)
        return x, jac, jd


class RootTanh:
    """A nonlinear root task map R^n -> R^3 (test-only), closed-form J and J̇ẋ."""

    def __init__(self, seed=5):
        self.fk = FakeFK(points=1, seed=seed)

    def __call__(self, q, qd):
        x, jac, jd = self.fk(q, qd)
        return MapOutput(x[:, 0], (jac[:, 0] @ qd[..., None])[..., 0], jac[:, 0], jd[:, 0])


class ConstantLeaf:
    """Leaf with a given canonical RMP (a (B, m), M (B, m, m)) regardless of the state."""

    def __init__(self, a, M):
        self.a, self.M = a, M

    def __call__(self, y, yd):
        return (self.M @ self.a[..., None])[..., 0], self.M


def _spd(rng, b, m):
    a = rng.normal(size=(b, m, m))
    return a @ a.transpose(0, 2, 1) / m + 0.05 * np.eye(m)


def _rot(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))


def _state(rng, b, n=N, scale=0.8):
    return torch.as_tensor(rng.uniform(-scale, scale, size=(b, n))), torch.as_tensor(rng.normal(size=(b, n)))


def test_fake_fk_against_finite_differences():
    fk = FakeFK()
    rng = np.random.default_rng(0)
    q, qd = _state(rng, 3)
    x, jac, jd = fk(q, qd)
    h = 1e-6
    cols = []
    for j in range(N):
        e = torch.zeros_like(q)
        e[:, j] = h
        cols.append((fk(q + e, qd)[0] - fk(q - e, qd)[0]) / (2 * h))
    torch.testing.assert_close(jac, torch.stack(cols, -1), atol=1e-8, rtol=0)
    jd_fd = torch.einsum("bpdn,bn->bpd", (fk(q + h * qd, qd)[1] - fk(q - h * qd, qd)[1]) / (2 * h), qd)
    torch.testing.assert_close(jd, jd_fd, atol=1e-7, rtol=0)


def _random_tree(rng, b, fk, leaves=("p0", "p1obj", "j2", "lin")):
    """Tree of random constant leaves; returns it and, per leaf, (a, M, J, J̇q̇) computed independently."""
    R, t, shift = _rot(rng), rng.normal(size=3), rng.normal(size=3)
    tree = RMPTree(N)
    tree.add_shared_map("fk", fk)
    lin = RootTanh()
    spec = {"p0": 3, "p1obj": 3, "j2": 1, "lin": 3}
    data = {}
    for name in leaves:
        m = spec[name]
        a, M = torch.as_tensor(rng.normal(size=(b, m))), torch.as_tensor(_spd(rng, b, m))
        leaf = ConstantLeaf(a, M)
        if name == "p0":
            tree.add_leaf(name, None, leaf, parent=("fk", 0))
        elif name == "p1obj":
            tree.add_leaf(name, Compose(tree.point("fk", 1), RigidTransform(R, t, shift)), leaf)
        elif name == "j2":
            tree.add_leaf(name, JointCoordinate(2), leaf)
        else:
            tree.add_leaf(name, lin, leaf)
        data[name] = (a, M)
    return tree, data, (R, lin)


def _stacked_lstsq(q, qd, fk, data, extra, rcond=None):
    """argmin_a Σ_k ‖J_k a + J̇_k q̇ − a_k‖²_{M_k} for each batch element, by numpy lstsq."""
    R, lin = extra
    x, jac, jd = (v.numpy() for v in fk(q, qd))
    lin_out = lin(q, qd)
    out = []
    for bi in range(q.shape[0]):
        rows, rhs = [], []
        for name, (a, M) in data.items():
            if name == "p0":
                J, jdk = jac[bi, 0], jd[bi, 0]
            elif name == "p1obj":
                J, jdk = R.T @ jac[bi, 1], R.T @ jd[bi, 1]
            elif name == "j2":
                J, jdk = np.eye(N)[2:3], np.zeros(1)
            else:
                J, jdk = lin_out.J[bi].numpy(), lin_out.jdot_xd[bi].numpy()
            L = np.linalg.cholesky(M[bi].numpy())
            rows.append(L.T @ J)
            rhs.append(L.T @ (a[bi].numpy() - jdk))
        out.append(np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=rcond)[0])
    return np.stack(out)


def test_resolve_equals_stacked_least_squares():
    rng = np.random.default_rng(1)
    fk = FakeFK()
    q, qd = _state(rng, 5)
    tree, data, extra = _random_tree(rng, 5, fk)
    qdd = tree.evaluate(q, qd)
    ref = _stacked_lstsq(q, qd, fk, data, extra)
    np.testing.assert_allclose(qdd.numpy(), ref, rtol=1e-9, atol=1e-9 * (1 + np.abs(ref).max()))
    assert torch.linalg.eigvalsh(tree.root_rmp(q, qd).M).min() > 1e-6  # Cholesky path


@pytest.mark.parametrize("free_joint", [6, None])
def test_resolve_singular_root_is_minimum_norm_least_squares(free_joint):
    """Only two 3-D point leaves on a 7-D root (rank ≤ 6), optionally with a joint no leaf sees."""
    rng = np.random.default_rng(2)
    fk = FakeFK(free_joint=free_joint)
    q, qd = _state(rng, 4)
    tree, data, extra = _random_tree(rng, 4, fk, leaves=("p0", "p1obj"))
    qdd = tree.evaluate(q, qd)
    ref = _stacked_lstsq(q, qd, fk, data, extra, rcond=1e-10)
    np.testing.assert_allclose(qdd.numpy(), ref, rtol=1e-7, atol=1e-7 * (1 + np.abs(ref).max()))
    if free_joint is not None:
        assert torch.all(qdd[:, free_joint].abs() < 1e-12)


def test_parts_shared_points_and_groups_agree():
    rng = np.random.default_rng(3)
    fk = FakeFK(points=5)
    q, qd = _state(rng, 3)
    obst = sphere([0.1, 0.0, 0.05], 0.05)
    coll = CollisionAvoidance(active_distance=1.0)
    goal = GoalAttractor(goal=[0.05, 0.0, 0.0])
    rt = RigidTransform(_rot(rng), rng.normal(size=3) * 0.1, [0.0, 0.02, 0.0])

    shared = RMPTree(N)
    sm = shared.add_shared_map("fk", fk)
    shared.add_leaf("goal", Compose(sm.point(0), rt), goal)
    shared.add_leaf("obstacle", SphereDistance(obst, 0.02), coll, parent=("fk", [1, 2, 3, 4]))
    shared.add_leaf("limits", Identity(), JointLimit([-1.0] * N, [1.0] * N, active_distance=0.5))
    shared.add_leaf("damping", Identity(), Damping())

    class Plain:  # the same point map, not recognised as shared: evaluated on its own
        def __init__(self, k):
            self.k = k

        def __call__(self, qq, qqd):
            return sm.point(self.k)(qq, qqd)

    plain = RMPTree(N)
    plain.add_leaf("goal", Compose(Plain(0), rt), goal)
    for k in (1, 2, 3, 4):
        plain.add_leaf(f"obstacle{k}", Compose(Plain(k), SphereDistance(obst, 0.02)), coll)
    for i in range(N):
        plain.add_leaf(f"limit{i}", JointCoordinate(i), JointLimit(-1.0, 1.0, active_distance=0.5))
    plain.add_leaf("damping", Identity(), Damping())

    f1, m1 = shared.root_rmp(q, qd)
    f2, m2 = plain.root_rmp(q, qd)
    torch.testing.assert_close(f1, f2, atol=1e-10, rtol=1e-10)
    torch.testing.assert_close(m1, m2, atol=1e-10, rtol=1e-10)
    torch.testing.assert_close(shared.evaluate(q, qd), plain.evaluate(q, qd), atol=1e-9, rtol=1e-9)
    parts = shared.evaluate_parts(q, qd)
    torch.testing.assert_close(parts.root.f, f1, atol=1e-10, rtol=1e-10)
    torch.testing.assert_close(parts.root.M, m1, atol=1e-10, rtol=1e-10)
    pp = plain.evaluate_parts(q, qd)
    obs_sum = sum(pp.leaves[f"obstacle{k}"].f for k in (1, 2, 3, 4))
    torch.testing.assert_close(parts.leaves["obstacle"].f, obs_sum, atol=1e-10, rtol=1e-10)
    assert parts.leaf_space["obstacle"]["y"].shape == (3 * 4, 1)
    # one part by hand: the goal leaf through Rᵀ J_fk
    x, jac, jd = fk(q, qd)
    out = rt(x[:, 0], (jac[:, 0] @ qd[..., None])[..., 0])
    fg, mg = goal(out.y, out.yd)
    ref = pullback(fg, mg, out.J @ jac[:, 0], (out.J @ jd[:, 0, :, None])[..., 0])
    torch.testing.assert_close(parts.leaves["goal"].f, ref[0], atol=1e-12, rtol=1e-12)
    torch.testing.assert_close(parts.leaves["goal"].M, ref[1], atol=1e-12, rtol=1e-12)
    # a subset of leaves
    fs, ms = shared.root_rmp(q, qd, include=["goal", "damping"])
    torch.testing.assert_close(fs, parts.leaves["goal"].f + parts.leaves["damping"].f, atol=1e-12, rtol=1e-12)
    # float32 evaluates too
    qdd32 = shared.evaluate(q.float(), qd.float())
    assert qdd32.dtype == torch.float32
    torch.testing.assert_close(qdd32.double(), shared.evaluate(q, qd), atol=1e-3, rtol=1e-3)
    assert [p["name"] for p in shared.params()] == ["goal", "obstacle", "limits", "damping"]


def test_moving_the_object_moves_the_goal():
    """set_pose on the object-frame map: at rest the point robot now accelerates toward the new goal."""
    rt = RigidTransform(shift=[0.1, 0.0, 0.0])
    tree = RMPTree(3)
    tree.add_leaf("goal", rt, GoalAttractor(gain=2.0))
    tree.add_leaf("damping", Identity(), Damping())
    q = torch.zeros(1, 3, dtype=D)
    a0 = tree.evaluate(q, torch.zeros_like(q))
    assert a0[0, 0] > 0 and a0[0, 1:].abs().max() < 1e-12  # goal at (0.1, 0, 0)
    R = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=D)  # 90° about z
    rt.set_pose(R, torch.tensor([0.0, 0.0, 0.5], dtype=D))  # goal now at R·shift + t = (0, 0.1, 0.5)
    a1 = tree.evaluate(q, torch.zeros_like(q))
    direction = torch.tensor([0.0, 0.1, 0.5], dtype=D)
    torch.testing.assert_close(a1[0] / a1[0].norm(), direction / direction.norm(), atol=1e-9, rtol=1e-9)


def test_tree_errors():
    tree = RMPTree(N)
    tree.add_shared_map("fk", FakeFK())
    with pytest.raises(ValueError):
        tree.add_shared_map("fk", FakeFK())
    with pytest.raises(ValueError):
        tree.add_leaf("x", None, Damping(), parent=("nope", 0))
    tree.add_leaf("d", Identity(), Damping())
    with pytest.raises(ValueError):
        tree.add_leaf("d", Identity(), Damping())
    with pytest.raises(KeyError):
        tree.evaluate(torch.zeros(1, N, dtype=D), torch.zeros(1, N, dtype=D), include=["missing"])


# --- stability: the energy never increases ------------------------------------------------------------


def _rollout_energy(tree, q, qd, dt, steps, energy=None):
    """RK4 rollout; energies (steps + 1, B)."""
    energy = energy or tree.energy
    out = [energy(q, qd)]
    q, qd = rk4(tree, q, qd, dt, steps, record=lambda qq, qqd: out.append(energy(qq, qqd)))
    return torch.stack(out), q, qd


def _assert_non_increasing(e, rel=1e-9):
    inc = (e[1:] - e[:-1]) / e[0]
    assert inc.max() < rel, f"energy rose by {inc.max():.3g} of its initial value"
    assert torch.all(e[-1] < 0.9 * e[0])  # and it really dissipates


def test_energy_non_increasing_point_robot_3d():
    """3-D root: position-only attractor metric + damping (literal ½q̇ᵀM_r q̇ + ΣΦ), then with limits."""
    rng = np.random.default_rng(4)
    tree = RMPTree(3)
    tree.add_leaf("goal", Identity(), GoalAttractor(gain=3.0, alpha=4.0, damping=1.0, metric_scalar=2.0,
                                                    metric_length=0.3, goal=[0.2, -0.1, 0.3]))
    tree.add_leaf("damping", Identity(), Damping(gain=0.5, weight=0.05))
    q, qd = _state(rng, 6, n=3)

    def literal(qq, qqd):
        M = tree.root_rmp(qq, qqd).M
        return 0.5 * torch.einsum("bi,bij,bj->b", qqd, M, qqd) + tree.leaf("goal").potential(qq)

    torch.testing.assert_close(literal(q, qd), tree.energy(q, qd))
    e, _, _ = _rollout_energy(tree, q, qd, 1e-3, 1000, energy=literal)
    _assert_non_increasing(e)
    tree.add_leaf("limits", Identity(), JointLimit([-1.0] * 3, [1.0] * 3, active_distance=0.4, damping=1.0))
    e, _, _ = _rollout_energy(tree, q * 1.2, qd * 2, 1e-3, 1000)
    _assert_non_increasing(e)


def test_energy_non_increasing_7d_tree():
    """7-D root, FK-like maps: two goal attractors (object frame and direct), 7 joint limits, damping."""
    rng = np.random.default_rng(5)
    fk = FakeFK(points=2)
    tree = RMPTree(N)
    sm = tree.add_shared_map("fk", fk)
    tree.add_leaf("goal0", Compose(sm.point(0), RigidTransform(_rot(rng), [0.0, 0.1, 0.0], [0.05, 0.0, 0.1])),
                  GoalAttractor(gain=2.0, alpha=5.0, damping=1.0, metric_scalar=1.0, metric_length=0.2))
    tree.add_leaf("goal1", None, GoalAttractor(gain=1.0, damping=1.0, goal=[0.0, 0.1, -0.1]), parent=("fk", 1))
    for i in range(N):
        tree.add_leaf(f"limit{i}", JointCoordinate(i), JointLimit(-1.0, 1.0, active_distance=0.3, damping=1.0))
    tree.add_leaf("damping", Identity(), Damping(gain=0.5, weight=0.02))
    q, qd = _state(rng, 6, scale=0.9)
    e, _, _ = _rollout_energy(tree, q, qd * 1.5, 2e-3, 1000)
    _assert_non_increasing(e)


def _learned(m=3, seed=0):
    return LearnedAdapter(random_learned_leaf(m, seed, scale=0.5, std=0.3, n=40, step=0.02, top_bias=0.5, sigma=0.05,
                                              eta=20.0, gain=1.0, damping=2.0))


def test_energy_non_increasing_with_every_leaf_type():
    """Learned (ReLU metric), collision (velocity-dependent metric), velocity cap too."""
    rng = np.random.default_rng(6)
    fk = FakeFK(points=4)
    tree = RMPTree(N)
    sm = tree.add_shared_map("fk", fk)
    tree.add_leaf("learned", Compose(sm.point(0), RigidTransform(shift=[0.0, 0.05, 0.0])), _learned())
    tree.add_leaf("obstacle", SphereDistance(sphere([0.0, 0.0, 0.0], 0.05), 0.02),
                  CollisionAvoidance(active_distance=0.3, damping=1.0), parent=("fk", [1, 2, 3]))
    tree.add_leaf("limits", Identity(), JointLimit([-1.0] * N, [1.0] * N, active_distance=0.3, damping=1.0))
    tree.add_leaf("cap", Identity(), VelocityCap(3.0, gain=1.0, weight=0.02))
    tree.add_leaf("damping", Identity(), Damping(gain=0.5, weight=0.02))
    q, qd = _state(rng, 6, scale=0.9)
    e, _, _ = _rollout_energy(tree, q, qd * 1.5, 2e-3, 1000)
    _assert_non_increasing(e, rel=1e-7)
