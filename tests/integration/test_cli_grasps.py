"""Demos that end in two grasps, through the real ``rmp`` command (issue: a lab's 10 reaches ending 80-85°
apart about the approach axis gave 0/10, the fingers 12-15 mm short, with no warning).

The class of input, generated: ``benchmarks/reach_standin.py --turn DEG`` (IK-solved reaches, half of them
ending with the hand turned DEG/2 one way about its approach axis, half DEG/2 the other way). Before the
grasp groups, the 85° set of 10 timed out 10/10 (fingers 9-10 mm short) and the 180° one 10/10 (fingers
37-39 mm short): docs/benchmarks/grasps.md."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import cli_error
from test_cli_lasa import rmp

from rmpcli.io import read_artifact

ROOT = Path(__file__).resolve().parents[2]


def _standin(folder: Path, turn: float, n: int = 6, seed: int = 2) -> Path:
    subprocess.run([sys.executable, str(ROOT / "benchmarks/reach_standin.py"), str(folder), "--n", str(n),
                    "--seed", str(seed), "--turn", str(turn)], check=True, capture_output=True)
    return folder


def _rigid_goals(policy: Path) -> np.ndarray:
    """(3,) m: the pairwise distances of the three learned leaves' goals (gripper-left, gripper-right, left-right)."""
    pol = read_artifact(policy, "policy")
    g = {n: np.asarray(pol.data["learned"][n]["goal_shift"]) for n in ("gripper", "finger_left", "finger_right")}
    return np.array([np.linalg.norm(g["gripper"] - g["finger_left"]), np.linalg.norm(g["gripper"] - g["finger_right"]),
                     np.linalg.norm(g["finger_left"] - g["finger_right"])])


@pytest.mark.parametrize("turn", [85.0, 180.0])
def test_demos_ending_in_two_grasps_still_give_a_skill_that_arrives(tmp_path: Path, turn: float):
    demos = _standin(tmp_path / "demos", turn)
    res = rmp("run", "task=franka_reach", f"task.demos={demos}", "--no-report", "--run-dir", str(tmp_path / "run"))
    assert res.returncode == 0, res.stderr[-2000:]
    agg = json.loads((tmp_path / "run/07_evaluate/metrics.json").read_text())
    assert agg["aggregate"]["n_rollouts"] == 6 and agg["aggregate"]["n_success"] == 6
    for finger in ("finger_left", "finger_right"):
        assert agg["per_subtask"][finger]["max_final_distance"] < 0.005
    # the goals are one hand pose: the offsets' distances (conf/robot/panda.yaml) hold between them
    offsets = np.array([[0.0, 0.0, 0.100], [0.0, 0.03999, 0.1034], [0.0, -0.03999, 0.1034]])
    want = [np.linalg.norm(offsets[a] - offsets[b]) for a, b in ((0, 1), (0, 2), (1, 2))]
    assert np.abs(_rigid_goals(tmp_path / "run/05_build_tree/policy.h5") - want).max() < 1e-9
    data = read_artifact(tmp_path / "run/01_preprocess/demos.h5", "demos").data
    log = (tmp_path / "run/rmp.log").read_text()
    if turn == 180.0:  # the same grasp with the fingers swapped: every demo kept, the turned ones relabelled
        assert data["grasp"]["swapped"].sum() == 3 and (data["grasp"]["group"] == 0).all()
        assert all(data["subtasks"][s]["used"].all() for s in ("gripper", "finger_left", "finger_right"))
        assert "end turned 180° about the approach axis" in log
    else:  # two groups of three: the fingers learn from one, the gripper centre from all
        assert sorted(np.bincount(data["grasp"]["group"]).tolist()) == [3, 3]
        assert data["subtasks"]["gripper"]["used"].all()
        assert data["subtasks"]["finger_left"]["used"].sum() == 3
        assert "used by gripper only" in log and "goals from demos" in log
        assert "the demos' grasps" in res.stdout  # the run summary names it too
        from rmpcli.report.html import build_report

        page = build_report(tmp_path / "run", snapshots=False).read_text()  # ... and the report
        assert "<h2>Demonstrations</h2>" in page and "used by gripper only" in page


def test_another_grasp_is_picked_with_task_grasp_and_a_missing_one_is_refused(tmp_path: Path):
    demos = _standin(tmp_path / "demos", 85.0)
    res = rmp("preprocess", "task=franka_reach", f"task.demos={demos}", "task.grasp=1", "--run-dir",
              str(tmp_path / "a"))
    assert res.returncode == 0, res.stderr[-2000:]
    a = read_artifact(tmp_path / "a/01_preprocess/demos.h5", "demos")
    assert a.attrs["grasp"]["chosen"] == 1
    used = a.data["subtasks"]["finger_left"]["used"]
    assert (a.data["grasp"]["group"][used] == 1).all() and used.sum() == 3
    bad = rmp("preprocess", "task=franka_reach", f"task.demos={demos}", "task.grasp=2", "--run-dir",
              str(tmp_path / "b"))
    cli_error(bad.returncode, bad.stderr, "task.grasp=2", "auto", "0..1")  # the override; what is valid: 2 groups
    assert not (tmp_path / "b/01_preprocess/demos.h5").exists()
