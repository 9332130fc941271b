"""Both Franka tasks through the real ``rmp`` command in PyBullet scenes (smoke profile)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_names, number
from helpers_kinematics import pybullet_gripper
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
    # independent of evaluate: the final joint angles through pybullet's kinematics, the gripper
    # mapped into the *moved* handle frame, against the learned goal there (goal shift + the
    # potential's last centre, both in that frame)
    q = ro.data["q"][0]
    q_final = q[np.isfinite(q).all(1)][-1]
    x = pybullet_gripper(q_final)
    y = end[:3, :3].T @ (x - end[:3, 3])
    pol = read_artifact(door_moved / "05_build_tree/policy.h5", "policy").data["learned"]["gripper"]
    goal = pol["goal_shift"] + pol["centers"][-1]
    assert float(np.linalg.norm(y - goal)) < 0.01  # within 1 cm of the moved goal
    # and far from where the goal was before the move: it did follow the handle
    x_old_goal = start[:3, :3] @ goal + start[:3, 3]
    assert float(np.linalg.norm(x - x_old_goal)) > 0.03
    metrics = json.loads((door_moved / "07_evaluate/metrics.json").read_text())
    assert metrics["per_rollout"][0]["success"] and metrics["aggregate"]["n_limit_violations"] == 0
    summary = (door_moved / "07_evaluate/summary.md").read_text()
    assert "succeeded" in summary and "why each rollout stopped (settled: at rest" in summary


@pytest.mark.slow  # the README usage test runs this same run and checks its clearance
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


def test_a_scene_body_avoided_as_a_tree_obstacle_records_its_clearance(drawer_base: Path, tmp_path: Path):
    """A scene sphere of role obstacle, avoided through {scene: ball}: one body in the world (not two), its
    clearance recorded (a scene body of role obstacle used to stop the rollout with a ValueError)."""
    run = tmp_path / "ball"
    shutil.copytree(drawer_base, run)
    ball = ["+task.scene.ball={shape:sphere,role:obstacle,frame:base,position:[0.3,-0.6,0.6],radius:0.05}",
            "+tree.obstacles.ball={scene:ball}", "+tree.leaves.avoid_ball={type:collision,obstacle:ball}"]
    for stage in ("build-tree", "simulate"):
        res = rmp(stage, "task=drawer_closing", "profile=smoke", "simulate.max_starts=1", *ball, "--run-dir", str(run),
                  "--force", "-q")
        assert res.returncode == 0, res.stderr[-2000:]
    policy = read_artifact(run / "05_build_tree/policy.h5", "policy")
    assert policy.attrs["spec"]["obstacles"]["ball"] == {"shape": "sphere", "center": [0.3, -0.6, 0.6], "radius": 0.05,
                                                         "frame": "base", "scene": "ball"}
    ro = read_artifact(run / "06_simulate/rollouts.h5", "rollouts")
    assert ro.attrs["obstacles"] == ["ball"] and list(ro.attrs["objects"]).count("ball") == 1
    assert np.nanmin(ro.data["clearance"]) > 0.05  # m: well clear of the hand's path, and recorded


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


@pytest.mark.parametrize("override,parts", [  # the key, the value, and what is valid
    ("simulate.learned_rate=30", ["simulate.learned_rate", number(30)]),
    ("simulate.starts=sideways", ["simulate.starts", "'sideways'", "perturbed"]),
    ("simulate.events=[{type:explode,at:1.0}]", ["simulate.events[0].type", "'explode'", "move_object"]),
    ("simulate.events=[{type:move_object}]", ["simulate.events[0]", re.compile(r"\bat\b"), "at_fraction"]),
    ("task.scene.drawer_front.shape=cone", ["task.scene.drawer_front.shape", "'cone'", "box"]),
    ("simulate.starts=explicit", ["simulate.start_q"]),
])
def test_bad_simulate_settings_are_refused_without_writing(drawer_base: Path, override: str, parts: list):
    src = Path(__file__).resolve().parents[2]
    run = drawer_base
    before = (run / "06_simulate/rollouts.h5").read_bytes()
    _user_error(rmp("simulate", "task=drawer_closing", "profile=smoke", override, "--run-dir", str(run),
                    "--force", cwd=src), *parts)
    assert (run / "06_simulate/rollouts.h5").read_bytes() == before  # nothing overwritten


def test_a_stale_input_is_refused_and_rmp_run_reruns_only_what_is_stale(drawer_base: Path, tmp_path: Path):
    run = tmp_path / "run"
    shutil.copytree(drawer_base, run)
    args = ("task=drawer_closing", "profile=smoke", "simulate.max_starts=1", "--run-dir", str(run))
    files = {s: run / f for s, f in (
        ("preprocess", "01_preprocess/demos.h5"), ("fit_metric", "04_fit_metric/metric.h5"),
        ("build_tree", "05_build_tree/policy.h5"), ("simulate", "06_simulate/rollouts.h5"),
        ("evaluate", "07_evaluate/metrics.json"))}
    assert rmp("fit-metric", *args, "--force", "-q").returncode == 0
    before = {s: p.read_bytes() for s, p in files.items()}
    # policy.h5 was made from the old metric.h5: both named, and what to run (or to pass)
    _user_error(rmp("simulate", *args, "--force"), files["build_tree"], files["fit_metric"], "rmp build-tree --force",
                "--allow-stale")
    assert files["simulate"].read_bytes() == before["simulate"]  # refused: nothing written
    res = rmp("run", *args, "--no-report")
    assert res.returncode == 0, res.stderr
    ran = [ln.split(":")[0] for ln in res.stderr.splitlines() if ln.endswith(" s") and ": runs again" not in ln
           and ln.split(":")[0] in ("preprocess", "select-nominal", "fit-potential", "fit-metric", "build-tree",
                                    "simulate", "evaluate")]
    assert ran == ["build-tree", "simulate", "evaluate"], res.stderr
    for s in ("preprocess", "fit_metric"):
        assert files[s].read_bytes() == before[s]  # kept
    for s in ("build_tree", "simulate", "evaluate"):
        assert files[s].read_bytes() != before[s]  # made again
    meta = json.loads(files["evaluate"].read_text())["provenance"]["inputs"]
    assert any(k.endswith("06_simulate/rollouts.h5") for k in meta)
    again = rmp("run", *args, "--no-report")  # now everything is up to date
    assert again.returncode == 0 and again.stderr.count("up to date (kept") == 7, again.stderr
    # a changed setting of one stage reruns that stage and what follows
    res = rmp("run", *args, "simulate.stop_speed=0.02", "--no-report")
    assert "simulate: runs again: config changed: simulate.stop_speed 0.01 -> 0.02" in res.stderr, res.stderr
    assert res.stderr.count("up to date (kept") == 5
    # --allow-stale uses a stale input anyway
    assert rmp("fit-metric", *args, "--force", "-q").returncode == 0
    assert rmp("simulate", *args, "--force", "--allow-stale", "-q").returncode == 0
    # ... and the report says which outputs are stale instead of mixing old and new silently
    assert rmp("report", str(run), "--out", str(tmp_path / "rep")).returncode == 0
    md = (tmp_path / "rep/report.md").read_text()
    assert "**Stale:** 05_build_tree/policy.h5 was made from" in md and "07_evaluate/metrics.json was made" in md


def test_a_policy_copied_alone_loads_and_simulates(drawer_base: Path, tmp_path: Path):
    import rmpcli

    alone = tmp_path / "alone"
    (alone / "05_build_tree").mkdir(parents=True)
    shutil.copy(drawer_base / "05_build_tree/policy.h5", alone / "05_build_tree/policy.h5")
    policy = rmpcli.load_policy(alone / "05_build_tree/policy.h5")
    start = read_artifact(alone / "05_build_tree/policy.h5", "policy").data["start_q"][0]
    assert np.isfinite(policy(start, np.zeros(7))).all()
    res = rmp("simulate", "task=drawer_closing", "profile=smoke", "simulate.max_starts=1", "--run-dir", str(alone),
              "-q")
    assert res.returncode == 0, res.stderr
    ro = read_artifact(alone / "06_simulate/rollouts.h5", "rollouts")
    assert [Path(k).name for k in ro.provenance["inputs"]] == ["policy.h5"]  # nothing but the policy was read
    ref = read_artifact(drawer_base / "06_simulate/rollouts.h5", "rollouts")
    np.testing.assert_array_equal(ro.data["q"], ref.data["q"])  # the same rollout as in the full run folder
    assert ro.attrs["goal_shift"] == ref.attrs["goal_shift"]


def test_load_policy_refuses_a_stored_spec_that_breaks_the_tree_rules(drawer_base: Path, tmp_path: Path):
    """The spec inside policy.h5 is input too: a hand-edited one gets the tree's one-line checks, not a
    ValueError from the build."""
    import json

    import h5py

    import rmpcli
    from rmpcli.errors import ArtifactError

    path = tmp_path / "policy.h5"
    shutil.copy(drawer_base / "05_build_tree/policy.h5", path)
    with h5py.File(path, "a") as h:
        attrs = json.loads(h.attrs["attrs_json"])
        attrs["spec"]["leaves"]["joint_limits"]["min_distance"] = 0.5
        h.attrs["attrs_json"] = json.dumps(attrs)
    with pytest.raises(ArtifactError) as exc:
        rmpcli.load_policy(path)
    assert_names(exc.value, path, "spec.leaves.joint_limits", "min_distance", "0.5", "active_distance")


def test_load_policy_needs_no_config_folder(drawer_base: Path, monkeypatch):
    """policy.h5 carries its robot in full: the Panda's yaml defaults are read only when a field is
    missing, so a robot computer without the project's conf/ can load a policy."""
    import rmpcli
    import rmpcli.robots.panda as panda
    from rmpcli.errors import ConfigError

    def no_conf():
        raise ConfigError("no config folder found")

    monkeypatch.setattr(panda, "config_dir", no_conf)
    panda.defaults.cache_clear()
    try:
        policy = rmpcli.load_policy(drawer_base / "05_build_tree/policy.h5")
        start = read_artifact(drawer_base / "05_build_tree/policy.h5", "policy").data["start_q"][0]
        assert np.isfinite(policy(start, np.zeros(7))).all()
        with pytest.raises(ConfigError, match="no config folder"):  # the defaults do need it
            panda.PandaModel.from_config({"name": "panda"})
    finally:
        panda.defaults.cache_clear()


