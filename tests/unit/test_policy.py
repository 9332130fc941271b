"""Tree specs, the compiled policy, and a hand-designed tree on the real Panda kinematics."""

import re

import numpy as np
import pytest
from helpers import assert_names

from rmpcli.config.compose import compose
from rmpcli.engine.registry import LEAF_TYPES
from rmpcli.errors import ConfigError
from rmpcli.policy import build_policy, validate_tree_spec
from rmpcli.robots.panda import PandaModel

CPS = ["gripper", "finger_left", "finger_right"]


def _validate(leaves, obstacles=None, subtasks=CPS):
    return validate_tree_spec({"leaves": leaves, "obstacles": obstacles or {}}, control_points=CPS,
                              n_spheres=13, subtasks=subtasks)


@pytest.mark.parametrize(
    ("leaves", "parts"),
    [  # the key, the bad value, and what is valid; a suggestion is quoted, apart from the list of valid types
        ({"a": {"type": "learnd", "subtask": "gripper"}}, ["tree.leaves.a.type", "learnd", "'learned'"]),
        ({"a": {"type": "damping", "gian": 1.0}}, ["tree.leaves.a", "'gian'", "'gain'"]),
        ({"a": {"type": "learned", "subtask": "wrist"}}, ["tree.leaves.a.subtask", "wrist", "gripper"]),
        ({"a": {"type": "goal_attractor", "point": "elbow", "goal": [0, 0, 0]}},
         ["tree.leaves.a.point", "elbow", "gripper"]),
        ({"a": {"type": "goal_attractor", "point": "gripper", "goal": [0, 0]}},
         ["tree.leaves.a.goal", "[0, 0]", re.compile(r"\b3\b")]),
        ({"a": {"type": "collision", "obstacle": "ball"}}, ["tree.leaves.a.obstacle", "ball", "tree.obstacles"]),
    ],
)
def test_bad_tree_specs_name_the_leaf_and_what_is_valid(leaves, parts):
    with pytest.raises(ConfigError) as exc:
        _validate(leaves)
    assert_names(exc.value, *parts)


def test_unknown_leaf_type_lists_the_registry():
    with pytest.raises(ConfigError) as exc:
        _validate({"a": {"type": "magic"}})
    for kind in LEAF_TYPES:
        assert kind in str(exc.value)


def test_learned_leaf_without_artifact_is_refused():
    with pytest.raises(ConfigError) as exc:
        _validate({"g": {"type": "learned", "subtask": "gripper"}}, subtasks=[])
    assert_names(exc.value, "tree.leaves.g.subtask", "gripper")


def test_defaults_are_filled_in():
    spec = _validate({"d": {"type": "damping"}})
    assert spec["leaves"]["d"] == {"type": "damping", "gain": 1.0, "weight": 0.01}


@pytest.fixture(scope="module")
def hand_policy():
    cfg = compose(["robot=panda", "tree=hand_designed"])
    from omegaconf import OmegaConf

    spec_in = OmegaConf.to_container(cfg.tree, resolve=True)
    model = PandaModel.from_config(cfg.robot)
    spec = validate_tree_spec(spec_in, control_points=model.point_names[:3], n_spheres=model.n_spheres,
                              subtasks=[])
    return build_policy(spec, model, {}, np.eye(4)), spec


def test_hand_designed_tree_reaches_the_goal_within_joint_limits(hand_policy):
    policy, spec = hand_policy
    model = policy.model
    goal = np.asarray(spec["leaves"]["reach"]["goal"])
    rng = np.random.default_rng(0)
    lo, hi = model.lower, model.upper
    q = lo + (hi - lo) * rng.uniform(0.25, 0.75, size=(4, 7))
    qd = np.zeros_like(q)
    traj = []
    for _ in range(2000):  # semi-implicit Euler, dt = 5 ms, 10 s
        qd = qd + 0.005 * policy(q, qd)
        q = q + 0.005 * qd
        traj.append(q)
    traj = np.stack(traj)
    assert np.isfinite(traj).all()
    margin = np.minimum(traj - lo, hi - traj).min()
    assert margin > 0, f"joint-limit violation: margin {margin}"
    x, _, _ = model.forward(q)
    dist = np.linalg.norm(x[:, 0] - goal, axis=1)
    assert dist.max() < 0.02, dist  # m, after 10 s
