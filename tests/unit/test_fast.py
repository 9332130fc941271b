"""FastPolicy (numpy) against the torch path: every supported leaf, batched object poses,
states near joint limits and near/inside obstacles, float32, unsupported trees, resolve."""

import numpy as np
import pytest
import torch

from rmpcli.bench.perf import READY_Q, synthetic_learned_parts
from rmpcli.policy import build_policy, validate_tree_spec
from rmpcli.rmp.core import resolve as torch_resolve
from rmpcli.rmp.fast import FastPolicy, _fk, resolve
from rmpcli.rmp.leaves import Damping
from rmpcli.rmp.taskmaps import JointCoordinate, Obstacle, Sphere, SphereDistance
from rmpcli.robots.panda import PandaModel

EPS64 = np.finfo(np.float64).eps
SHIFT = np.array([0.0, 0.02, 0.05])  # goal shift of the learned leaves (object frame, m)
LEARNED = ["gripper", "finger_left", "finger_right"]


def _rel(a, ref):
    """Per-row max |a − ref| / (1 + max |ref|), rows along axis 0."""
    ax = tuple(range(1, ref.ndim))
    return np.abs(a - ref).max(ax) / (1.0 + np.abs(ref).max(ax))


def _rot(rng, n):
    """n random rotation matrices (n, 3, 3)."""
    q, r = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    q = q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    q[np.linalg.det(q) < 0, :, 0] *= -1
    return q


@pytest.fixture(scope="module")
def model():
    return PandaModel.from_config({})


@pytest.fixture(scope="module")
def setup(model):
    """Policy with every supported leaf type and all four obstacle shapes next to the ready pose."""
    with torch.no_grad():
        x, _, _ = model.forward(torch.tensor([READY_Q], dtype=torch.float64))
    x = x[0].numpy()  # (P, 3): control points, then the 13 sphere centres
    s0 = model.n_control_points
    obstacles = {
        "ball": {"shape": "sphere", "center": (x[s0 + 10] + [0.08, 0.0, 0.0]).tolist(), "radius": 0.05},
        "crate": {"shape": "box", "center": (x[s0 + 5] + [0.0, 0.1, 0.0]).tolist(), "half_extents": [0.05, 0.04, 0.08],
                  "R": _rot(np.random.default_rng(3), 1)[0].tolist()},
        "pole": {"shape": "cylinder", "center": (x[s0 + 3] + [0.0, 0.0, 0.12]).tolist(), "axis": [1.0, 0.3, 0.0],
                 "radius": 0.04, "half_length": 0.10},
        "rail": {"shape": "capsule", "p0": (x[s0 + 8] + [-0.1, -0.1, 0.05]).tolist(),
                 "p1": (x[s0 + 8] + [0.1, -0.05, 0.1]).tolist(), "radius": 0.03},
    }
    leaves = {n: {"type": "learned", "subtask": n, "damping": 10.0} for n in LEARNED}
    leaves["joint_limits"] = {"type": "joint_limit", "active_distance": 0.2, "weight": 1.0, "gain": 1.0,
                              "damping": 10.0}
    for o in obstacles:
        leaves[f"avoid_{o}"] = {"type": "collision", "obstacle": o, "active_distance": 0.1}
    leaves["reach"] = {"type": "goal_attractor", "point": "gripper", "goal": [0.5, 0.1, 0.4], "frame": "base"}
    leaves["align"] = {"type": "goal_attractor", "point": "finger_left", "goal": [0.0, 0.03, 0.1], "frame": "object",
                       "gain": 1.0, "metric_scalar": 2.0}
    leaves["vcap"] = {"type": "velocity_cap", "gain": 5.0}
    leaves["damping"] = {"type": "damping", "gain": 1.0, "weight": 0.01}
    spec = validate_tree_spec({"leaves": leaves, "obstacles": obstacles}, control_points=model.point_names[:s0],
                              n_spheres=model.n_spheres, subtasks=LEARNED)
    # default pose: rotated object frame with the gripper's curve starting at the ready pose
    R = _rot(np.random.default_rng(1), 1)[0]
    start = np.array([0.12, -0.08, 0.10])
    t = x[0] - R @ (start + SHIFT)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = R, t
    learned = {}
    # two metric leaves of different sizes (two groups) and one identity-metric leaf
    for i, (n, T, met) in enumerate([("gripper", 80, True), ("finger_left", 50, True), ("finger_right", 50, False)]):
        start_i = R.T @ (x[i] - t) - SHIFT
        learned[n] = synthetic_learned_parts(start_i, n_centers=T, metric=met, seed=i, sigma=0.015,
                                             goal_shift=SHIFT)
    return build_policy(spec, model, learned, pose), learned


