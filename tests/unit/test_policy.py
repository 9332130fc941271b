"""Tree specs, the compiled policy, and a hand-designed tree on the real Panda kinematics."""

import numpy as np
import pytest
import torch

from rmpcli.config.compose import compose
from rmpcli.errors import ConfigError
from rmpcli.policy import LEAF_SPECS, build_policy, validate_tree_spec
from rmpcli.robots.panda import PandaModel
from rmpcli.sim.point import rollout

CPS = ["gripper", "finger_left", "finger_right"]


def _validate(leaves, obstacles=None, subtasks=CPS):
    return validate_tree_spec({"leaves": leaves, "obstacles": obstacles or {}}, control_points=CPS,
                              n_spheres=13, subtasks=subtasks)


@pytest.mark.parametrize(
    ("leaves", "needle"),
    [
        ({"a": {"type": "learnd", "subtask": "gripper"}}, "did you mean 'learned'"),
        ({"a": {"type": "damping", "gian": 1.0}}, "'gian'"),
        ({"a": {"type": "learned", "subtask": "wrist"}}, "wrist"),
        ({"a": {"type": "goal_attractor", "point": "elbow", "goal": [0, 0, 0]}}, "gripper"),
        ({"a": {"type": "goal_attractor", "point": "gripper", "goal": [0, 0]}}, "3 numbers"),
        ({"a": {"type": "collision", "obstacle": "ball"}}, "ball"),
    ],
)
def test_bad_tree_specs_name_the_leaf_and_what_is_valid(leaves, needle):
    with pytest.raises(ConfigError, match=needle) as exc:
        _validate(leaves)
    assert "tree.leaves.a" in str(exc.value)


def test_unknown_leaf_type_lists_the_registry():
    with pytest.raises(ConfigError) as exc:
        _validate({"a": {"type": "magic"}})
    for kind in LEAF_SPECS:
        assert kind in str(exc.value)


def test_learned_leaf_without_artifact_is_refused():
    with pytest.raises(ConfigError, match="no learned artifact"):
        _validate({"g": {"type": "learned", "subtask": "gripper"}}, subtasks=[])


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
    lo, hi = model.lower.numpy(), model.upper.numpy()
    q0 = lo + (hi - lo) * rng.uniform(0.25, 0.75, size=(4, 7))
    ro = rollout(lambda q, qd: policy.tree.evaluate(q, qd), q0, dt=0.005, n_steps=2000, record_every=20)
    q = ro.x  # (S, B, 7)
    assert np.isfinite(q).all()
    margin = np.minimum(q - lo, hi - q).min()
    assert margin > 0, f"joint-limit violation: margin {margin}"
    with torch.no_grad():
        x, _, _ = model.forward(torch.as_tensor(q[-1]))
    dist = np.linalg.norm(x[:, 0].numpy() - goal, axis=1)
    assert dist.max() < 0.02, dist  # m, after 10 s
