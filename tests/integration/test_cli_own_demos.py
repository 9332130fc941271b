"""Your own Franka demonstrations through the real ``rmp`` command: another CSV dialect (no
record_on, no fingers, panda_joint names) with a task written by ``rmp new-task`` and found with
``--config-dir``; and a folder of ROS 2 bags on the generic ``task=franka_reach`` (smoke-sized)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import cli_error
from test_cli_lasa import rmp

from rmpcli.demos.loaders import load_demo_folder

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ["profile=smoke", "simulate.max_starts=2"]


@pytest.fixture(scope="module")
def shipped():
    return load_demo_folder(ROOT / "data/franka/drawer_closing", "franka")


def test_new_task_with_another_csv_dialect_runs_through_config_dir(tmp_path: Path, shipped):
    demos = tmp_path / "recordings"
    demos.mkdir()
    for d in shipped:
        np.savetxt(demos / f"{d.name}.csv", np.column_stack([d.t, d.x]), delimiter=",", fmt="%.9f",
                   header="time," + ",".join(f"panda_joint{i}" for i in range(1, 8)), comments="")
    res = rmp("new-task", "my_push", "--demos", str(demos), "--config-dir", str(tmp_path / "conf"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert f"rmp run --config-dir {tmp_path / 'conf'} task=my_push" in res.stdout
    text = (tmp_path / "conf/task/my_push.yaml").read_text()
    assert "  - /task/franka_reach" in text and f"demos: {demos}" in text  # extends the generic task
    assert "#   sigma: auto " in text and "#   horizon_factor: 5 " in text  # its values, for reference
    job = rmp("run", "--config-dir", str(tmp_path / "conf"), "task=my_push", "--cfg", "job", cwd=tmp_path)
    assert job.returncode == 0 and "name: my_push" in job.stdout and "name: reach" in job.stdout, job.stderr
    res = rmp("run", "--config-dir", str(tmp_path / "conf"), "task=my_push", *SMOKE, "-q", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    m = json.loads((tmp_path / "outputs/my_push/profile-smoke/07_evaluate/metrics.json").read_text())
    assert m["aggregate"]["n_success"] == m["aggregate"]["n_rollouts"] == 2
    # the same name again is refused, and a missing config folder is named
    again = rmp("new-task", "my_push", "--demos", str(demos), "--config-dir", str(tmp_path / "conf"), cwd=tmp_path)
    cli_error(again.returncode, again.stderr, tmp_path / "conf/task/my_push.yaml", "--force")  # the file, way out
    bad = rmp("run", "--config-dir", str(tmp_path / "nope"), "task=my_push", cwd=tmp_path)
    cli_error(bad.returncode, bad.stderr, "--config-dir", tmp_path / "nope")


def test_a_folder_of_ros2_bags_runs_as_franka_reach(tmp_path: Path, shipped):
    pytest.importorskip("rosbags")
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    JS, H, T = (ts.types[k] for k in ("sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                                      "builtin_interfaces/msg/Time"))
    names = [f"panda_joint{i}" for i in range(1, 8)]
    for d in shipped:
        with Writer(tmp_path / "bags" / d.name, version=8) as w:
            conn = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
            for k in range(d.n_samples):
                t = 50.0 + d.t[k]
                sec = int(t)
                msg = JS(header=H(stamp=T(sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id=""), name=names,
                         position=d.x[k].copy(), velocity=np.zeros(0), effort=np.zeros(0))
                w.write(conn, int(t * 1e9), ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))
    # a wrong topic: one line naming the bag and the topics it has, exit 2, nothing written
    bad = tmp_path / "bad_run"
    res = rmp("preprocess", "task=franka_reach", f"task.demos={tmp_path / 'bags'}", "task.topic=/arm/joints",
              "--run-dir", str(bad))
    assert len([ln for ln in res.stderr.splitlines() if ln.strip()]) == 1, res.stderr
    cli_error(res.returncode, res.stderr, tmp_path / "bags", "'/arm/joints'", "/joint_states", "task.topic")
    assert not (bad / "01_preprocess/demos.h5").exists()
    run = tmp_path / "run"
    res = rmp("run", "task=franka_reach", f"task.demos={tmp_path / 'bags'}", *SMOKE, "--run-dir", str(run), "-q")
    assert res.returncode == 0, res.stderr[-2000:]
    m = json.loads((run / "07_evaluate/metrics.json").read_text())
    assert m["aggregate"]["n_success"] == m["aggregate"]["n_rollouts"] == 2
    from rmpcli.io import read_artifact

    # franka_reach: one nominal demonstration for every hand leaf, and the joint velocity cap in the tree
    nominal = read_artifact(run / "02_select_nominal/nominal.h5", "nominal").attrs["nominal"]
    assert len(set(nominal.values())) == 1 and set(nominal) == {"gripper", "finger_left", "finger_right"}
    policy = read_artifact(run / "05_build_tree/policy.h5", "policy")
    assert {"velocity_cap", "posture"} <= set(policy.attrs["leaves"])
    # the posture's target: build-tree wrote the demonstrations' mean final configuration into the spec
    demos = read_artifact(run / "01_preprocess/demos.h5", "demos").data["joints"]
    ends = [demos["q"][e - 1] for e in demos["offsets"][1:]]
    assert np.allclose(policy.attrs["spec"]["leaves"]["posture"]["target"], np.mean(ends, axis=0), atol=1e-12)
    # sigma=auto: each leaf's sigma is 0.0147 x its demos' mean path length, from the preprocessed points
    fit = read_artifact(run / "03_fit_potential/potential.h5", "potential").attrs["fit"]
    subs = read_artifact(run / "01_preprocess/demos.h5", "demos").data["subtasks"]
    built = {m["subtask"]: m["sigma"] for m in policy.attrs["learned"].values()}
    assert set(built) == set(fit)
    for s, f in fit.items():
        x, off = subs[s]["x"], subs[s]["offsets"]
        mean_len = np.mean([np.linalg.norm(np.diff(x[a:b], axis=0), axis=1).sum()
                            for a, b in zip(off[:-1], off[1:], strict=True)])
        # the first sigma tried is the derived one (fit_potential.sigma_escalation may widen it after)
        assert f["sigma_rule"]["rule"] == "auto"
        assert f["sigma_tried"][0]["sigma"] == pytest.approx(0.0147 * mean_len, rel=1e-9)
        assert built[s] == pytest.approx(f["sigma"], rel=1e-12)
    assert "sigma=auto: 0.0147 x the demos' mean path length" in (run / "rmp.log").read_text()
    # and the run's summary lists what was derived, read back from the artifacts
    summary = (run / "07_evaluate/summary.md").read_text()
    row = next(ln for ln in summary.splitlines() if ln.startswith("| σ of each potential"))
    assert f"gripper {fit['gripper']['sigma']:.3g}" in row and row.endswith(" m |")
    assert "| static threshold at the start / end" in summary and "| horizon (" in summary


def test_franka_reach_derives_the_static_threshold_that_the_door_demos_need(tmp_path: Path):
    """The door recordings creep for ~1 s before moving: with a fixed 1 mrad static threshold the
    potential fitted on them has spurious minima and build-tree refuses it; the derived threshold
    (auto, franka_reach's default) cuts the creep, and the leaves pass their certificate."""
    # sigma pinned to the 1 cm this was found with: franka_reach's sigma=auto widens to 2.8 cm on the
    # creeping demos (their path is longer), and the escalation to 5.5 cm then passes
    # (docs/benchmarks/own_demos_derived.md)
    args = ["run", "task=franka_reach", "task.demos=data/franka/chewie_door_reaching", "potential.sigma=0.01", *SMOKE,
            "--no-report", "-q"]
    fixed = rmp(*args, "preprocess.static_threshold=0.001", "--run-dir", str(tmp_path / "fixed"), cwd=ROOT)
    cli_error(fixed.returncode, fixed.stderr, "tree.leaves.", "spurious_minima", "--allow-uncertified")
    # each warning says what follows: the next sigma, then that none is left
    assert "stop away from the goal with sigma=0.01 m" in fixed.stderr and "widening sigma to 0.015 m" in fixed.stderr
    assert "no wider sigma left (fit_potential.sigma_escalation)" in fixed.stderr
    auto = rmp(*args, "--run-dir", str(tmp_path / "auto"), cwd=ROOT)
    assert auto.returncode == 0, auto.stderr
    pol = json.loads((tmp_path / "auto/07_evaluate/metrics.json").read_text())
    assert pol["aggregate"]["n_rollouts"] == 2
    log = (tmp_path / "auto/rmp.log").read_text()
    assert "static_threshold=auto" in log
    from rmpcli.io import read_artifact

    th = read_artifact(tmp_path / "auto/01_preprocess/demos.h5", "demos").data["static_threshold"]
    assert th.shape == (6, 2) and (th[:, 0] > 0.008).all() and np.allclose(th[:, 1], th[:, 0] / 10, rtol=0.01)


@pytest.mark.slow
def test_franka_reach_on_fast_one_metre_reaches_needs_its_shared_nominal_and_velocity_cap(tmp_path: Path):
    """10 synthetic 1 m reaches logged at ~250 Hz (benchmarks/reach_standin.py, seed 1; two groups, with
    and without a via point over an obstacle). With the drawer's choices (a nominal per leaf, no
    velocity cap, 3x horizon, sigma 1 cm, every point in the metric fit) no rollout succeeded on one
    machine (the hand rolled 80-85° and stalled 0.1-0.2 m short) and 5 of 10 on another, where 5 stopped
    at a joint velocity limit. franka_reach's defaults: 9 or 10 of 10 (more than the drawer's choices),
    none past a velocity limit (the cap)."""
    import subprocess
    import sys

    demos = tmp_path / "demos"
    subprocess.run([sys.executable, str(ROOT / "benchmarks/reach_standin.py"), str(demos), "--seed", "1"],
                   check=True, capture_output=True)
    old = rmp("run", "task=franka_reach", f"task.demos={demos}", "tree=drawer", "select_nominal.nominal=per_subtask",
              "simulate.horizon_factor=3", "potential.sigma=0.01", "metric.max_angle_deg=180", "--no-report",
              "--run-dir", str(tmp_path / "old"), "-q")
    assert old.returncode == 0, old.stderr[-2000:]
    new = rmp("run", "task=franka_reach", f"task.demos={demos}", "--no-report", "--run-dir", str(tmp_path / "new"),
              "-q")
    assert new.returncode == 0, new.stderr[-2000:]
    got = {k: json.loads((tmp_path / k / "07_evaluate/metrics.json").read_text())["aggregate"] for k in ("old", "new")}
    assert got["old"]["n_rollouts"] == got["new"]["n_rollouts"] == 10
    assert got["new"]["n_success"] >= 9 and got["new"]["stop_reasons"].get("velocity", 0) == 0
    assert got["old"]["n_success"] < got["new"]["n_success"]


@pytest.mark.slow
def test_a_task_never_seen_gives_the_same_demos_in_every_format_and_succeeds(tmp_path: Path):
    """The issue's bar on a stand-in for a task the project has never seen (benchmarks/reach_standin.py,
    seed 3: 10 synthetic 1 m reaches), put on a uniform 250 Hz grid (robomimic files hold no stamps) and
    written with the real writer libraries as a CSV folder, a folder of ROS 2 bags (sqlite3 and MCAP),
    one bag cut at its gaps, a robomimic file and a LeRobot dataset: `rmp preprocess task=franka_reach`
    gives the same demos.h5 arrays from each (to rounding), and `rmp run` on the bags, with no other
    override, succeeds on at least 9 of the 10."""
    import subprocess
    import sys

    from helpers_formats import bag, csv_folder, lerobot, robomimic

    from rmpcli.io import read_artifact

    gen = tmp_path / "generated"
    subprocess.run([sys.executable, str(ROOT / "benchmarks/reach_standin.py"), str(gen), "--seed", "3"],
                   check=True, capture_output=True)
    rate = 250.0
    demos = []
    for d in load_demo_folder(gen, "franka"):
        t = np.arange(0.0, d.t[-1], 1.0 / rate)
        demos.append((t, np.stack([np.interp(t, d.t, d.x[:, j]) for j in range(7)], axis=1),
                      np.full((t.size, 2), 0.04)))
    bags = tmp_path / "bags"
    bags.mkdir()
    for k, d in enumerate(demos):
        bag(bags / f"demo_{k:02d}", [d], storage="mcap" if k % 2 else "sqlite3")
    paths = {"csv": csv_folder(tmp_path / "csv", demos), "bags": bags,
             "one_bag": bag(tmp_path / "one_bag", demos, storage="mcap"),
             "robomimic": robomimic(tmp_path / "demos.hdf5", demos, rate=rate),
             "lerobot": lerobot(tmp_path / "lerobot", demos, fps=rate)}
    arrays = {}
    for name, path in paths.items():
        run = tmp_path / f"pre_{name}"
        res = rmp("preprocess", "task=franka_reach", f"task.demos={path}", "--run-dir", str(run), "-q")
        assert res.returncode == 0, f"{name}: {res.stderr[-1500:]}"
        data = read_artifact(run / "01_preprocess/demos.h5", "demos").data
        arrays[name] = {"q": np.asarray(data["joints/q"] if "joints/q" in data else data["joints"]["q"]),
                        **{s: np.asarray(data["subtasks"][s]["x"]) for s in ("gripper", "finger_left", "finger_right")},
                        "duration": np.asarray(data["duration"])}
    ref = arrays.pop("csv")
    assert ref["q"].shape[0] == 10 * 200
    for name, got in arrays.items():
        for key, want in ref.items():
            assert got[key].shape == want.shape, (name, key)
            assert np.abs(got[key] - want).max() < 1e-6, (name, key, np.abs(got[key] - want).max())
    res = rmp("run", "task=franka_reach", f"task.demos={bags}", "--no-report", "--run-dir", str(tmp_path / "run"),
              "-q")
    assert res.returncode == 0, res.stderr[-2000:]
    agg = json.loads((tmp_path / "run/07_evaluate/metrics.json").read_text())["aggregate"]
    assert agg["n_rollouts"] == 10 and agg["n_success"] >= 9