def test_report_of_a_drawer_run_is_self_contained(drawer_base: Path):
    from helpers_report import check_report

    res = rmp("report", str(drawer_base))
    assert res.returncode == 0, res.stderr
    titles = check_report(drawer_base / "report/index.html", min_images=5)
    assert any("snapshots" in t for t in titles) and any("gripper" in t for t in titles)
    page = (drawer_base / "report/index.html").read_text()
    assert "Provenance" in page and "git commit" in page and "success rate" in page


def test_a_warped_run_stores_a_certified_warp_the_policy_uses(drawer_base: Path, tmp_path: Path):
    import rmpcli
    from rmpcli.engine.warp import apply

    run = tmp_path / "warp"
    for sub_dir in ("01_preprocess", "02_select_nominal", "03_fit_potential"):
        shutil.copytree(drawer_base / sub_dir, run / sub_dir)
    res = rmp("run", "task=drawer_closing", "profile=smoke", "simulate.max_starts=1", "metric.warp.type=residual",
              "--run-dir", str(run), "-q")
    assert res.returncode == 0, res.stderr
    met = read_artifact(run / "04_fit_metric/metric.h5", "metric")
    demos = read_artifact(run / "01_preprocess/demos.h5", "demos")
    pol = read_artifact(run / "05_build_tree/policy.h5", "policy")
    assert "warp" not in read_artifact(drawer_base / "05_build_tree/policy.h5", "policy").data["learned"]["gripper"]
    for s in ("gripper", "finger_left", "finger_right"):
        assert met.attrs["certificate"][s]["warp_lipschitz"]["passed"]
        assert pol.attrs["learned"][s]["warp"] == "residual"
        w = met.data["subtasks"][s]["warp"]
        np.testing.assert_array_equal(pol.data["learned"][s]["warp"]["weights"], w["weights"])
        # the recorded starts land near the training starts in the warp's image (what the warp is for)
        sub = demos.data["subtasks"][s]
        shift = np.asarray(sub["shift"])
        off = np.asarray(sub["offsets"])
        train = np.asarray(sub["x"])[off[:-1]]
        recorded = train + shift - shift.mean(0)
        before = np.linalg.norm(recorded - train, axis=1)
        after = np.linalg.norm(apply(recorded, w["centers"], w["weights"], float(w["length"])) - train, axis=1)
        assert after.max() < 0.3 * before.max()
    # the loaded policy is the warped one: it differs from the unwarped policy of the same fits
    warped = rmpcli.load_policy(run / "05_build_tree/policy.h5")
    plain = rmpcli.load_policy(drawer_base / "05_build_tree/policy.h5")
    q0 = pol.data["start_q"][3]
    assert np.abs(warped(q0, np.zeros(7)) - plain(q0, np.zeros(7))).max() > 1e-3
    agg = json.loads((run / "07_evaluate/metrics.json").read_text())["aggregate"]
    assert agg["n_rollouts"] == 1 and agg["n_collisions"] == 0


