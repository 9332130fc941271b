"""The training tree (rmpcli/learn/tree_torch.py) against the compiled engine, the one implementation users run.

Independent answers: the engine's kernels (f, M and q̈ of every leaf type a tree can hold, at random states),
pybullet's and pytorch-kinematics' forward kinematics, and central finite differences of the engine's q̈ in a
metric weight against the training tree's autograd gradient.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers_kinematics import pybullet_gripper

from rmpcli.bench.synthetic import READY_Q, synthetic_policy
from rmpcli.engine.registry import OBSTACLE_EXAMPLES
from rmpcli.learn.tree_torch import TorchTree
from rmpcli.robots.panda import PandaModel

SHAPES = ("sphere", "capsule", "cylinder", "box", "plane")


def _obstacles(rng) -> dict:
    """Every obstacle shape, in the base frame and in the object frame, near the arm's ready pose."""
    out = {}
    for shape in SHAPES:
        for frame in ("base", "object"):
            o = {**OBSTACLE_EXAMPLES[shape], "frame": frame}
            near = [0.4, 0.0, 0.3] if frame == "object" else [0.0, 0.0, 0.0]  # the object frame is ~ there
            for k in ("center", "p0", "p1", "point"):
                if k in o:
                    o[k] = (np.asarray(o[k]) - near + rng.normal(0, 0.03, 3)).tolist()
            if shape == "plane" and frame == "object":
                o["point"] = [0.0, 0.0, 0.05]  # the lowest sphere centre at the ready pose is 0.09 m off it
            out[f"{shape}_{frame}"] = o
    return out


EXTRA = {"reach": {"type": "goal_attractor", "point": "finger_left", "goal": [0.45, 0.05, 0.35], "frame": "base"},
         "reach_o": {"type": "goal_attractor", "point": "gripper", "goal": [0.05, 0.05, 0.05], "frame": "object"},
         "caps": {"type": "velocity_cap"}, "post": {"type": "posture", "target": list(READY_Q)}}


@pytest.fixture(scope="module", params=[False, True], ids=["no_warp", "warp"])
def trees(request):
    """A policy holding every leaf type (a learned leaf with the identity metric among them; with and without
    residual warps) and its training tree."""
    rng = np.random.default_rng(3)
    pol = synthetic_policy(obstacles=_obstacles(rng), extra_leaves=EXTRA, warp=request.param,
                           identity_metric=("finger_right",))
    return pol, TorchTree(pol.program)


def _states(pol, rng, n=48):
    m = pol.model
    q = np.clip(np.asarray(READY_Q) + rng.uniform(-0.6, 0.6, (n, 7)), m.lower + 0.01, m.upper - 0.01)
    return q, rng.normal(0, 0.7, (n, 7))


def _pose(pol, n):
    T = pol.object_pose
    return torch.as_tensor(T[:, :3, :3]).expand(n, 3, 3), torch.as_tensor(T[:, :3, 3]).expand(n, 3)


def test_every_leaf_type_gives_the_engines_f_and_m(trees):
    pol, tree = trees
    q, qd = _states(pol, np.random.default_rng(0))
    R, t = _pose(pol, len(q))
    kinds_seen = set()
    for name, kind in zip(pol.program.names, pol.program.kinds, strict=True):
        f, M = pol.root_rmp(q, qd, leaves=[name])
        ft, Mt = tree.root(torch.as_tensor(q), torch.as_tensor(qd), R, t, enable=pol.program.mask([name]))
        assert np.abs(f).max() > 1e-3, name  # the leaf acts at these states
        np.testing.assert_allclose(ft.detach().numpy(), f, rtol=0, atol=1e-12 * np.abs(f).max(), err_msg=name)
        np.testing.assert_allclose(Mt.detach().numpy(), M, rtol=0, atol=1e-12 * np.abs(M).max(), err_msg=name)
        kinds_seen.add(kind)
    assert kinds_seen == {"learned", "goal_attractor", "joint_limit", "damping", "velocity_cap", "posture",
                          "collision"}


