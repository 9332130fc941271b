"""The words results are given in (rmpcli.eval.words) and the events' effects (rmpcli.eval.events),
the latter against pybullet's kinematics and hand-computed transforms."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from helpers_kinematics import pybullet_gripper

from rmpcli.eval.events import event_lines, events_of
from rmpcli.eval.words import current, display, shown, unit_and_scale, word


def test_robot_lengths_read_in_mm_and_task_units_stay():
    assert display("mean_dtw_per_point", 0.0123, "m") == ("DTW per point to the demo, mean", "12.3 mm")
    assert display("mean_dtw_per_point", 0.93, "mm")[1] == "0.93 mm"  # LASA: stored in mm
    assert unit_and_scale("area", "m") == ("mm²", pytest.approx(1e6))
    assert display("success_rate", 0.5, "m")[1] == "50 %"
    assert display("min_joint_margin", 0.149, "m")[1] == "149 mrad"
    assert display("n_success", 6, "m")[1] == "6"
    assert display("stop_reasons", {"settled": 5, "timeout": 1}, "m")[1] == "settled 5, timeout 1"
    assert display("min_clearance", None, "m")[1] == "—"


def test_one_word_per_meaning_and_named_bodies():
    assert "arrived" in word("n_arrived").label and "settled" in word("stop_reasons").label
    assert word("n_drawer_closed").label == "drawer closed at the end"
    assert word("max_peak_force_drawer_front").quantity == "N"
    assert word("no_such_metric") is None
    assert shown("mean_dtw", robot=False) and not shown("mean_dtw", robot=True)  # accumulated: the LASA protocol
    assert not shown("n_collisions", robot=False)
    assert current({"n_converged": 3, "mean_time_to_converge": 2.0}) == {"n_arrived": 3, "mean_time_to_arrive": 2.0}


@pytest.mark.sim
def test_a_push_reads_as_the_hands_peak_distance_from_its_commanded_path():
    from rmpcli.robots.panda import PandaModel

    rng = np.random.default_rng(0)
    t = np.arange(0, 3.0, 0.02)
    q_des = np.tile(np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]), (len(t), 1))
    q = q_des + np.where((t > 1.0) & (t < 1.6), 1.0, 0.0)[:, None] * rng.normal(0, 0.03, (len(t), 7))
    ro = SimpleNamespace(attrs={}, data={
        "t": t, "q": q[None], "dynamics": {"q_des": q_des[None]},
        "pushes": {"rollout": np.array([0]), "start": np.array([1.0]), "duration": np.array([0.2]),
                   "force": np.array([[0.0, 20.0, 0.0]])}})
    model = PandaModel.from_config(SimpleNamespace(**_panda_cfg()))
    rows = events_of(ro, lambda x: model.forward(x)[0], model.point_names.index("gripper"))
    win = (t >= 1.0) & (t <= 1.0 + 0.2 + 1.0)
    want = np.linalg.norm(pybullet_gripper(q[win]) - pybullet_gripper(q_des[win]), axis=1).max()
    assert len(rows) == 1 and rows[0]["kind"] == "push" and rows[0]["value"] == pytest.approx(want, abs=1e-6)
    assert "20 N" in rows[0]["what"] and "mm" in event_lines(rows)[0]


def _panda_cfg() -> dict:
    from omegaconf import OmegaConf

    return dict(OmegaConf.load(Path(__file__).resolve().parents[2] / "conf" / "robot" / "panda.yaml"))


def test_a_moved_object_and_an_added_obstacle():
    P0 = np.eye(4)
    P0[:3, 3] = [0.5, 0.0, 0.3]
    P1 = P0.copy()
    P1[:3, 3] += [0.0, 0.05, 0.0]  # moved 5 cm: the goal moves 5 cm
    t = np.arange(0, 2.0, 0.1)
    clearance = np.full((2, len(t), 1), 0.3)
    clearance[1, 12, 0] = 0.021  # after the obstacle appears at 1.0 s
    clearance[1, 3, 0] = 0.001  # before it: not counted (it is not there)
    ro = SimpleNamespace(attrs={"goal_shift": {"gripper": [0.01, 0.0, 0.0]}, "obstacles": ["bar"]}, data={
        "t": t, "object_pose_start": np.stack([P0, P0]), "object_pose_end": np.stack([P1, P0]),
        "clearance": clearance,
        "events": {"rollout": np.array([0, 1]), "time": np.array([0.6, 1.0]),
                   "kind": np.array(["move_object", "add_obstacle"]), "what": np.array(["the object frame moves",
                                                                                           "bar"])}})
    rows = events_of(ro)
    assert [r["kind"] for r in rows] == ["move_object", "add_obstacle"]
    assert rows[0]["value"] == pytest.approx(0.05) and rows[1]["value"] == pytest.approx(0.021)
