"""End to end through the real ``rmp`` command on a LASA shape (smoke profile)."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_names, cli_error, number

from rmpcli.io import array_digest, read_artifact

RMP = [shutil.which("rmp")] if shutil.which("rmp") else [sys.executable, "-m", "rmpcli"]
STAGE_FILES = ["01_preprocess/demos.h5", "02_select_nominal/nominal.h5", "03_fit_potential/potential.h5",
               "04_fit_metric/metric.h5", "06_simulate/rollouts.h5", "07_evaluate/metrics.json",
               "07_evaluate/metrics.csv"]


def rmp(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*RMP, *args], capture_output=True, text=True, cwd=cwd, timeout=600)


def _user_error(res: subprocess.CompletedProcess, *parts) -> str:
    """A user error: exit 2, one line on stderr and nothing else, no traceback, naming each of ``parts``."""
    assert len([ln for ln in res.stderr.splitlines() if ln.strip()]) == 1, res.stdout + res.stderr
    return cli_error(res.returncode, res.stderr, *parts)


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("lasa") / "run"
    res = rmp("run", "profile=smoke", "task.shape=Sshape", "--run-dir", str(run), "-q")
    assert res.returncode == 0, res.stderr
    return run


def test_smoke_run_writes_every_stage_and_converges(smoke_run: Path):
    for f in STAGE_FILES:
        assert (smoke_run / f).is_file(), f
    metrics = json.loads((smoke_run / "07_evaluate/metrics.json").read_text())
    agg = metrics["aggregate"]
    assert agg["n_rollouts"] == 2
    assert agg["n_arrived"] == 2
    assert agg["max_final_distance"] < 1.0  # mm
    assert np.isfinite(agg["mean_dtw"]) and agg["mean_dtw"] > 0
    assert (smoke_run / "07_evaluate/summary.md").read_text().startswith("# rmp run: lasa_Sshape")
    pot = read_artifact(smoke_run / "03_fit_potential/potential.h5", "potential")
    assert pot.attrs["certificate"]["x"]["grad_goal_norm"]["passed"]
    assert "task:" in pot.provenance["config_yaml"]
    assert pot.provenance["seed"] == 0
    met = read_artifact(smoke_run / "04_fit_metric/metric.h5", "metric")
    assert met.attrs["certificate"]["x"]["min_eigenvalue"]["value"] > 0
    assert met.data["subtasks"]["x"]["loss_history"].shape == (60,)


def test_report_of_a_lasa_run_has_the_field_and_metric_figures(smoke_run: Path, tmp_path: Path):
    from helpers_report import check_report

    res = rmp("report", str(smoke_run), "--out", str(tmp_path / "rep"))
    assert res.returncode == 0, res.stderr
    titles = check_report(tmp_path / "rep/index.html", min_images=3)
    assert any("vector field" in t for t in titles) and any("energy" in t for t in titles)
    msg = _user_error(rmp("report", str(tmp_path / "nothing")))
    assert "metrics.json" in msg and "rmp run" in msg


def test_an_up_to_date_run_is_kept_and_a_single_stage_refuses_to_overwrite(smoke_run: Path):
    before = {f: _digest(smoke_run / f) for f in STAGE_FILES}
    res = rmp("run", "profile=smoke", "--run-dir", str(smoke_run), "--no-report")
    assert res.returncode == 0, res.stderr
    kept = [ln for ln in res.stderr.splitlines() if "up to date (kept" in ln]
    assert len(kept) == 6, res.stderr  # LASA: every stage but build-tree
    msg = _user_error(rmp("fit-metric", "profile=smoke", "--run-dir", str(smoke_run)))
    assert "metric.h5" in msg and "--force" in msg
    assert before == {f: _digest(smoke_run / f) for f in STAGE_FILES}
    # another task's run in the folder is not overwritten without --force
    _user_error(rmp("run", "task=drawer_closing", "profile=smoke", "--run-dir", str(smoke_run)),
                str(smoke_run), "'lasa_Sshape'", "drawer_closing", "--force")  # the folder, its task, ours
    assert before == {f: _digest(smoke_run / f) for f in STAGE_FILES}


def test_run_remakes_an_output_made_by_other_rmpcli_code(smoke_run: Path, tmp_path: Path):
    from rmpcli.io.provenance import code_sha256

    run = tmp_path / "run"
    shutil.copytree(smoke_run, run)
    mpath = run / "07_evaluate/metrics.json"
    metrics = json.loads(mpath.read_text())
    assert metrics["provenance"]["code_sha256"] == code_sha256()  # recorded by the code that made it
    metrics["provenance"]["code_sha256"] = "0" * 64  # as if an earlier rmpcli had written it
    mpath.write_text(json.dumps(metrics))
    res = rmp("run", "profile=smoke", "--run-dir", str(run), "--no-report")
    assert res.returncode == 0, res.stderr
    assert "evaluate: runs again: made by other rmpcli code" in res.stderr, res.stderr
    assert len([ln for ln in res.stderr.splitlines() if "up to date (kept" in ln]) == 5, res.stderr
    assert json.loads(mpath.read_text())["provenance"]["code_sha256"] == code_sha256()


def test_single_stages_rerun_with_force_reproduce_the_arrays(smoke_run: Path, tmp_path: Path):
    before = {k: array_digest(read_artifact(smoke_run / f, k)) for k, f in
              (("potential", STAGE_FILES[2]), ("metric", STAGE_FILES[3]), ("rollouts", STAGE_FILES[4]))}
    for stage in ("fit-potential", "fit-metric", "simulate"):
        res = rmp(stage, "profile=smoke", "--run-dir", str(smoke_run), "--force", "-q")
        assert res.returncode == 0, res.stderr
    after = {k: array_digest(read_artifact(smoke_run / f, k)) for k, f in
             (("potential", STAGE_FILES[2]), ("metric", STAGE_FILES[3]), ("rollouts", STAGE_FILES[4]))}
    assert before == after


def test_sigma_and_eta_auto_follow_the_demos_path_length(smoke_run: Path, tmp_path: Path):
    """potential.sigma=auto is sigma_per_length x the mean path length of the demos (computed here from
    the preprocessed points), potential.eta=auto is 1/sigma; both stored in the fit attrs."""
    run = tmp_path / "run"
    shutil.copytree(smoke_run, run)
    res = rmp("fit-potential", "profile=smoke", "potential.sigma=auto", "potential.eta=auto",
              "potential.sigma_per_length=0.02", "--run-dir", str(run), "--force", "-q")
    assert res.returncode == 0, res.stderr
    sub = read_artifact(run / STAGE_FILES[0], "demos").data["subtasks"]["x"]
    x, off = sub["x"], sub["offsets"]
    mean_len = np.mean([np.linalg.norm(np.diff(x[a:b], axis=0), axis=1).sum()
                        for a, b in zip(off[:-1], off[1:], strict=True)])
    fit = read_artifact(run / STAGE_FILES[2], "potential").attrs["fit"]["x"]
    assert fit["sigma_rule"] == {"rule": "auto", "per_length": 0.02, "mean_path_length": pytest.approx(mean_len)}
    assert fit["sigma_tried"][0]["sigma"] == pytest.approx(0.02 * mean_len, rel=1e-9)
    assert fit["eta"] == pytest.approx(1.0 / fit["sigma_tried"][0]["sigma"], rel=1e-12)


def test_missing_input_artifact_names_the_producing_stage(tmp_path: Path):
    msg = _user_error(rmp("fit-potential", "--run-dir", str(tmp_path / "empty")))
    assert "demos.h5" in msg and "rmp preprocess" in msg


def test_unknown_shape_lists_the_valid_ones(tmp_path: Path):
    msg = _user_error(rmp("preprocess", "task.shape=Sshpe", "--run-dir", str(tmp_path)))
    assert "Sshape" in msg and "Angle" in msg
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("override", "needle"),
    [("task.shpe=Angle", "task.shpe"), ("metric.lr=fast", "metric.lr"), ("preprocess.smooth_window=4", "odd"),
     ("task=nope", "lasa"), ("noequals", "key=value")],
)
def test_bad_overrides_fail_before_any_work(tmp_path: Path, override: str, needle: str):
    msg = _user_error(rmp("run", override, "--run-dir", str(tmp_path / "r")))
    assert needle in msg
    assert not (tmp_path / "r").exists()


def _write_demo(path: Path, rows: list[str]) -> None:
    path.write_text("t,x,y\n" + "\n".join(rows) + "\n")


def _good_rows(n: int = 60, phase: float = 0.0) -> list[str]:
    t = np.linspace(0, 2, n)
    x = 30 * np.cos(np.pi * t / 2 + phase) - 30 * np.cos(np.pi + phase)
    y = 20 * np.sin(np.pi * t / 2) - 20 * np.sin(np.pi)
    return [f"{a:.6f},{b:.6f},{c:.6f}" for a, b, c in zip(t, x, y, strict=True)]


def test_user_demo_folder_runs_and_bad_files_are_named(tmp_path: Path):
    demos = tmp_path / "demos"
    demos.mkdir()
    for i in range(3):
        _write_demo(demos / f"demo_{i:02d}.csv", _good_rows(phase=0.05 * i))
    res = rmp("run", "profile=smoke", "task.source=point", f"task.demos={demos}", "task.name=mine",
              "--run-dir", str(tmp_path / "ok"), "-q")
    assert res.returncode == 0, res.stderr
    assert json.loads((tmp_path / "ok/07_evaluate/metrics.json").read_text())["aggregate"]["n_rollouts"] == 2
    # other demos into the same folder: refused in one line, the first run kept (no silent replacement)
    other = tmp_path / "other"
    shutil.copytree(demos, other)
    before = (tmp_path / "ok/01_preprocess/demos.h5").read_bytes()
    _user_error(rmp("run", "profile=smoke", "task.source=point", f"task.demos={other}", "task.name=mine",
                    "--run-dir", str(tmp_path / "ok"), "-q"),
                tmp_path / "ok", demos, other, "--run-dir")  # the folder, its demos, the new ones, the way out
    assert (tmp_path / "ok/01_preprocess/demos.h5").read_bytes() == before

    rows = _good_rows()
    rows[10] = "0.338983,nan,1.0"
    _write_demo(demos / "demo_01.csv", rows)
    _user_error(rmp("preprocess", "task.source=point", f"task.demos={demos}", "--run-dir", str(tmp_path / "bad")),
                demos / "demo_01.csv", "row 12", "'x'", "'nan'")  # file, row (header is row 1), column, value
    assert not (tmp_path / "bad").exists()

    _write_demo(demos / "demo_01.csv", _good_rows(n=9))
    msg = _user_error(rmp("preprocess", "task.source=point", f"task.demos={demos}", "--run-dir", str(tmp_path / "bad")),
                      demos / "demo_01.csv")
    assert_names(msg.replace(str(tmp_path), "<tmp>"), number(9), number(15))  # fewer samples than the window


def test_help_lists_every_stage():
    res = rmp("--help")
    assert res.returncode == 0
    for cmd in ("preprocess", "select-nominal", "fit-potential", "fit-metric", "simulate", "evaluate", "run"):
        assert cmd in res.stdout


def test_drawer_smoke_run_on_the_shipped_franka_demos(tmp_path: Path):
    """The real Franka demos: joint space -> FK -> object frame -> per-subtask fits and rollouts."""
    run = tmp_path / "drawer"
    res = rmp("run", "task=drawer_closing", "profile=smoke", "--run-dir", str(run), "-q")
    assert res.returncode == 0, res.stderr
    demos = read_artifact(run / "01_preprocess/demos.h5", "demos")
    assert demos.attrs["subtasks"] == ["gripper", "finger_left", "finger_right"]
    assert demos.attrs["object_frame"] == "virtual"
    for s in demos.attrs["subtasks"]:
        x = demos.data["subtasks"][s]["x"]
        ends = x[demos.data["subtasks"][s]["offsets"][1:] - 1]
        assert np.allclose(ends, 0.0, atol=1e-12)  # every demo ends at the origin of every subtask
        assert 0.0 < demos.attrs["end_spread_m"][s] < 0.05  # m, what the per-demo shift absorbs
    # fingertips sit 4 cm either side of the gripper centre along the whole motion
    gap = np.linalg.norm(demos.data["subtasks"]["finger_left"]["x"] + demos.data["subtasks"]["finger_left"]["shift"]
                         .repeat(100, 0) - demos.data["subtasks"]["finger_right"]["x"]
                         - demos.data["subtasks"]["finger_right"]["shift"].repeat(100, 0), axis=1)
    assert np.allclose(gap, 2 * 0.03999, atol=1e-6)
    metrics = json.loads((run / "07_evaluate/metrics.json").read_text())
    assert set(metrics["per_subtask"]) == {"gripper", "finger_left", "finger_right"}
    assert metrics["aggregate"]["n_rollouts"] == 2


def test_joint_values_outside_the_robot_limits_are_refused(tmp_path: Path):
    src = Path(__file__).resolve().parents[2] / "data/franka/drawer_closing"
    demos = tmp_path / "demos"
    demos.mkdir()
    for f in sorted(src.glob("demo_0[0-2].csv")):
        (demos / f.name).write_text(f.read_text())
    lines = (demos / "demo_01.csv").read_text().splitlines()
    cells = lines[5].split(",")
    cells[4] = "-3.5"  # q4 below its datasheet limit -3.0718
    lines[5] = ",".join(cells)
    (demos / "demo_01.csv").write_text("\n".join(lines) + "\n")
    msg = _user_error(rmp("preprocess", "task=drawer_closing", f"task.demos={demos}", "--run-dir", str(tmp_path / "r")))
    assert "demo_01.csv" in msg and "q4" in msg and "-3.0718" in msg
    assert not (tmp_path / "r").exists()


def test_build_tree_refuses_a_point_task_and_a_missing_artifact(tmp_path: Path):
    msg = _user_error(rmp("build-tree", "--run-dir", str(tmp_path / "r")))
    assert "robot=panda" in msg
    msg = _user_error(rmp("build-tree", "task=drawer_closing", "tree.leaves.gripper.type=lerned",
                          "--run-dir", str(tmp_path / "r")))
    assert "learned" in msg and "joint_limit" in msg  # the spec is checked before any artifact is read
    msg = _user_error(rmp("build-tree", "task=drawer_closing", "--run-dir", str(tmp_path / "r")))
    assert "demos.h5" in msg and "rmp preprocess" in msg


def test_fit_metric_leaves_out_points_too_far_from_the_gradient(smoke_run: Path, tmp_path: Path):
    from rmpcli.learn.stored import load_potential

    run = tmp_path / "run"
    shutil.copytree(smoke_run, run)
    res = rmp("fit-metric", "profile=smoke", "metric.max_angle_deg=30", "--run-dir", str(run), "--force", "-q")
    assert res.returncode == 0, res.stderr
    fit = read_artifact(run / STAGE_FILES[3], "metric").attrs["fit"]["x"]
    # the count, independently: angle between -∇Φ and the unit direction at every training point
    demos = read_artifact(run / STAGE_FILES[0], "demos").data["subtasks"]["x"]
    x, u = np.asarray(demos["x"]), np.asarray(demos["u"])
    g = load_potential(read_artifact(run / STAGE_FILES[2], "potential"), "x").grad(x)
    ang = np.degrees(np.arccos(np.clip((-g * u).sum(1) / np.linalg.norm(g, axis=1), -1, 1)))
    assert fit["n_left_out"] == int((ang >= 30).sum()) > 0
    assert fit["n_points"] + fit["n_left_out"] == len(x) and fit["max_angle_deg"] == 30.0
    full = read_artifact(smoke_run / STAGE_FILES[3], "metric").attrs["fit"]["x"]
    assert full["n_left_out"] == 0 and full["n_points"] == len(x)  # the default (180°) trains on all
    before = (run / STAGE_FILES[3]).read_bytes()
    res = rmp("fit-metric", "profile=smoke", "metric.max_angle_deg=1e-9", "--run-dir", str(run), "--force", "-q")
    cli_error(res.returncode, res.stderr, "metric.max_angle_deg", "1e-09")  # the key, and the value that leaves none
    assert (run / STAGE_FILES[3]).read_bytes() == before  # the earlier artifact is untouched


def test_fit_metric_with_the_path_loss_records_the_fine_tune(smoke_run: Path, tmp_path: Path):
    run = tmp_path / "run"
    shutil.copytree(smoke_run, run)
    res = rmp("fit-metric", "profile=smoke", "metric.loss=path", "metric.path.updates=8", "--run-dir", str(run),
              "--force")
    assert res.returncode == 0, res.stderr
    art = read_artifact(run / STAGE_FILES[3], "metric")
    fit, sub = art.attrs["fit"]["x"], art.data["subtasks"]["x"]
    assert fit["loss"] == "path" and fit["path"]["updates"] == 8
    assert sub["path_error_history"].shape == (8,) and np.isfinite(sub["path_loss_history"]).all()
    assert fit["path"]["final_path_error"] == pytest.approx(float(sub["path_error_history"][-1]))
    assert art.attrs["certificate"]["x"]["min_eigenvalue"]["passed"]
    # the direction fit before it is the default run's, bit for bit (same seed, same updates)
    ref = read_artifact(smoke_run / STAGE_FILES[3], "metric").data["subtasks"]["x"]
    np.testing.assert_array_equal(sub["loss_history"], ref["loss_history"])
    assert not np.array_equal(sub["layers"]["00"]["weight"], ref["layers"]["00"]["weight"])  # then fine-tuned
    # the old spelling of the direction penalty is refused with the new key named
    msg = _user_error(rmp("fit-metric", "profile=smoke", "metric.loss=l2", "--run-dir", str(run), "--force"))
    assert "metric.loss" in msg and "metric.criterion=l2" in msg


def test_every_artifact_of_a_run_has_its_layout_and_a_damaged_one_is_refused(smoke_run: Path, tmp_path: Path):
    import h5py

    from rmpcli.io.kind_tables import KINDS
    from rmpcli.io.kinds import layout_error

    kinds = ["demos", "nominal", "potential", "metric", "rollouts"]  # a point task has no policy
    for f, kind in zip(STAGE_FILES[:5], kinds, strict=True):
        art = read_artifact(smoke_run / f, kind)
        assert layout_error(KINDS[kind], art.data, art.attrs, strict=True) is None, f
    run = tmp_path / "run"
    shutil.copytree(smoke_run, run)
    with h5py.File(run / STAGE_FILES[2], "a") as h:  # a potential without its tilt
        del h["data/subtasks/x/tilt"]
    before = (run / STAGE_FILES[3]).read_bytes()
    _user_error(rmp("fit-metric", "profile=smoke", "--run-dir", str(run), "--force"), run / STAGE_FILES[2],
                "/data/subtasks/x/tilt", "docs/artifacts.md", "rmp fit-potential --force")
    assert (run / STAGE_FILES[3]).read_bytes() == before  # nothing written
    with h5py.File(run / STAGE_FILES[2], "a") as h:  # a tilt of another dimension than the task's
        h["data/subtasks/x/tilt"] = np.zeros(3)
    _user_error(rmp("fit-metric", "profile=smoke", "--run-dir", str(run), "--force"), run / STAGE_FILES[2],
                "/data/subtasks/x/tilt", "(3,)", "(m,)", re.compile(r"\bm ?= ?2\b"))
    assert (run / STAGE_FILES[3]).read_bytes() == before


def test_fit_metric_certifies_that_the_leaf_arrives_and_refits_one_that_does_not(smoke_run: Path, tmp_path: Path):
    met = read_artifact(smoke_run / STAGE_FILES[3], "metric")
    cert, fit = met.attrs["certificate"]["x"]["convergence"], met.attrs["fit"]["x"]["convergence"]
    n_demos = len(read_artifact(smoke_run / STAGE_FILES[0], "demos").data["demo_names"])
    assert cert["passed"] and fit["attempt"] == 0 and fit["seed"] == 0
    assert fit["n_rollouts"] == fit["n_converged"] == n_demos
    # simulate rolls out the same leaf from the first demos' starts: evaluate's final distances are among the check's
    agg = json.loads((smoke_run / "07_evaluate/metrics.json").read_text())["aggregate"]
    assert agg["max_final_distance"] <= cert["value"] + 1e-12 < 1.0  # mm
    # the rollouts the check ran are simulate's, sample for sample (the same code path, leaf_rollouts)
    from rmpcli.config.compose import compose
    from rmpcli.learn.leaf_rollouts import leaf_rollouts
    from rmpcli.learn.stored import load_metric, load_potential
    from rmpcli.stages.settings import leaf_run

    cfg = compose(["profile=smoke", "task.shape=Sshape"])
    ro, _ = leaf_rollouts(leaf_run(cfg), read_artifact(smoke_run / STAGE_FILES[0], "demos"), "x",
                          load_potential(read_artifact(smoke_run / STAGE_FILES[2], "potential"), "x"),
                          load_metric(met, "x"), np.arange(n_demos))
    sim = read_artifact(smoke_run / "06_simulate/rollouts.h5", "rollouts").data["subtasks"]["x"]["x"]
    # (simulate's smoke run has 2 starts and their horizon; the check all of them and the longest horizon)
    np.testing.assert_array_equal(ro.x.transpose(1, 0, 2)[: sim.shape[0], : sim.shape[1]], sim)
    # a tolerance no rollout meets: refitted with seed 1000, then the nearer of the two kept, its certificate failed
    run = tmp_path / "run"
    shutil.copytree(smoke_run, run)
    res = rmp("fit-metric", "profile=smoke", "evaluate.converge_tolerance=1e-30", "fit_metric.convergence_refits=1",
              "--run-dir", str(run), "--force")
    assert res.returncode == 0, res.stderr
    assert "(seed 0); refitting with seed 1000" in res.stderr
    assert "(seed 1000); no refit left (fit_metric.convergence_refits): the best fit is kept" in res.stderr
    art = read_artifact(run / STAGE_FILES[3], "metric")
    cert, fit = art.attrs["certificate"]["x"]["convergence"], art.attrs["fit"]["x"]["convergence"]
    tried = fit["attempts"]
    assert [t["seed"] for t in tried] == [0, 1000] and not any(t["passed"] for t in tried)
    kept = min(range(2), key=lambda i: tried[i]["value"])  # neither arrives: the nearer one
    assert fit["attempt"] == kept and fit["seed"] == tried[kept]["seed"] and cert["value"] == tried[kept]["value"]
    assert not cert["passed"] and cert["limit"] == 1e-30
    assert fit["discarded_train_time_s"] == pytest.approx(tried[1 - kept]["train_time_s"])
    # the kept network is the one its seed gives, bit for bit
    other = tmp_path / "seeded"
    shutil.copytree(smoke_run, other)
    res = rmp("fit-metric", "profile=smoke", f"seed={fit['seed']}", "--run-dir", str(other), "--force", "-q")
    assert res.returncode == 0, res.stderr
    ref = read_artifact(other / STAGE_FILES[3], "metric").data["subtasks"]["x"]["layers"]
    for name, layer in art.data["subtasks"]["x"]["layers"].items():
        np.testing.assert_array_equal(layer["weight"], ref[name]["weight"])
    # a collapsed metric (a flow gain no fit reaches): refitted, reported, kept with its certificate failed
    res = rmp("fit-metric", "profile=smoke", "fit_metric.min_flow_gain=50", "fit_metric.convergence_refits=1",
              "--run-dir", str(run), "--force")
    assert res.returncode == 0, res.stderr
    assert "its metric collapsed: median |M^-1 grad Phi| / |grad Phi| on the demos" in res.stderr
    assert "(seed 0); refitting with seed 1000" in res.stderr
    flow = read_artifact(run / STAGE_FILES[3], "metric").attrs["certificate"]["x"]["flow_gain"]
    assert not flow["passed"] and flow["limit"] == 50 and 0 < flow["value"] < 50


def test_a_change_to_what_the_convergence_check_reads_remakes_the_metric(smoke_run: Path):
    from rmpcli.config.compose import compose
    from rmpcli.stages.staleness import rerun_reason

    def reason(*extra: str) -> str | None:
        return rerun_reason(compose(["profile=smoke", "task.shape=Sshape", f"run_dir={smoke_run}", *extra]),
                            "fit_metric")

    assert reason() is None
    assert reason("evaluate.converge_tolerance=0.5") == "config changed: evaluate.converge_tolerance 1.0 -> 0.5"
    assert reason("simulate.damping=10") == "config changed: simulate.damping 30.0 -> 10.0"
    assert reason("evaluate.n_resample=100") is None  # evaluate's other keys do not touch the fit


def test_the_run_log_ends_with_the_error_that_ended_the_run(smoke_run: Path, tmp_path: Path):
    run = tmp_path / "run"
    shutil.copytree(smoke_run, run)
    res = rmp("run", "profile=smoke", "task.shape=Sshape", "preprocess.static_threshold=1000", "--run-dir", str(run),
              "-q")
    assert res.returncode == 2
    shown = [ln for ln in res.stderr.splitlines() if ln.startswith("error: ")]
    assert len(shown) == 1 and "preprocess.static_threshold" in shown[0]
    last = (run / "rmp.log").read_text().strip().splitlines()[-1]
    assert last.endswith(shown[0]) and " ERROR " in last  # the terminal's line, once, in the log


def test_each_artifact_records_the_inputs_the_stage_table_declares(smoke_run: Path):
    """The stage table is the wiring: a point task's artifacts record exactly the inputs it declares."""
    from helpers_stages import assert_inputs_follow_table

    seen = assert_inputs_follow_table(smoke_run, ["profile=smoke", "task.shape=Sshape"])
    assert "build_tree" not in seen  # a point task has no tree
    assert seen["simulate"] == ["01_preprocess/demos.h5", "03_fit_potential/potential.h5", "04_fit_metric/metric.h5"]
    assert seen["fit_potential"] == ["01_preprocess/demos.h5", "02_select_nominal/nominal.h5"]
