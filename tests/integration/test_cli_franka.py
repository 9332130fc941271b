"""Both Franka tasks through the real ``rmp`` command in PyBullet scenes (smoke profile)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from test_cli_lasa import _user_error, rmp

from rmpcli.io import read_artifact


@pytest.fixture(scope="module")
def door_moved(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("door") / "moved"
    res = rmp("run", "task=door_reaching", "scenario=door_moved", "profile=smoke", "simulate.max_starts=1",
              "--run-dir", str(run), "-q")
    assert res.returncode == 0, res.stderr
    return run


def test_door_smoke_reaches_the_moved_handle(door_moved: Path):
    ro = read_artifact(door_moved / "06_simulate/rollouts.h5", "rollouts")
    assert ro.attrs["robot"] == "panda" and ro.attrs["objects"] == {"handle": "target"}
    start, end = ro.data["object_pose_start"][0], ro.data["object_pose_end"][0]
    # the event moved the handle 5 cm sideways and turned it 10° about the vertical
    assert np.allclose(end[:3, 3] - start[:3, 3], [0.0, 0.05, 0.0], atol=1e-12)
    cos = (np.trace(start[:3, :3].T @ end[:3, :3]) - 1) / 2
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))) == pytest.approx(10.0, abs=1e-6)
    assert ro.data["q"].shape[0] == 1 and ro.data["q"].shape[2] == 7
    metrics = json.loads((door_moved / "07_evaluate/metrics.json").read_text())
    row = metrics["per_rollout"][0]
    # x is stored in the frame current at each sample: after the move, distances are to the moved goal
    assert row["stop_reason"] in ("converged", "timeout")
    assert row["success"] == (row["max_final_distance"] < 0.01 and row["min_joint_margin"] >= 0)
    assert metrics["aggregate"]["n_limit_violations"] == 0
    summary = (door_moved / "07_evaluate/summary.md").read_text()
    assert "success" in summary and "why each rollout stopped" in summary


def test_drawer_obstacle_smoke_records_clearance_and_no_contact(tmp_path: Path):
    run = tmp_path / "obstacle"
    res = rmp("run", "task=drawer_closing", "scenario=drawer_obstacle", "profile=smoke", "simulate.max_starts=1",
              "--run-dir", str(run), "-q")
    assert res.returncode == 0, res.stderr
    # -q: nothing but the report's path, not even pybullet's C-level banners
    assert res.stderr == "" and res.stdout.strip() == f"report: {run / 'report/index.html'}"
    ro = read_artifact(run / "06_simulate/rollouts.h5", "rollouts")
    assert ro.attrs["obstacles"] == ["pole"]
    clear = ro.data["clearance"]
    assert clear.shape[-1] == 1 and np.nanmin(clear) > 0  # m: the arm never touched the bar
    policy = read_artifact(run / "05_build_tree/policy.h5", "policy")
    assert "obstacle" in policy.attrs["leaves"]
    csv = (run / "07_evaluate/metrics.csv").read_text().splitlines()
    assert "success" in csv[0] and "min_clearance" in csv[0] and len(csv) == 1 + 3  # 1 rollout x 3 points


@pytest.fixture(scope="module")
def drawer_base(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("drawer") / "base"
    res = rmp("run", "task=drawer_closing", "profile=smoke", "simulate.max_starts=1", "--run-dir", str(run), "-q")
    assert res.returncode == 0, res.stderr
    return run


def test_perturbed_starts_are_seeded_and_within_limits(drawer_base: Path, tmp_path: Path):
    src = drawer_base
    starts = []
    for name in ("a", "b"):
        run = tmp_path / name
        shutil.copytree(src, run)
        res = rmp("simulate", "task=drawer_closing", "profile=smoke", "scenario=perturbed", "simulate.max_starts=3",
                  "simulate.horizon_factor=0.05", "--run-dir", str(run), "--force", "-q")
        assert res.returncode == 0, res.stderr
        starts.append(read_artifact(run / "06_simulate/rollouts.h5", "rollouts").data["start_q"])
    policy = read_artifact(src / "05_build_tree/policy.h5", "policy")
    demo_q = policy.data["start_q"]
    assert np.array_equal(starts[0], starts[1])  # same seed, same starts
    delta = starts[0] - demo_q[np.arange(3) % len(demo_q)]
    assert np.abs(delta).max() <= 0.1 + 1e-12 and np.abs(delta).max() > 0.01


@pytest.mark.parametrize("override,needle", [
    ("simulate.learned_rate=30", "simulate.learned_rate=30"),
    ("simulate.starts=sideways", "simulate.starts"),
    ("simulate.events=[{type:explode,at:1.0}]", "simulate.events[0].type='explode'"),
    ("simulate.events=[{type:move_object}]", "exactly one of at"),
    ("task.scene.drawer_front.shape=cone", "task.scene.drawer_front.shape = 'cone'"),
    ("simulate.starts=explicit", "simulate.start_q"),
])
def test_bad_simulate_settings_are_refused_without_writing(drawer_base: Path, override: str, needle: str):
    src = Path(__file__).resolve().parents[2]
    run = drawer_base
    before = (run / "06_simulate/rollouts.h5").read_bytes()
    msg = _user_error(rmp("simulate", "task=drawer_closing", "profile=smoke", override, "--run-dir", str(run),
                          "--force", cwd=src))
    assert needle in msg, msg
    assert (run / "06_simulate/rollouts.h5").read_bytes() == before  # nothing overwritten


def test_report_of_a_drawer_run_is_self_contained(drawer_base: Path):
    from helpers_report import check_report

    res = rmp("report", str(drawer_base))
    assert res.returncode == 0, res.stderr
    titles = check_report(drawer_base / "report/index.html", min_images=5)
    assert any("snapshots" in t for t in titles) and any("gripper" in t for t in titles)
    page = (drawer_base / "report/index.html").read_text()
    assert "Provenance" in page and "git commit" in page and "success_rate" in page


@pytest.mark.chromium
def test_report_renders_in_headless_chromium(drawer_base: Path, tmp_path: Path):
    from helpers_report import chromium, dump_dom, render_in_chromium

    if chromium() is None:
        pytest.skip("no chromium on this machine")
    assert rmp("report", str(drawer_base)).returncode == 0
    res = render_in_chromium(drawer_base / "report/index.html", tmp_path / "page.png")
    assert res.returncode == 0 and (tmp_path / "page.png").stat().st_size > 10000, res.stderr
    console = [ln for ln in res.stderr.splitlines() if "CONSOLE" in ln]
    assert console == [], console  # no console message at all, errors included
    dom = dump_dom(drawer_base / "report/index.html")
    assert dom.returncode == 0, dom.stderr
    assert 'data-broken-images="0"' in dom.stdout  # every image decoded and laid out
    assert [ln for ln in dom.stderr.splitlines() if "CONSOLE" in ln] == []