def test_load_policy_as_a_user_calls_it(drawer_base: Path):
    """A batched pose given in one call holds for that call only; NaN or inf in q, q̇ or the pose is a
    ValueError naming the argument, on every entry point; one state's energy is a number."""
    import rmpcli

    policy = rmpcli.load_policy(drawer_base / "05_build_tree/policy.h5")
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    qd = np.zeros(7)
    T = policy.object_pose[0]
    single = policy(q, qd)
    batched = policy(np.stack([q, q]), np.stack([qd, qd]), object_pose=np.stack([T, T]))
    np.testing.assert_array_equal(batched[0], single)  # the same pose, row by row: the same q̈
    np.testing.assert_array_equal(policy(q, qd), single)  # and a later single call still works, unchanged
    e = policy.energy(q, qd)
    assert isinstance(e, float) and e == policy.energy(q[None], qd[None])[0]
    for args, parts in (((np.r_[q[:3], np.nan, q[4:]], qd), ("q[3]", "nan")), ((q, np.r_[qd[:6], np.inf]),
                                                                               ("qd[6]", "inf"))):
        for call in (policy, policy.energy, policy.root_rmp):
            with pytest.raises(ValueError) as exc:
                call(*args)
            assert_names(exc.value, *parts)  # the argument and index, and the value
    bad = T.copy()
    bad[0, 3] = np.nan
    with pytest.raises(ValueError) as exc:
        policy(q, qd, object_pose=bad)
    assert_names(exc.value, "object_pose", "NaN")


