"""Obstacle distances of the engine (rmpcli.engine.leaves.obstacle_distance) against direct
formulas; their gradient and curvature ẋᵀ∇²dẋ against central finite differences of the distance."""

import numpy as np
import pytest
from helpers import assert_names

from rmpcli.engine.leaves import obstacle_distance
from rmpcli.engine.registry import pack_obstacle


def _rot(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q


def _unit(rng, k):
    v = rng.normal(size=(k, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _perp_basis(a):
    u = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    return u, np.cross(a, u)


def _eval(spec: dict, x: np.ndarray, xd: np.ndarray):
    """d (N,), ∇d (N, 3), ẋᵀ∇²dẋ (N,) at the rows of x, ẋ."""
    shape, prm = pack_obstacle(spec)
    p = np.zeros(16)
    p[: len(prm)] = prm
    d, g, c = np.empty(len(x)), np.empty((len(x), 3)), np.empty(len(x))
    for i in range(len(x)):
        d[i], c[i] = obstacle_distance(shape, p, np.ascontiguousarray(x[i]), np.ascontiguousarray(xd[i]), g[i])
    return d, g, c


def fd_check(spec: dict, x: np.ndarray, xd: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """∇d vs central differences of d; the curvature vs the second difference of d along ẋ."""
    d, g, curv = _eval(spec, x, xd)
    fd = np.stack([(_eval(spec, x + h * e, xd)[0] - _eval(spec, x - h * e, xd)[0]) / (2 * h) for e in np.eye(3)], 1)
    np.testing.assert_allclose(g, fd, atol=1e-6)
    h2 = 1e-4
    sec = (_eval(spec, x + h2 * xd, xd)[0] - 2 * d + _eval(spec, x - h2 * xd, xd)[0]) / h2**2
    np.testing.assert_allclose(curv, sec, atol=1e-4 * (1 + np.abs(sec).max()))
    return d


def test_sphere_distance():
    rng = np.random.default_rng(4)
    c = rng.normal(size=3)
    x = c + _unit(rng, 40) * rng.uniform(0.05, 1.0, size=(40, 1))
    d = fd_check({"shape": "sphere", "center": c.tolist(), "radius": 0.3}, x, rng.normal(size=(40, 3)))
    np.testing.assert_allclose(d, np.linalg.norm(x - c, axis=1) - 0.3, atol=1e-12)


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
    local = _box_points(rng, h, region)
    x = local @ R.T + c
    xd = rng.normal(size=x.shape)
    spec = {"shape": "box", "center": c.tolist(), "half_extents": h.tolist(), "R": R.tolist()}
    d = fd_check(spec, x, xd)
    # independent: outside = distance to the clamped point; inside = −(distance to the nearest face)
    if region == "inside":
        ref = -np.min(h - np.abs(local), axis=1)
    else:
        ref = np.linalg.norm(local - np.clip(local, -h, h), axis=1)
    np.testing.assert_allclose(d, ref, atol=1e-12)
    if region in ("edge", "corner"):
        assert np.abs(_eval(spec, x, xd)[2]).max() > 1e-3  # the curvature term is really exercised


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
    x = c + a[:, None] * axis + rho[:, None] * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    spec = {"shape": "cylinder", "center": c.tolist(), "axis": (2.0 * axis).tolist(), "radius": R, "half_length": h}
    d = fd_check(spec, x, rng.normal(size=x.shape))  # the axis is normalised when packed
    if region.startswith("inside"):
        ref = -np.minimum(R - rho, h - np.abs(a))
    else:  # distance to the projection onto the solid cylinder
        proj = c + np.clip(a, -h, h)[:, None] * axis + np.minimum(rho, R)[:, None] * (
            np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
        ref = np.linalg.norm(x - proj, axis=1)
    np.testing.assert_allclose(d, ref, atol=1e-12)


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
    x = p0 + s[:, None] * e + rho[:, None] * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    d = fd_check({"shape": "capsule", "p0": p0.tolist(), "p1": p1.tolist(), "radius": 0.1}, x, rng.normal(size=x.shape))
    # independent: brute-force minimum over a fine sampling of the segment
    grid = p0 + np.linspace(0, 1, 200001)[:, None] * e
    ref = np.array([np.sqrt(((grid - p) ** 2).sum(1).min()) for p in x])
    np.testing.assert_allclose(d, ref - 0.1, atol=1e-9)


@pytest.mark.parametrize("spec, needle", [
    ({"shape": "sphere", "center": [0, 0], "radius": 0.1}, "center"),
    ({"shape": "sphere", "center": [0, 0, 0], "radius": -0.1}, "radius"),
    ({"shape": "box", "center": [0, 0, 0], "half_extents": [0.1, 0.1, 0.1], "R": [[2, 0, 0], [0, 1, 0], [0, 0, 1]]},
     "rotation"),
    ({"shape": "cylinder", "center": [0, 0, 0], "axis": [0, 0, 0], "radius": 0.1, "half_length": 0.1}, "axis"),
])
def test_bad_obstacles_name_the_field(spec, needle):
    with pytest.raises(ValueError, match=needle):
        pack_obstacle(spec)


def test_plane_distance_is_the_signed_height_above_it():
    spec = {"shape": "plane", "point": [0.1, 0.2, 0.05], "normal": [0.0, 0.0, 2.0]}  # normalised by the packer
    rng = np.random.default_rng(3)
    x, xd = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    d, g, c = _eval(spec, x, xd)
    np.testing.assert_allclose(d, x[:, 2] - 0.05, atol=1e-15)
    np.testing.assert_allclose(g, np.tile([0.0, 0.0, 1.0], (50, 1)))
    assert (c == 0).all()
    with pytest.raises(ValueError) as exc:
        pack_obstacle({"shape": "plane", "point": [0, 0, 0], "normal": [0, 0, 0]})
    assert_names(exc.value, "normal", "zero")


def test_every_registered_shape_has_gradient_and_curvature_of_its_distance():
    """Derived from the registry: each shape's example obstacle, its distance's gradient and
    ẋᵀ∇²dẋ against finite differences at points around it (a new shape is covered by adding it)."""
    from rmpcli.engine.registry import OBSTACLE_EXAMPLES, OBSTACLE_SHAPES

    assert set(OBSTACLE_EXAMPLES) == set(OBSTACLE_SHAPES)
    rng = np.random.default_rng(11)
    for shape, spec in OBSTACLE_EXAMPLES.items():
        centre = np.asarray(spec.get("center", spec.get("point", spec.get("p0"))), float)
        x = centre + rng.normal(0, 0.15, (40, 3))
        xd = rng.normal(0, 0.5, (40, 3))
        d = fd_check(spec, x, xd)
        assert np.isfinite(d).all() and (d > 0).any(), shape
