"""Inputs a robot must never act on: ``policy(q, qd, object_pose)`` refuses NaN, inf, q far outside
the joint limits and poses that are not rigid transforms, naming the argument and the index, before
any arithmetic; a q̈ that is not finite is refused on the way out."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import assert_names
from omegaconf import OmegaConf

from rmpcli.config.compose import compose
from rmpcli.policy import build_policy
from rmpcli.robots.panda import PandaModel
from rmpcli.tree_spec import validate_tree_spec


@pytest.fixture(scope="module")
def policy():
    cfg = compose(["robot=panda", "tree=hand_designed"])
    model = PandaModel.from_config(cfg.robot)
    spec = validate_tree_spec(OmegaConf.to_container(cfg.tree, resolve=True), control_points=model.point_names[:3],
                              n_spheres=model.n_spheres, subtasks=[])
    return build_policy(spec, model, {}, np.eye(4))


Q = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])


def test_a_good_state_passes(policy):
    assert np.isfinite(policy(Q, np.zeros(7))).all()


@pytest.mark.parametrize(("arg", "j", "value", "parts"), [  # the argument and index, the value, the joint (1-based)
    ("q", 3, np.nan, ["q[3]", "nan", "joint 4"]),
    ("qd", 6, np.inf, ["qd[6]", "inf", "joint 7"]),
    ("q", 5, 4.0, ["q[5]", "4.0", "joint 6", "-0.0175", "3.7525", "0.1"]),  # ... its limits and the margin
    ("q", 0, -3.2, ["q[0]", "-3.2", "joint 1", "-2.8973"]),
])
def test_a_bad_state_names_the_argument_and_index(policy, arg, j, value, parts):
    q, qd = Q.copy(), np.zeros(7)
    (q if arg == "q" else qd)[j] = value
    with pytest.raises(ValueError) as err:
        policy(q, qd)
    assert_names(err.value, *parts)


def test_in_a_batch_the_row_is_named(policy):
    q = np.stack([Q, Q, Q])
    q[2, 1] = np.nan
    with pytest.raises(ValueError) as err:
        policy(q, np.zeros_like(q))
    assert_names(err.value, "q[2, 1]", "nan")


def test_within_the_margin_outside_a_limit_still_evaluates(policy):
    q = Q.copy()
    q[5] = policy.model.upper[5] + 0.05  # a slightly overshooting reading: the joint-limit leaf pushes it back
    assert np.isfinite(policy(q, np.zeros(7))).all()


@pytest.mark.parametrize(("change", "needle"), [  # besides the argument, object_pose: what is wrong with it
    ((0, 3, np.nan), "NaN"),
    ((3, 0, 0.1), "[0, 0, 0, 1]"),  # the last row it must have
    ((0, 0, 1.001), "rigid"),
    ((2, 2, -1.0), "rigid"),  # a reflection: det R = -1
])
def test_a_pose_that_is_not_rigid_is_refused(policy, change, needle):
    T = np.eye(4)
    i, j, v = change
    T[i, j] = v
    before = policy.object_pose.copy()
    with pytest.raises(ValueError) as err:
        policy(Q, np.zeros(7), object_pose=T)
    assert_names(err.value, "object_pose", needle)
    assert np.array_equal(policy.object_pose, before)  # the pose in effect is unchanged


def test_a_non_finite_output_is_refused():
    """A damping leaf of gain 1e308 (finite, accepted by the spec) overflows q̈ = -gain·q̇ to -inf."""
    model = PandaModel.from_config(compose(["robot=panda"]).robot)
    spec = validate_tree_spec({"leaves": {"d": {"type": "damping", "gain": 1e308, "weight": 1.0}}},
                              control_points=model.point_names[:3], n_spheres=model.n_spheres, subtasks=[])
    pol = build_policy(spec, model, {}, np.eye(4))
    assert np.isfinite(pol(Q, np.full(7, 1e-300))).all()
    with pytest.raises(ValueError) as err:
        pol(Q, np.full(7, 10.0))
    assert_names(err.value, "q̈", "joint 1")