def test_a_tree_learning_the_gripper_alone_fits_its_metric_alone(drawer_base: Path, tmp_path: Path):
    """tree=drawer_gripper learns the gripper only: fit-metric fits no metric for the fingers. Switching
    the tree refits the metric (its learned subtasks changed); changing a hand-designed leaf does not."""
    run = tmp_path / "run"
    for sub in ("01_preprocess", "02_select_nominal", "03_fit_potential", "04_fit_metric"):
        shutil.copytree(drawer_base / sub, run / sub)
    common = ["task=drawer_closing", "profile=smoke", "simulate.max_starts=1", "--run-dir", str(run), "--no-report"]
    res = rmp("run", *common, "tree=drawer_gripper")
    assert res.returncode == 0, res.stderr
    assert "fit-metric: runs again: config changed: tree.learned_subtasks" in (run / "rmp.log").read_text()
    met = read_artifact(run / "04_fit_metric/metric.h5", "metric")
    assert list(met.attrs["subtasks"]) == ["gripper"] and list(met.data["subtasks"]) == ["gripper"]
    before = (run / "04_fit_metric/metric.h5").read_bytes()
    res = rmp("run", *common, "tree=drawer_gripper", "tree.leaves.damping.gain=2.0")
    assert res.returncode == 0, res.stderr
    assert (run / "04_fit_metric/metric.h5").read_bytes() == before  # kept: only build-tree onwards reran
    assert "fit-metric: up to date" in (run / "rmp.log").read_text()


def test_each_artifact_records_the_inputs_the_stage_table_declares(drawer_base: Path, tmp_path: Path):
    """The stage table is the wiring: a robot task's artifacts record exactly the inputs it declares; and a
    hand-designed tree (no learned leaf) reads the demos alone, for its starts and object poses."""
    from helpers_stages import assert_inputs_follow_table

    seen = assert_inputs_follow_table(drawer_base, ["task=drawer_closing", "profile=smoke", "simulate.max_starts=1"])
    assert seen["preprocess"] and all(f.endswith(".csv") for f in seen["preprocess"])  # the demonstration files
    assert seen["build_tree"] == ["01_preprocess/demos.h5", "03_fit_potential/potential.h5", "04_fit_metric/metric.h5"]
    assert seen["simulate"] == ["05_build_tree/policy.h5"]  # policy.h5 is self-contained
    assert seen["evaluate"] == ["01_preprocess/demos.h5", "06_simulate/rollouts.h5"]
    run = tmp_path / "hand"
    shutil.copytree(drawer_base, run)
    hand = ["task=drawer_closing", "profile=smoke", "simulate.max_starts=1", "tree=hand_designed"]
    for stage in ("build-tree", "simulate", "evaluate"):
        res = rmp(stage, *hand, "--run-dir", str(run), "--force", "-q")
        assert res.returncode == 0, res.stderr[-2000:]
    seen = assert_inputs_follow_table(run, hand)
    assert seen["build_tree"] == ["01_preprocess/demos.h5"] and seen["simulate"] == ["05_build_tree/policy.h5"]
    policy = read_artifact(run / "05_build_tree/policy.h5", "policy")
    assert "learned" not in policy.data and policy.data["start_q"].shape == (6, 7)  # the 6 demos' starts
