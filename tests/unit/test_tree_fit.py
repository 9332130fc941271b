"""The fine-tune through the tree (rmpcli/learn/tree_fit.py): its demo targets, its warp pin, and that it learns.

Independent answers: the engine's warp displacement at the goal; a teacher tree whose own rollouts (by the
compiled engine) are the demonstrations, and a student (the teacher with its metrics disturbed) that the
fine-tune brings back toward them.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rmpcli.bench.synthetic import synthetic_policy
from rmpcli.engine.metric import MetricPack
from rmpcli.engine.warp import displacement_batch
from rmpcli.learn.learned_torch import metric
from rmpcli.learn.tree_fit import DemoPaths, TreeFitSettings, _pin_warps, blended, fine_tune
from rmpcli.learn.tree_torch import TorchTree


def test_a_blended_demo_ends_at_its_goal_and_keeps_its_start():
    rng = np.random.default_rng(0)
    paths = np.cumsum(rng.normal(0, 0.01, (2, 50, 3)), axis=1) + 0.05  # ends away from the origin
    d = DemoPaths(np.zeros((50, 7)), np.linspace(0, 1, 50), np.eye(4), paths)
    b = blended(d, 0.3)
    np.testing.assert_allclose(b.paths[:, -1], 0.0, atol=1e-15)
    seg = np.linalg.norm(np.diff(paths, axis=1), axis=-1)
    frac = np.concatenate([np.zeros((2, 1)), np.cumsum(seg, 1)], 1) / seg.sum(1, keepdims=True)
    early = frac <= 0.7
    np.testing.assert_array_equal(b.paths[early], paths[early])  # untouched before the last 30 %
    assert blended(d, 0.0) is d


def test_pinning_a_warp_puts_its_displacement_at_the_goal_back_to_zero():
    tree = TorchTree(synthetic_policy(warp=True).program)
    rng = np.random.default_rng(1)
    with torch.no_grad():
        for w in tree.warp_w:
            w += torch.as_tensor(rng.normal(0, 1e-3, tuple(w.shape)))
    before = [w.detach().clone() for w in tree.warp_w]
    _pin_warps(tree)
    for grp in tree.groups:
        for i, g in enumerate(grp["leaves"]):
            C, ell = grp["wc"][i].numpy(), float(grp["ell"][i])
            W = tree.warp_w[g].detach().numpy()
            d0, _ = displacement_batch(np.zeros((1, 3)), np.ascontiguousarray(C), np.ascontiguousarray(W), ell)
            assert np.abs(d0).max() < 1e-15
            change = W - before[g].numpy()  # the smallest change: every column along the kernels at the goal
            k0 = np.exp(-0.5 * (C * C).sum(1) / ell**2)
            for j in range(3):
                assert np.abs(change[:, j] - k0 * (k0 @ change[:, j]) / (k0 @ k0)).max() < 1e-15


@pytest.mark.slow
def test_the_fine_tune_brings_a_disturbed_tree_back_toward_its_teachers_paths():
    """The teacher's own rollouts from two starts are the demonstrations; the student (its metrics' last layers
    disturbed) follows them worse; 15 updates halve the student's training loss."""
    from rmpcli.engine.robot_rollout import RolloutSettings, rollout_robot

    teacher = synthetic_policy()
    names = ["gripper", "finger_left", "finger_right"]
    rng = np.random.default_rng(2)
    q0 = np.asarray([[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]]) + rng.normal(0, 0.05, (2, 7))
    pose = teacher.object_pose[0]
    st = RolloutSettings(dt=1e-3, learned_every=1, record_every=20, point_leaves={n: i for i, n in enumerate(names)})
    ro = rollout_robot(teacher, q0, np.stack([pose, pose]), np.full(2, 1.0), st)
    tree = TorchTree(teacher.program)
    offs = tree.lrn_f[:, 7:10].numpy()
    demos = []
    for r in range(2):
        x = ro.points[r]  # (S, G, 3) object frame minus the goal shift (the learned leaves' goals)
        ok = np.isfinite(x).all((1, 2))
        paths = np.moveaxis(x[ok], 0, 1) - offs[:, None]
        demos.append(DemoPaths(ro.q[r][ok], ro.t[ok], pose, paths))
    with torch.no_grad():  # the student
        for g in range(3):
            last = list(tree.metrics[g].parameters())[-2]
            last += torch.as_tensor(rng.normal(0, 0.05, tuple(last.shape)))
    settings = TreeFitSettings(updates=15, lr=3e-3, dt=0.02, horizon=1.0, end_blend=0.0)
    fit = fine_tune(tree, demos, settings)
    assert fit.loss_history[-1] < 0.5 * fit.loss_history[0]
    assert set(fit.metrics) == set(names) and fit.n_rollouts == 2
    # the exported weights, packed as the engine packs a stored metric, give the trained tree's L
    arch = {"type": "cholesky_mlp", "dim": 3, "hidden": [128, 64], "activation": "relu", "eps": 1e-3,
            "diag": "abs_plus_eps", "input_clamp": 1.5}
    Y = rng.normal(0, 0.05, (16, 1, 3))
    grp = tree.groups[0]
    for i, g in enumerate(grp["leaves"]):
        pack = MetricPack.from_arrays(arch, fit.metrics[names[g]])
        ps = list(tree.metrics[g].parameters())
        layers = [(ps[2 * k][None], ps[2 * k + 1][None]) for k in range(len(ps) // 2)]
        L, _ = metric(torch.as_tensor(Y), torch.zeros(16, 1, 3, dtype=torch.float64), layers, grp["shift"][i:i + 1],
                      grp["scale"][i:i + 1], grp["clamp"][i:i + 1], grp["eps"][i:i + 1])
        np.testing.assert_allclose(pack.L(Y[:, 0]), L[:, 0].detach().numpy(), rtol=0, atol=1e-12)