def _states(model, policy, learned, rng):
    """q (B, 7), q̇ (B, 7), object poses (B, 4, 4): uniform, near the limits, near the obstacles."""
    lo, hi = model.lower.numpy(), model.upper.numpy()
    q_u = lo + (hi - lo) * rng.uniform(size=(200, 7))
    q_l = lo + (hi - lo) * rng.uniform(size=(80, 7))
    for q in q_l:  # 1–3 joints within 8 cm of a limit, some up to 2 cm beyond it
        js = rng.choice(7, size=rng.integers(1, 4), replace=False)
        off = rng.uniform(-0.02, 0.08, size=len(js))
        q[js] = np.where(rng.uniform(size=len(js)) < 0.5, lo[js] + off, hi[js] - off)
    q_o = np.clip(np.asarray(READY_Q) + rng.normal(0.0, 0.25, size=(120, 7)), lo + 0.01, hi - 0.01)
    q = np.concatenate([q_u, q_l, q_o])
    b = len(q)
    qd = rng.normal(0.0, 0.5, size=(b, 7))
    with torch.no_grad():
        x, _, _ = model.forward(torch.as_tensor(q))
    xg = x[:, 0].numpy()
    R = _rot(rng, b)
    near = rng.uniform(size=b) < 0.6  # the gripper near its demonstration (learned leaves active)
    zeta = learned["gripper"].centers[rng.integers(0, len(learned["gripper"].centers), size=b)]
    zeta = zeta + rng.normal(0.0, 0.01, size=(b, 3))
    t_near = xg - np.einsum("bij,bj->bi", R, SHIFT + zeta)
    t_far = policy.default_pose[:3, 3] + rng.normal(0.0, 0.2, size=(b, 3))
    T = np.tile(np.eye(4), (b, 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = np.where(near[:, None], t_near, t_far)
    return q, qd, T


@pytest.fixture(scope="module")
def data(model, setup):
    policy, learned = setup
    q, qd, T = _states(model, policy, learned, np.random.default_rng(0))
    policy.set_object_pose(T)
    qt, qdt = torch.as_tensor(q), torch.as_tensor(qd)
    with torch.no_grad():
        qdd = policy.tree.evaluate(qt, qdt).numpy()
        f, M = policy.tree.root_rmp(qt, qdt)
        parts = policy.tree.evaluate_parts(qt, qdt)
        per_leaf = {n: tuple(a.numpy() for a in policy.tree.root_rmp(qt, qdt, include=[n]))
                    for n in policy.tree.leaf_names}
    policy.set_object_pose(policy.default_pose)
    return {"q": q, "qd": qd, "T": T, "qdd": qdd, "f": f.numpy(), "M": M.numpy(), "parts": parts,
            "per_leaf": per_leaf}


def test_states_cover_limits_obstacles_and_learned_leaves(setup, data, model):
    policy, _ = setup
    q, space = data["q"], data["parts"].leaf_space
    margin = np.minimum(q - model.lower.numpy(), model.upper.numpy() - q).min(1)
    assert (margin < 0.2).sum() > 100 and (margin < 0).sum() >= 5
    b = len(q)
    for o in ("ball", "crate", "pole", "rail"):
        clear = space[f"avoid_{o}"]["y"].numpy().reshape(b, -1).min(1)  # m, per state
        assert (clear < 0).sum() >= 3, o  # penetrating
        assert ((clear > 0) & (clear < 0.1)).sum() >= 3, o  # inside the active distance
    ls = policy.tree.leaf("gripper").leaf.potential
    dist = torch.cdist(space["gripper"]["y"], ls.centers).min(1).values.numpy()
    assert (dist < 0.03).sum() > 100  # learned leaf evaluated near its demonstration


def test_float64_matches_the_torch_path(setup, data):
    policy, _ = setup
    fast = FastPolicy.from_policy(policy)
    fast.set_object_pose(data["T"])
    q, qd = data["q"], data["qd"]
    for name, (f_ref, M_ref) in data["per_leaf"].items():
        f, M = fast.root_rmp(q, qd, [name])
        assert _rel(f, f_ref).max() < 1e-10 and _rel(M, M_ref).max() < 1e-10, name
    qdd = fast.evaluate(q, qd)
    ref = data["qdd"]
    err = np.abs(qdd - ref).max(1)
    # f and M agree to ~1e-13 relative; the solve M⁻¹f is only defined to ~cond(M)·eps·|q̈|
    # (torch's own Cholesky solve and LAPACK's differ by that much on the same M), which exceeds
    # 1e-6 rad/s² only near the limits/obstacles, where |q̈| ~ 1e3–1e5 and cond(M) ~ 1e6–1e8
    cond = np.linalg.cond(data["M"])
    mag = np.abs(ref).max(1)
    tol = 1e-6 + cond * EPS64 * mag
    assert (err <= tol).all(), (err.max(), err[err > tol], cond[err > tol])
    assert (err / mag).max() < 1e-7
    well = cond * mag < 1e9
    assert well.sum() > 0.4 * len(q)
    assert err[well].max() <= 1e-6


def test_float32_agrees_loosely(setup, data):
    policy, _ = setup
    fast = FastPolicy.from_policy(policy, dtype=np.float32)
    fast.set_object_pose(data["T"])
    q, qd = data["q"], data["qd"]
    f, M = fast.root_rmp(q, qd)
    assert f.dtype == np.float32 and M.dtype == np.float32
    rel_f, rel_m = _rel(f, data["f"]), _rel(M, data["M"])
    # ~1e-6 typically; up to ~1e-4 at contact, where the clearance s ~ 1 mm carries float32's
    # absolute error of the distances (~1e-8 m) into the barrier's h(s) ~ 1/s
    assert np.median(rel_f) < 1e-5 and np.median(rel_m) < 1e-5
    assert rel_f.max() < 1e-3 and rel_m.max() < 1e-3, (rel_f.max(), rel_m.max())
    qdd = fast.evaluate(q, qd)
    assert qdd.dtype == np.float32 and np.isfinite(qdd).all()
    ref = data["qdd"]
    cond = np.linalg.cond(data["M"])
    well = cond < 1e4  # float32 q̈ is only meaningful for a well-conditioned root metric
    assert well.sum() > 0.3 * len(q)
    err = _rel(qdd[well], ref[well])
    assert err.max() < 1e-3, err.max()
    # and it is no worse than the torch path run in float32
    model32 = PandaModel.from_config({}, dtype=torch.float32)
    torch32 = build_policy(policy.spec, model32, setup[1], policy.default_pose)
    torch32.set_object_pose(data["T"])
    with torch.no_grad():
        t32 = torch32.tree.evaluate(torch.as_tensor(q, dtype=torch.float32),
                                    torch.as_tensor(qd, dtype=torch.float32)).double().numpy()
    err_t = _rel(t32[well], ref[well])
    assert np.median(err) <= 3 * np.median(err_t) and err.max() <= 3 * err_t.max(), (err.max(), err_t.max())


def test_object_pose_forms(setup, data):
    """(4, 4) pose, and a (2, 4, 4) pose serving 6 rows in consecutive groups (as the torch maps)."""
    policy, _ = setup
    fast = FastPolicy.from_policy(policy)
    q, qd = data["q"][200:206], data["qd"][200:206]
    qt, qdt = torch.as_tensor(q), torch.as_tensor(qd)
    for T in (data["T"][7], data["T"][10:12]):
        policy.set_object_pose(T)
        fast.set_object_pose(T)
        with torch.no_grad():
            f_ref, M_ref = policy.tree.root_rmp(qt, qdt)
        f, M = fast.root_rmp(q, qd)
        assert _rel(f, f_ref.numpy()).max() < 1e-10 and _rel(M, M_ref.numpy()).max() < 1e-10
    policy.set_object_pose(policy.default_pose)
    # from_policy picks up the policy's current (default) pose
    fresh = FastPolicy.from_policy(policy)
    with torch.no_grad():
        ref = policy.tree.evaluate(qt, qdt).numpy()
    assert np.abs(fresh.evaluate(q, qd) - ref).max() < 1e-6


def test_root_rmp_of_leaf_subsets(setup, data):
    """Learned and hand-designed subsets (as the simulator evaluates them) sum to the whole."""
    policy, _ = setup
    fast = FastPolicy.from_policy(policy)
    fast.set_object_pose(data["T"])
    q, qd = data["q"], data["qd"]
    hand = [n for n in policy.tree.leaf_names if n not in LEARNED]
    fl, ml = fast.root_rmp(q, qd, LEARNED)
    fh, mh = fast.root_rmp(q, qd, hand)
    ref_l = [sum(data["per_leaf"][n][i] for n in LEARNED) for i in (0, 1)]
    assert _rel(fl, ref_l[0]).max() < 1e-10 and _rel(ml, ref_l[1]).max() < 1e-10
    f, M = fast.root_rmp(q, qd)
    assert _rel(fl + fh, f).max() < 1e-12 and _rel(ml + mh, M).max() < 1e-12
    assert _rel(f, data["f"]).max() < 1e-10 and _rel(M, data["M"]).max() < 1e-10
    with pytest.raises(KeyError, match="nope"):
        fast.root_rmp(q, qd, ["nope"])


def test_kinematics_match_panda_model(model):
    rng = np.random.default_rng(5)
    lo, hi = model.lower.numpy(), model.upper.numpy()
    for b in (3, 40):  # both code paths of the chain product
        q = lo + (hi - lo) * rng.uniform(size=(b, 7))
        qd = rng.normal(size=(b, 7))
        fast = FastPolicy.from_policy(build_policy(
            validate_tree_spec({"leaves": {"d": {"type": "damping"}}}, control_points=model.point_names[:3],
                               n_spheres=model.n_spheres, subtasks=[]), model, {}, np.eye(4)))
        sel = fast._chain.select(list(range(model.n_points)), np.float64)
        x, xd, J, jd = _fk(fast._S3, np.ascontiguousarray(q.T), np.ascontiguousarray(qd.T), sel)
        with torch.no_grad():
            xt, Jt, jdt = model.forward(torch.as_tensor(q), torch.as_tensor(qd))
        assert np.abs(x.transpose(2, 1, 0) - xt.numpy()).max() < 1e-12
        assert np.abs(J.transpose(3, 1, 0, 2) - Jt.numpy()).max() < 1e-12
        assert np.abs(jd.transpose(2, 1, 0) - jdt.numpy()).max() < 1e-11
        assert np.abs(xd.transpose(2, 1, 0) - np.einsum("bpij,bj->bpi", Jt.numpy(), qd)).max() < 1e-12


def test_unsupported_trees_raise_naming_the_leaf(model):
    spec = validate_tree_spec({"leaves": {"damping": {"type": "damping"}}}, control_points=model.point_names[:3],
                              n_spheres=model.n_spheres, subtasks=[])
    policy = build_policy(spec, model, {}, np.eye(4))
    policy.tree.add_leaf("wrist_only", JointCoordinate(6), Damping())
    with pytest.raises(NotImplementedError, match="wrist_only"):
        FastPolicy.from_policy(policy)

    class Torus(Obstacle):
        def distance(self, x, xd):
            return Sphere([0.5, 0.0, 0.5], 0.1).distance(x, xd)

    policy = build_policy(spec, model, {}, np.eye(4))
    from rmpcli.rmp.leaves import CollisionAvoidance

    radii = model.sphere_radii.tolist()
    pts = [model.n_control_points + i for i in range(len(radii))]
    policy.tree.add_leaf("donut", SphereDistance(Torus(), radii), CollisionAvoidance(), parent=("fk", pts))
    with pytest.raises(NotImplementedError, match="donut.*Torus"):
        FastPolicy.from_policy(policy)
    with pytest.raises(ValueError, match="float64 or float32"):
        FastPolicy.from_policy(build_policy(spec, model, {}, np.eye(4)), dtype=np.int32)


def test_resolve_matches_core_resolve():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(40, 7, 7))
    M = A @ A.transpose(0, 2, 1) + 0.1 * np.eye(7)
    M[3] = 0.0
    M[3, 0, 0] = 1.0  # singular: pseudo-inverse
    M[5, :, 0] = M[5, 0, :] = 0.0  # semi-definite
    M[7] = -np.eye(7)  # not positive semi-definite
    M[9, 0, 0] = np.nan  # NaN row
    M[11] = np.diag([1e12, 1, 1, 1, 1, 1, 1e-3])  # pivot ratio below rcond: pseudo-inverse
    f = rng.normal(size=(40, 7))
    ref = torch_resolve(torch.as_tensor(f), torch.as_tensor(M)).numpy()
    out = resolve(f, M)
    assert np.isnan(out[9]).all() and np.isnan(ref[9]).all()
    keep = np.arange(40) != 9
    assert np.allclose(out[keep], ref[keep], rtol=1e-9, atol=1e-9)
    good = resolve(f[20:], M[20:])  # the batched fast path alone
    assert np.allclose(good, ref[20:], rtol=1e-9, atol=1e-9)
    assert np.allclose(resolve(f[7:8], M[7:8]), ref[7:8])  # nothing positive definite
