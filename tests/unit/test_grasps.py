"""Grasp groups and rigid-hand goals (rmpcli/demos/grasps.py), against answers built independently: known
hand poses placed by scipy's rotations, scipy's own Kabsch (``Rotation.align_vectors``)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import assert_names
from scipy.spatial.transform import Rotation

from rmpcli.demos.grasps import (
    ControlPoints,
    Hand,
    check_reconcilable,
    group_grasps,
    rigid_fit,
    summary,
    symmetric_permutation,
)
from rmpcli.demos.views import learning_view, mean_final_q, subset
from rmpcli.errors import ConfigError, DemoError

NAMES = ["gripper", "finger_left", "finger_right"]
LINKS = ["panda_hand"] * 3
OFFSETS = np.array([[0.0, 0.0, 0.100], [0.0, 0.03999, 0.1034], [0.0, -0.03999, 0.1034]])  # conf/robot/panda.yaml
DOWN = Rotation.from_euler("x", 180, degrees=True)  # the hand pointing down, its approach axis along -z


def _ends(yaws_deg, rng, position_noise=0.0005):
    """(K, 3, 3) m: the hand points at the end of demos whose hands point down, turned by ``yaws_deg``
    about the approach axis, placed near one goal."""
    out = []
    for yaw in yaws_deg:
        R = (DOWN * Rotation.from_euler("z", yaw, degrees=True)).as_matrix()
        p = np.array([0.6, -0.4, 0.3]) + rng.normal(0, position_noise, 3)
        out.append(OFFSETS @ R.T + p)
    return np.array(out)


def _group(ends, choice="auto", prefer=0, symmetric=True, tol=0.025, travel=None):
    hand = Hand("panda_hand", np.array([0, 0, 1.0]), symmetric)
    return group_grasps(ControlPoints(NAMES, LINKS, OFFSETS), ends, hand, tolerance=tol, choice=choice,
                        prefer=lambda: prefer, travel=travel)


def test_a_half_turn_maps_the_fingers_onto_each_other_and_the_centre_onto_itself():
    assert symmetric_permutation(OFFSETS, np.array([0, 0, 1.0])).tolist() == [0, 2, 1]
    assert symmetric_permutation(OFFSETS, np.array([1.0, 0, 0])) is None  # turned about x the points land nowhere


def test_rigid_fit_recovers_a_known_pose_and_agrees_with_scipys_kabsch():
    rng = np.random.default_rng(0)
    R = Rotation.random(random_state=1).as_matrix()
    p = rng.normal(size=3)
    Rf, pf = rigid_fit(OFFSETS, OFFSETS @ R.T + p)
    assert np.allclose(Rf, R, atol=1e-9) and np.allclose(pf, p, atol=1e-9)
    noisy = OFFSETS @ R.T + p + rng.normal(0, 0.002, OFFSETS.shape)
    Rf, pf = rigid_fit(OFFSETS, noisy)
    want, _ = Rotation.align_vectors(noisy - noisy.mean(0), OFFSETS - OFFSETS.mean(0))
    assert np.allclose(Rf, want.as_matrix(), atol=1e-8)


def test_two_grasps_85_degrees_apart_give_goals_on_the_larger_groups_hand_pose():
    rng = np.random.default_rng(1)
    yaws = [-42.5 + d for d in (-6, -2, 0, 3, 5, 8)] + [42.5 + d for d in (-4, 0, 4, 7)]
    ends = _ends(yaws, rng)
    g = _group(ends)
    assert g.group.tolist() == [0] * 6 + [1] * 4 and not g.swapped.any() and g.chosen == 0
    # the goals are one rigid placement of the hand's points: their distances are the offsets' distances
    goals = np.array([g.goals[n] for n in NAMES])
    for i in range(3):
        for j in range(3):
            assert np.linalg.norm(goals[i] - goals[j]) == pytest.approx(np.linalg.norm(OFFSETS[i] - OFFSETS[j]),
                                                                        abs=1e-9)
    # ... near the group's own ends (independent: the group's mean yaw placed at its mean position)
    mean_pose = (DOWN * Rotation.from_euler("z", np.mean(yaws[:6]), degrees=True)).as_matrix()
    want = OFFSETS @ mean_pose.T + ends[:6].mean(axis=(0, 1)) - (OFFSETS @ mean_pose.T).mean(0)
    assert np.abs(goals - want).max() < 1e-3
    # the centre, on the turn axis, keeps every demo; the fingers only their group's
    assert g.used["gripper"].all()
    assert g.used["finger_left"].tolist() == [True] * 6 + [False] * 4 == g.used["finger_right"].tolist()
    total, twist = g.angles[1]
    assert twist == pytest.approx(np.mean(yaws[6:]) - np.mean(yaws[:6]), abs=1.0) and total == pytest.approx(twist,
                                                                                                         abs=1.0)
    lines = summary(g, NAMES, [f"d{k}" for k in range(10)], ("finger_left", "finger_right"))
    assert any("demos 7–10" in ln and "used by gripper only" in ln for ln in lines)
    assert any("goals from demos 1–6" in ln and "task.grasp=0 of 2" in ln for ln in lines)


def test_task_grasp_picks_the_other_group_and_an_absent_group_is_refused():
    rng = np.random.default_rng(2)
    ends = _ends([-40, -42, -45, -44, -41, -43, 44, 41, 40, 45], rng)
    g = _group(ends, choice=1)
    assert g.chosen == 1 and g.used["finger_left"].tolist() == [False] * 6 + [True] * 4
    with pytest.raises(ConfigError) as exc:
        _group(ends, choice=2)
    assert_names(exc.value, "task.grasp=2", "auto", "0..1")  # the override, and what is valid: 2 groups


def test_a_tie_goes_to_the_group_of_the_preferred_demo():
    rng = np.random.default_rng(3)
    ends = _ends([-40, -42, -45, 41, 44, 43], rng)
    assert _group(ends, prefer=4).used["finger_left"].tolist() == [False] * 3 + [True] * 3
    assert _group(ends, prefer=1).used["finger_left"].tolist() == [True] * 3 + [False] * 3


def test_a_half_turned_demo_is_the_same_grasp_with_its_finger_labels_swapped():
    rng = np.random.default_rng(4)
    yaws = [-3, 0, 2, 5, 1, 178, 182, 176, 180, 184]
    g = _group(_ends(yaws, rng))
    assert g.swapped.tolist() == [False] * 5 + [True] * 5 and (g.group == 0).all()
    assert all(g.used[n].all() for n in NAMES)
    # a tie of sides: the side whose joints travel less keeps its labels (its hand pose is the goal)
    g = _group(_ends(yaws, np.random.default_rng(4)), travel=np.array([3.0] * 5 + [0.5] * 5))
    assert g.swapped.tolist() == [True] * 5 + [False] * 5
    # the majority side keeps its labels whatever the travel
    g = _group(_ends([-3, 0, 2, 5, 1, -1, 178, 182, 176], np.random.default_rng(4)),
               travel=np.array([3.0] * 6 + [0.5] * 3))
    assert g.swapped.tolist() == [False] * 6 + [True] * 3
    # without the hand's symmetry the turned demos are another grasp (180° about the approach axis)
    plain = _group(_ends(yaws, np.random.default_rng(4)), symmetric=False)
    assert plain.group.tolist() == [0] * 5 + [1] * 5 and plain.angles[1][1] == pytest.approx(180, abs=5)


def test_ends_no_group_holds_half_of_are_refused_in_one_line_with_what_to_do():
    rng = np.random.default_rng(5)
    names = [f"demo_{k}" for k in range(9)]
    g = _group(_ends([-60, -58, -62, 0, 2, 60, 58, 62, 61], rng), symmetric=False)
    with pytest.raises(DemoError) as e:
        check_reconcilable(g, names, "auto", 0.02)
    # the tolerance that splits them, a demo of the largest group, and the way out: pick a group
    assert_names(e.value, "preprocess.grasp_tolerance", "0.02", "demo_5", "task.grasp")
    check_reconcilable(g, names, 1, 0.02)  # a group picked by hand is the user's call


def test_one_grasp_leaves_every_demo_to_every_leaf_and_the_goals_near_the_mean_end_points():
    rng = np.random.default_rng(6)
    ends = _ends([-5, -2, 0, 3, 4, 6], rng)
    g = _group(ends)
    assert (g.group == 0).all() and not g.swapped.any() and all(g.used[n].all() for n in NAMES)
    assert summary(g, NAMES, [str(k) for k in range(6)], None) == []
    for c, n in enumerate(NAMES):
        assert np.linalg.norm(g.goals[n] - ends[:, c].mean(0)) < 2e-4  # 5° of spread: < 0.2 mm off the means


def _demos_data(K=4, n=3):
    rng = np.random.default_rng(0)
    sub = {"x": rng.normal(size=(K * n, 3)), "v": rng.normal(size=(K * n, 3)), "u": rng.normal(size=(K * n, 3)),
           "t": np.tile(np.arange(n, dtype=float), K), "offsets": np.arange(0, K * n + 1, n),
           "shift": rng.normal(size=(K, 3)), "raw_x": rng.normal(size=(K * 5, 3)), "raw_t": np.zeros(K * 5),
           "raw_offsets": np.arange(0, K * 5 + 1, 5), "path_length": np.arange(K, dtype=float),
           "used": np.array([True, False, True, True]), "goal": np.zeros(3)}
    return {"demo_names": np.array([f"d{k}" for k in range(K)]), "duration": np.arange(1.0, K + 1),
            "speed": np.ones(K), "path_length": np.ones(K), "subtasks": {"g": sub},
            "joints": {"q": np.repeat(np.arange(K, dtype=float), n)[:, None] * np.ones(7),
                       "offsets": np.arange(0, K * n + 1, n), "raw_q": np.zeros((K * 5, 7)),
                       "raw_offsets": np.arange(0, K * 5 + 1, 5)}}


def test_the_learning_view_is_the_artifact_with_only_the_used_demos():
    from rmpcli.io import Artifact

    data = _demos_data()
    keep = data["subtasks"]["g"]["used"]
    view = learning_view(Artifact("demos", 2, {"subtasks": ["g"]}, data), "g")
    assert view.index.tolist() == [0, 2, 3] and view.local(2) == 1
    with pytest.raises(ValueError):
        view.local(1)
    got = view.demos.data
    sub, full = got["subtasks"]["g"], data["subtasks"]["g"]
    assert np.array_equal(sub["x"], np.concatenate([full["x"][0:3], full["x"][6:12]]))
    assert sub["offsets"].tolist() == [0, 3, 6, 9] and sub["raw_offsets"].tolist() == [0, 5, 10, 15]
    assert np.array_equal(sub["shift"], full["shift"][keep]) and got["duration"].tolist() == [1.0, 3.0, 4.0]
    assert got["demo_names"].tolist() == ["d0", "d2", "d3"] and got["joints"]["q"].shape == (9, 7)
    assert subset(data, np.ones(4, dtype=bool))["subtasks"]["g"]["x"].shape == full["x"].shape
    assert mean_final_q(data, ["g"]) == pytest.approx([np.mean([0, 2, 3])] * 7)
