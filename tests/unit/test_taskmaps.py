"""Task maps: J and J̇ẋ against central finite differences, distances against direct formulas."""

import numpy as np
import pytest
import torch

from rmpcli.rmp.taskmaps import (
    Box,
    Compose,
    Identity,
    JointCoordinate,
    MapOutput,
    RigidTransform,
    SphereDistance,
    TaskMap,
    box,
    capsule,
    cylinder,
    obstacle_from_params,
    sphere,
)

D = torch.float64


def _rot(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def fd_check(tm, x, xd, h=1e-6, atol=1e-6):
    """J vs central differences of y; J̇ẋ vs (J(x + hẋ) − J(x − hẋ))/(2h) ẋ; ẏ = J ẋ."""
    out = tm(x, xd)
    n = x.shape[1]
    cols = []
    for j in range(n):
        e = torch.zeros_like(x)
        e[:, j] = h
        cols.append((tm(x + e, xd).y - tm(x - e, xd).y) / (2 * h))
    j_fd = torch.stack(cols, -1)
    jdot_fd = ((tm(x + h * xd, xd).J - tm(x - h * xd, xd).J) / (2 * h) @ xd[..., None])[..., 0]
    scale = 1.0 + out.J.abs().max()
    torch.testing.assert_close(out.J, j_fd, atol=atol * scale, rtol=0)
    torch.testing.assert_close(out.jdot_xd, jdot_fd, atol=atol * (1 + jdot_fd.abs().max()), rtol=0)
    torch.testing.assert_close(out.yd, (out.J @ xd[..., None])[..., 0], atol=1e-12, rtol=1e-12)
    return out


class TanhMap:
    """A smooth nonlinear test map R^n -> R^3: y = W2 tanh(W1 x + b1) + b2 (closed-form J, J̇ẋ)."""

    def __init__(self, n=5, hidden=8, seed=0):
        g = torch.Generator().manual_seed(seed)
        self.w1 = torch.randn(hidden, n, generator=g, dtype=D) * 0.7
        self.b1 = torch.randn(hidden, generator=g, dtype=D) * 0.3
        self.w2 = torch.randn(3, hidden, generator=g, dtype=D) * 0.5
        self.b2 = torch.randn(3, generator=g, dtype=D) * 0.1

    def __call__(self, x, xd):
        w1, w2 = self.w1.to(x.dtype), self.w2.to(x.dtype)
        t = torch.tanh(x @ w1.T + self.b1.to(x.dtype))
        s = 1 - t * t
        jac = torch.einsum("dh,bh,hn->bdn", w2, s, w1)
        v = xd @ w1.T
        yd = (jac @ xd[..., None])[..., 0]
        return MapOutput(t @ w2.T + self.b2.to(x.dtype), yd, jac, (-2 * t * s * v * v) @ w2.T)


def test_protocol_and_identity_and_joint_coordinate():
    rng = np.random.default_rng(0)
    x, xd = torch.as_tensor(rng.normal(size=(5, 7))), torch.as_tensor(rng.normal(size=(5, 7)))
    for tm in (Identity(), JointCoordinate(3), RigidTransform(dim=3), SphereDistance(sphere([0, 0, 0], 1.0))):
        assert isinstance(tm, TaskMap)
    out = fd_check(Identity(), x, xd)
    assert torch.equal(out.y, x) and torch.all(out.jdot_xd == 0)
    out = fd_check(JointCoordinate(3), x, xd)
    assert out.y.shape == (5, 1) and torch.equal(out.y[:, 0], x[:, 3])


def test_rigid_transform_maps_goal_to_origin_and_follows_set_pose():
    rng = np.random.default_rng(1)
    R, t, shift = _rot(rng), rng.normal(size=3), rng.normal(size=3)
    tm = RigidTransform(R, t, shift)
    goal_base = torch.as_tensor(R @ shift + t)[None]
    assert tm(goal_base, torch.zeros_like(goal_base)).y.abs().max() < 1e-12
    x, xd = torch.as_tensor(rng.normal(size=(6, 3))), torch.as_tensor(rng.normal(size=(6, 3)))
    out = fd_check(tm, x, xd)
    np.testing.assert_allclose(out.y.numpy(), (x.numpy() - t) @ R - shift, atol=1e-12)
    # a moved object moves the goal
    R2, t2 = _rot(rng), rng.normal(size=3)
    tm.set_pose(R2, t2)
    goal2 = torch.as_tensor(R2 @ shift + t2)[None]
    assert tm(goal2, torch.zeros_like(goal2)).y.abs().max() < 1e-12
    assert tm(goal_base, torch.zeros_like(goal_base)).y.abs().max() > 1e-3


def test_rigid_transform_batched_pose_and_grouped_rows():
    rng = np.random.default_rng(2)
    Rs = np.stack([_rot(rng), _rot(rng)])
    ts = rng.normal(size=(2, 3))
    tm = RigidTransform(dim=3)
    tm.set_pose(torch.as_tensor(Rs), torch.as_tensor(ts))
    x, xd = torch.as_tensor(rng.normal(size=(2, 3))), torch.as_tensor(rng.normal(size=(2, 3)))
    out = fd_check(tm, x, xd)
    for b in range(2):
        np.testing.assert_allclose(out.y[b].numpy(), Rs[b].T @ (x[b].numpy() - ts[b]), atol=1e-12)
    # 6 rows = 2 batch elements x 3 points (rows b*3 + k use pose b)
    x6 = torch.as_tensor(rng.normal(size=(6, 3)))
    y6 = tm(x6, torch.zeros_like(x6)).y
    for r in range(6):
        np.testing.assert_allclose(y6[r].numpy(), Rs[r // 3].T @ (x6[r].numpy() - ts[r // 3]), atol=1e-12)
    with pytest.raises(ValueError):
        tm(torch.zeros(5, 3, dtype=D), torch.zeros(5, 3, dtype=D))


def test_compose_chain_rule():
    rng = np.random.default_rng(3)
    inner = TanhMap(n=5)
    obst = box([0.1, -0.2, 0.0], [0.05, 0.07, 0.09], torch.as_tensor(_rot(rng)))
    tm = Compose(inner, Compose(RigidTransform(_rot(rng), rng.normal(size=3) * 0.1, [0.0, 0.1, 0.0]),
                                SphereDistance(obst, 0.01)))
    x, xd = torch.as_tensor(rng.normal(size=(8, 5))), torch.as_tensor(rng.normal(size=(8, 5)))
    fd_check(inner, x, xd)
    out = fd_check(tm, x, xd)
    assert out.y.shape == (8, 1) and out.J.shape == (8, 1, 5)


# --- obstacles ---------------------------------------------------------------------------------


def _unit(rng, k):
    v = rng.normal(size=(k, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _perp_basis(a):
    u = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    return u, np.cross(a, u)


def test_sphere_distance():
    rng = np.random.default_rng(4)
    c = rng.normal(size=3)
    tm = SphereDistance(sphere(c, 0.3), radius=0.05)
    x = torch.as_tensor(c + _unit(rng, 40) * rng.uniform(0.05, 1.0, size=(40, 1)))
    xd = torch.as_tensor(rng.normal(size=(40, 3)))
    out = fd_check(tm, x, xd)
    np.testing.assert_allclose(out.y[:, 0].numpy(), np.linalg.norm(x.numpy() - c, axis=1) - 0.35, atol=1e-12)


def _box_points(rng, h, region, k=30):
    pts = []
    while len(pts) < k:
        p = np.empty(3)
        if region == "inside":
            p = rng.uniform(-h + 0.01, h - 0.01)
            q = np.sort(np.abs(p) - h)
            if q[-1] - q[-2] < 0.02:
                continue
        else:
            n_out = {"face": 1, "edge": 2, "corner": 3}[region]
            axes = rng.permutation(3)
            for i, ax in enumerate(axes):
                if i < n_out:
                    p[ax] = rng.choice([-1, 1]) * (h[ax] + rng.uniform(0.03, 0.3))
                else:
                    p[ax] = rng.uniform(-h[ax] + 0.03, h[ax] - 0.03)
        pts.append(p)
    return np.array(pts)


@pytest.mark.parametrize("region", ["face", "edge", "corner", "inside"])
def test_box_distance(region):
    rng = np.random.default_rng(5)
    c, h, R = rng.normal(size=3), np.array([0.2, 0.3, 0.4]), _rot(rng)
    tm = SphereDistance(box(c, h, R), radius=0.02)
    local = _box_points(rng, h, region)
    x = torch.as_tensor(local @ R.T + c)
    xd = torch.as_tensor(rng.normal(size=x.shape))
    out = fd_check(tm, x, xd)
    # independent: outside = distance to the clamped point; inside = −(distance to the nearest face)
    if region == "inside":
        ref = -np.min(h - np.abs(local), axis=1)
    else:
        ref = np.linalg.norm(local - np.clip(local, -h, h), axis=1)
    np.testing.assert_allclose(out.y[:, 0].numpy(), ref - 0.02, atol=1e-12)
    if region in ("edge", "corner"):
        assert out.jdot_xd.abs().max() > 1e-3  # the curvature term is really exercised


def _cyl_points(rng, R, h, region, k=30):
    rho_a = {
        "side": ((R + 0.05, R + 0.3), (0, h - 0.05)),
        "cap": ((0.02, R - 0.05), (h + 0.05, h + 0.3)),
        "rim": ((R + 0.05, R + 0.3), (h + 0.05, h + 0.3)),
        "inside_side": ((R - 0.06, R - 0.01), (0, h - 0.15)),
        "inside_cap": ((0.02, R - 0.1), (h - 0.06, h - 0.01)),
    }[region]
    rho = rng.uniform(*rho_a[0], size=k)
    a = rng.uniform(*rho_a[1], size=k) * rng.choice([-1, 1], size=k)
    phi = rng.uniform(0, 2 * np.pi, size=k)
    return rho, a, phi


@pytest.mark.parametrize("region", ["side", "cap", "rim", "inside_side", "inside_cap"])
def test_cylinder_distance(region):
    rng = np.random.default_rng(6)
    c, axis, R, h = rng.normal(size=3), _unit(rng, 1)[0], 0.15, 0.25
    u, v = _perp_basis(axis)
    rho, a, phi = _cyl_points(rng, R, h, region)
    x_np = c + a[:, None] * axis + rho[:, None] * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    tm = SphereDistance(cylinder(c, axis * 2.0, R, h), radius=0.01)  # axis normalised internally
    x = torch.as_tensor(x_np)
    xd = torch.as_tensor(rng.normal(size=x.shape))
    out = fd_check(tm, x, xd)
    if region.startswith("inside"):
        ref = -np.minimum(R - rho, h - np.abs(a))
    else:  # distance to the projection onto the solid cylinder
        proj = c + np.clip(a, -h, h)[:, None] * axis + np.minimum(rho, R)[:, None] * (
            np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
        ref = np.linalg.norm(x_np - proj, axis=1)
    np.testing.assert_allclose(out.y[:, 0].numpy(), ref - 0.01, atol=1e-12)


@pytest.mark.parametrize("region", ["middle", "end0", "end1"])
def test_capsule_distance(region):
    rng = np.random.default_rng(7)
    p0, p1 = rng.normal(size=3), rng.normal(size=3)
    e = p1 - p0
    axis = e / np.linalg.norm(e)
    u, v = _perp_basis(axis)
    k = 30
    s = {"middle": rng.uniform(0.1, 0.9, k), "end0": -rng.uniform(0.05, 0.3, k),
         "end1": 1 + rng.uniform(0.05, 0.3, k)}[region]
    rho, phi = rng.uniform(0.03, 0.5, k), rng.uniform(0, 2 * np.pi, k)
    x_np = p0 + s[:, None] * e + rho[:, None] * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    tm = SphereDistance(capsule(p0, p1, 0.1), radius=0.02)
    x = torch.as_tensor(x_np)
    xd = torch.as_tensor(rng.normal(size=x.shape))
    out = fd_check(tm, x, xd)
    # independent: brute-force minimum over a fine sampling of the segment
    grid = p0 + np.linspace(0, 1, 200001)[:, None] * e
    ref = np.array([np.sqrt(((grid - p) ** 2).sum(1).min()) for p in x_np])
    np.testing.assert_allclose(out.y[:, 0].numpy(), ref - 0.12, atol=1e-9)


def test_obstacles_float32_and_batched_centres():
    rng = np.random.default_rng(8)
    shapes = [sphere([0.1, 0.0, 0.2], 0.2), box([0.0, 0.1, 0.0], [0.1, 0.2, 0.15], torch.as_tensor(_rot(rng))),
              cylinder([0, 0, 0.1], [0, 1.0, 1.0], 0.1, 0.2), capsule([0, 0, 0], [0.3, 0.1, 0.0], 0.05)]
    x = torch.as_tensor(rng.normal(size=(16, 3)))
    xd = torch.as_tensor(rng.normal(size=(16, 3)))
    for shp in shapes:
        tm = SphereDistance(shp, 0.03)
        o64, o32 = tm(x, xd), tm(x.float(), xd.float())
        for a, b in zip(o64, o32, strict=True):
            assert b.dtype == torch.float32
            torch.testing.assert_close(b.double(), a, atol=2e-4, rtol=2e-4)
        assert obstacle_from_params(shp.params()).params() == shp.params()
    # a per-batch-element obstacle centre
    centres = torch.as_tensor(rng.normal(size=(16, 3)))
    out = SphereDistance(Box(centres, [0.1, 0.1, 0.1]))(x, xd)
    ref = np.linalg.norm(np.maximum(np.abs(x.numpy() - centres.numpy()) - 0.1, 0), axis=1)
    inside = np.all(np.abs(x.numpy() - centres.numpy()) < 0.1, axis=1)
    np.testing.assert_allclose(out.y[~inside, 0].numpy(), ref[~inside], atol=1e-12)
