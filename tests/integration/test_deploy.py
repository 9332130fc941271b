"""``rmp deploy`` through the real command, the real libfranka client (pylibfranka) and a real
libfranka-protocol simulator (franky-sim: MuJoCo FR3 on loopback): the drawer policy (smoke-sized
fits, built for robot=fr3) reaches its goal; Ctrl-C, a dead server and a bad start are handled."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import cli_error
from helpers_robot import franky_sim, need_robot_extra
from test_cli_lasa import RMP, _user_error, rmp

from rmpcli.io import read_artifact

pytestmark = [pytest.mark.sim, pytest.mark.robot]

FAST = ["deploy.start_speed=1.0"]  # the move to the start in a few seconds


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    need_robot_extra()
    d = tmp_path_factory.mktemp("deploy") / "drawer_fr3"
    res = rmp("run", "task=drawer_closing", "robot=fr3", "profile=smoke", "simulate.max_starts=1", "--run-dir",
              str(d), "--no-report", "-q")
    assert res.returncode == 0, res.stderr[-3000:]
    return d


def _deploy(run: Path, ip: str, *extra: str) -> subprocess.CompletedProcess:
    return rmp("deploy", "task=drawer_closing", "robot=fr3", f"deploy.robot_ip={ip}", *FAST, *extra, "--run-dir",
               str(run), "--force", "-q")


def _in_the_torque_loop(run: Path, ip: str, start: str) -> subprocess.Popen:
    """``rmp deploy`` started in the background, returned once it says its torque loop starts."""
    proc = subprocess.Popen([*RMP, "deploy", "task=drawer_closing", "robot=fr3", f"deploy.robot_ip={ip}", *FAST,
                             f"deploy.start={start}", "--run-dir", str(run), "--force"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while "torque control" not in (line := proc.stderr.readline()) and time.monotonic() - t0 < 120:
        assert line or proc.poll() is None, "rmp deploy ended before its torque loop"
    return proc


def test_the_drawer_policy_reaches_its_goal_on_the_simulated_fr3(run: Path):
    with franky_sim() as (ip, _):
        res = _deploy(run, ip, "deploy.start=demo:0", "deploy.max_duration=25")
    assert res.returncode == 0, res.stderr[-3000:]
    ro = read_artifact(run / "08_deploy/rollouts.h5", "rollouts")
    a, d = ro.attrs, ro.data
    assert a["mode"] == "deploy" and a["robot"] == "fr3" and d["stop_reason"].tolist() == ["settled"]
    # every control point within 5 mm of its goal, from the robot's reported joints by forward kinematics
    import rmpcli

    pol = rmpcli.load_policy(run / "05_build_tree/policy.h5")
    q_end = d["q"][0, -1]
    pose = d["object_pose_start"][0]
    x = pol.model.forward(q_end[None])[0][0, : pol.model.n_control_points]
    goals = {s: pose[:3, :3] @ np.asarray(g) + pose[:3, 3] for s, g in a["goal_shift"].items()}
    for c, s in enumerate(pol.model.point_names[: pol.model.n_control_points]):
        err = float(np.linalg.norm(x[c] - goals[s]))
        assert err <= 0.005, (s, err)
        assert float(np.linalg.norm(d["subtasks"][s]["x"][0, -1])) == pytest.approx(err, abs=1e-9)
    n = int(d["dynamics"]["n_ticks"][0])
    assert n == len(d["t"]) and d["deploy"]["period"].shape == (1, n)
    assert np.nanmin(d["deploy"]["success_rate"][0]) >= 0.999
    assert np.isfinite(d["dynamics"]["tracking_p99"][0]) and d["dynamics"]["tracking_p99"][0] < 0.05
    sent = d["dynamics"]["tau_applied"][0]
    ok = np.isfinite(sent).all(axis=1)
    assert (np.abs(np.diff(sent[ok], axis=0)) <= 1000.0 * 0.001 + 1e-9).all()  # the torque-rate limit held
    energy = d["subtasks"]["gripper"]["energy"][0]
    assert energy[-1] < 0.05 * energy[0]
    # rmp evaluate and rmp report take the robot's recording beside the simulation's
    res = rmp("evaluate", "task=drawer_closing", "robot=fr3", "evaluate.source=deploy", "--run-dir", str(run), "-q")
    assert res.returncode == 0, res.stderr[-2000:]
    m = json.loads((run / "08_deploy/metrics.json").read_text())
    assert m["per_rollout"][0]["success"] and m["per_rollout"][0]["stop_reason"] == "settled"
    assert m["per_rollout"][0]["tracking_p99"] == pytest.approx(float(d["dynamics"]["tracking_p99"][0]))
    res = rmp("report", str(run), "--no-snapshots", "-q")
    assert res.returncode == 0, res.stderr[-2000:]
    md = (run / "report/report.md").read_text()
    assert "## Deployment (rmp deploy)" in md and "| gripper | settled |" in md
    assert (run / "report/deploy_paths.png").is_file() and (run / "report/deploy_timing.png").is_file()
    assert "deployed (robot) 0" in (run / "report/index.html").read_text()  # the recording in the 3-D view


def test_ctrl_c_mid_run_finishes_the_motion_and_keeps_the_recording(run: Path):
    with franky_sim() as (ip, _):
        proc = _in_the_torque_loop(run, ip, "demo:1")
        time.sleep(2.0)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    cli_error(proc.returncode, err, "Ctrl-C", run / "08_deploy/rollouts.h5")  # why, and the recording kept
    ro = read_artifact(run / "08_deploy/rollouts.h5", "rollouts")
    assert ro.data["stop_reason"].tolist() == ["interrupted"]
    assert 0.5 < float(ro.data["t"][-1]) < 10.0  # stopped mid-run, ~2 s after the loop was announced
    assert json.loads(json.dumps(ro.attrs["deploy"]))["stop_message"].startswith("interrupted")


def test_a_server_killed_mid_run_is_one_line_exit_2_and_a_partial_recording(run: Path):
    with franky_sim() as (ip, server):
        proc = _in_the_torque_loop(run, ip, "demo:2")
        time.sleep(1.5)
        os.killpg(server.pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
    cli_error(proc.returncode, err, f"robot {ip}", run / "08_deploy/rollouts.h5")  # who stopped it, the recording
    ro = read_artifact(run / "08_deploy/rollouts.h5", "rollouts")
    assert ro.data["stop_reason"].tolist() == ["fault"] and float(ro.data["t"][-1]) > 0.5


def test_a_start_outside_the_fr3_limits_is_refused_before_any_motion(run: Path):
    # q6 = 0.2 rad: inside the Panda's limits [-0.0175, 3.7525], outside the FR3's [0.4398, 4.6216]
    start = "[0.0,-0.3,0.0,-2.0,0.0,0.2,0.8]"
    with franky_sim() as (ip, _):
        import pylibfranka as fr

        before = np.asarray(fr.Robot(ip, fr.RealtimeConfig.kIgnore).read_once().q)
        res = _deploy(run, ip, f"deploy.start={start}")
        # the start, the joint and its value, the FR3's limits, the margin, and that nothing moved
        _user_error(res, "deploy.start", "q6", "0.2", "[0.4398, 4.6216]", "deploy.safety.joint_margin", "nothing")
        after = np.asarray(fr.Robot(ip, fr.RealtimeConfig.kIgnore).read_once().q)
    assert np.abs(after - before).max() < 1e-3


def test_a_panda_policy_is_refused_by_the_fr3_in_one_line(run: Path, tmp_path: Path):
    res = rmp("build-tree", "task=drawer_closing", "robot=panda", "profile=smoke", "--run-dir", str(run), "--force",
              "-q")
    assert res.returncode == 0, res.stderr[-2000:]
    try:
        _user_error(rmp("deploy", "task=drawer_closing", "robot=panda", "deploy.robot_ip=127.0.0.1",
                        "--run-dir", str(run), "--force", "-q"), "robot=panda", "rmp build-tree robot=fr3")
        _user_error(rmp("deploy", "task=drawer_closing", "robot=fr3", "--run-dir", str(run), "--force", "-q"),
                    run / "05_build_tree/policy.h5", "robot=panda", "robot=fr3")  # what it was built for, this run
    finally:  # the module's other tests need the FR3 policy
        res = rmp("build-tree", "task=drawer_closing", "robot=fr3", "profile=smoke", "--run-dir", str(run),
                  "--force", "-q")
        assert res.returncode == 0, res.stderr[-2000:]


def test_a_tripped_check_stops_the_robot_in_one_line_and_keeps_the_recording(run: Path):
    with franky_sim() as (ip, _):  # a workspace box below the hand: the first tick of the torque loop trips it
        res = _deploy(run, ip, "deploy.start=demo:0", "deploy.safety.workspace_upper=[0.9,0.9,0.05]")
    # the check, what tripped it and its limit, the recording kept
    _user_error(res, "workspace box", "gripper z", "0.05", run / "08_deploy/rollouts.h5")
    ro = read_artifact(run / "08_deploy/rollouts.h5", "rollouts")
    assert ro.data["stop_reason"].tolist() == ["safety"]
    assert ro.attrs["deploy"]["trip"]["check"] == "workspace box"