def test_the_whole_trees_qdd_is_the_engines_to_1e_9(trees):
    """q̈ of the learned leaves with each hand-designed leaf, and of the whole tree, at states where the
    root metric is not near singular (cond < 1e6: a sphere deep inside an obstacle makes it 1e9, and then
    any two solvers differ by cond × rounding; f and M themselves agree there, test above)."""
    pol, tree = trees
    q, qd = _states(pol, np.random.default_rng(1), 96)
    R, t = _pose(pol, len(q))
    base = ["gripper", "finger_left", "finger_right", "damping"]
    for name in [None, *pol.program.names]:
        leaves = pol.program.names if name is None else sorted(set(base + [name]), key=pol.program.names.index)
        M = pol.root_rmp(q, qd, leaves=leaves)[1]
        ok = np.linalg.cond(M) < 1e6
        assert ok.sum() >= 8, (name, ok.sum())
        ref = pol(q[ok], qd[ok], leaves=leaves)
        got = tree.qdd(torch.as_tensor(q[ok]), torch.as_tensor(qd[ok]), R[ok], t[ok],
                       enable=pol.program.mask(leaves)).detach().numpy()
        assert np.abs(got - ref).max() <= 1e-9 * max(1.0, np.abs(ref).max()), name


def test_its_kinematics_are_the_engines_pybullets_and_pytorch_kinematics():
    import pytorch_kinematics as pk

    model = PandaModel.from_config({})
    tree = TorchTree(synthetic_policy().program)
    rng = np.random.default_rng(2)
    q = np.clip(np.asarray(READY_Q) + rng.uniform(-1, 1, (16, 7)), model.lower, model.upper)
    qd = rng.normal(0, 1, (16, 7))
    X, XD, J, JD = (a.detach().numpy() for a in tree.fk(torch.as_tensor(q), torch.as_tensor(qd)))
    x_e, J_e, JD_e = model.chain.forward(q, qd)
    np.testing.assert_allclose(X, x_e, rtol=0, atol=1e-14)
    np.testing.assert_allclose(J, J_e, rtol=0, atol=1e-14)
    np.testing.assert_allclose(JD, JD_e, rtol=0, atol=1e-13)
    np.testing.assert_allclose(XD, np.einsum("bpkn,bn->bpk", J_e, qd), rtol=0, atol=1e-14)
    assert np.abs(X[:, 0] - pybullet_gripper(q)).max() < 1e-6  # pybullet's precision
    chain = pk.build_chain_from_urdf(model.urdf_text).to(dtype=torch.float64)
    names = chain.get_joint_parameter_names()
    th = torch.zeros(len(q), len(names), dtype=torch.float64)
    for j, n in enumerate(names):
        th[:, j] = torch.as_tensor(q[:, model.joint_names.index(n)]) if n in model.joint_names else model.finger_opening
    frames = chain.forward_kinematics(th)
    for k, (link, off) in enumerate(zip(model.point_links, model.offsets, strict=True)):
        T = frames[link].get_matrix().numpy()
        assert np.abs(X[:, k] - (T[:, :3, :3] @ off + T[:, :3, 3])).max() < 1e-6, link  # pk's float32 origins


def test_the_gradient_in_a_metric_weight_is_the_engines_finite_difference():
    """d(wᵀq̈)/dθ by autograd through the training tree against central differences of the compiled engine's
    q̈ with the packed weight θ moved by ±h (the engine knows nothing of torch)."""
    pol = synthetic_policy()
    tree = TorchTree(pol.program)
    q, qd = _states(pol, np.random.default_rng(4), 6)
    R, t = _pose(pol, len(q))
    w = np.random.default_rng(5).normal(size=q.shape)
    out = (tree.qdd(torch.as_tensor(q), torch.as_tensor(qd), R, t) * torch.as_tensor(w)).sum()
    out.backward()
    arrays = list(pol.program.arrays)
    packed = arrays[9]  # lrn_w: every metric's Wᵀ and biases
    layers = np.asarray(arrays[10])
    rng = np.random.default_rng(6)
    checked = 0
    for g, leaf in enumerate(tree.metrics):
        for li in range(len(leaf) // 2):
            n_in, n_out, wto, bo = (int(v) for v in layers[np.asarray(pol.program.arrays[3])[g, 3] + li])
            WT, b = leaf[2 * li], leaf[2 * li + 1]
            for (i, j) in [(int(rng.integers(n_in)), int(rng.integers(n_out))) for _ in range(2)]:
                for idx, grad in ((wto + i * n_out + j, WT.grad[i, j]), (bo + j, b.grad[j])):
                    h = 1e-6
                    vals = []
                    for sgn in (1, -1):
                        packed[idx] += sgn * h
                        vals.append(float((pol(q, qd) * w).sum()))
                        packed[idx] -= sgn * h
                    fd = (vals[0] - vals[1]) / (2 * h)
                    assert abs(float(grad) - fd) <= 1e-5 * max(1.0, abs(fd)), (g, li, idx)
                    checked += 1
    assert checked >= 24
