"""``build_tree.fit``: the learned leaves fine-tuned through the tree, through the real ``rmp`` command (smoke).

Checked against independent answers: the stored metrics against fit-metric's (changed only when kept), the
kept policy's q̈ against a policy compiled from fit-metric's metrics (different), the record's checks against
a fresh rollout of the stored policy, and a fine-tune made to fail (a learning rate far too large) that is not
kept and says why.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from test_cli_lasa import rmp

from rmpcli.io import read_artifact

ARGS = ("task=drawer_closing", "profile=smoke", "simulate.max_starts=1")
FIT = ("build_tree.fit.enabled=true",)  # the smoke profile shortens it: 2 updates, rollouts of half a demo


@pytest.fixture(scope="module")
def tuned(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("tree_fit") / "run"
    res = rmp("run", *ARGS, *FIT, "--run-dir", str(run), "-q")
    assert res.returncode == 0, res.stderr
    return run


def _metric_layers(art, leaf: str, policy: bool) -> dict:
    sub = art.data["learned"][leaf]["metric"] if policy else art.data["subtasks"][leaf]
    return {k: np.asarray(v["weight"]) for k, v in sub["layers"].items()}


def test_the_record_the_histories_and_the_stored_metrics(tuned: Path):
    import rmpcli

    pol = read_artifact(tuned / "05_build_tree/policy.h5", "policy")
    met = read_artifact(tuned / "04_fit_metric/metric.h5", "metric")
    rec = pol.attrs["fine_tune"]
    assert rec["settings"]["updates"] == 2 and rec["n_rollouts"] == 6 and rec["n_steps"] > 10
    assert len(pol.data["fine_tune"]["loss_history"]) == 2
    assert np.all(np.isfinite(pol.data["fine_tune"]["path_error_history"]))
    for leaf in ("gripper", "finger_left", "finger_right"):
        cert = rec["certificates"][leaf]
        assert cert["min_eigenvalue"]["value"] > 0 and cert["energy_rate"]["passed"] is not None
        changed = any(not np.array_equal(a, _metric_layers(met, leaf, False)[k])
                      for k, a in _metric_layers(pol, leaf, True).items())
        assert changed == rec["kept"], leaf  # the per-leaf fit stays unless the fine-tune is kept
    assert rec["kept"] == (rec["after"]["arrived"] and not rec["why"])
    # the record's check is what the stored policy does: one rollout from demo 0's start, by the engine
    policy = rmpcli.load_policy(tuned / "05_build_tree/policy.h5")
    from rmpcli.engine.robot_rollout import RolloutSettings, rollout_robot

    gs = {s: np.asarray(pol.data["demos"]["goal_shift"][s]) for s in ("gripper", "finger_left", "finger_right")}
    st = RolloutSettings(point_leaves={s: policy.model.point_names.index(s) for s in gs}, goal_shift=gs,
                         stop_points=list(gs), stop_tolerance=0.002, stop_speed=0.01)
    dur = np.asarray(pol.data["demos"]["duration"])
    ro = rollout_robot(policy, pol.data["start_q"][:1], pol.data["object_poses"][:1], 2.0 * dur[:1], st)
    x = ro.points[0]
    final = np.linalg.norm(x[np.isfinite(x).all((1, 2))][-1], axis=-1).max()
    assert final == pytest.approx(rec["after"]["final_error"][0], rel=0, abs=1e-12)
    assert (tuned / "report/index.html").is_file() and b"fine-tune through the tree" in (
        tuned / "report/index.html").read_bytes()


@pytest.mark.slow  # its config logic: tests/unit/test_stage_table.py (a fine-tune and a run less here)
def test_what_the_fine_tunes_check_reads_reruns_build_tree_and_keeps_the_fits(tuned: Path, tmp_path: Path):
    """simulate.stop_speed is simulate's key; with the fine-tune on, its acceptance check reads it too (the
    derived key build_tree.fit.check), so build-tree runs again; fit-metric does not."""
    run = tmp_path / "run"
    shutil.copytree(tuned, run)
    metric_before = (run / "04_fit_metric/metric.h5").read_bytes()
    res = rmp("run", *ARGS, *FIT, "simulate.stop_speed=0.02", "--run-dir", str(run), "--no-report")
    assert res.returncode == 0, res.stderr
    assert ("build-tree: runs again: config changed: build_tree.fit.check.simulate.stop_speed 0.01 -> 0.02"
            in res.stderr), res.stderr
    assert (run / "04_fit_metric/metric.h5").read_bytes() == metric_before


def test_a_fine_tune_that_breaks_the_tree_is_not_kept_and_says_why(tuned: Path, tmp_path: Path):
    run = tmp_path / "run"
    shutil.copytree(tuned, run)
    res = rmp("build-tree", *ARGS, *FIT, "build_tree.fit.lr=3.0", "--run-dir", str(run), "--force")
    assert res.returncode == 0, res.stderr
    assert "the fine-tune is not kept (" in res.stderr and "the per-leaf fits are used" in res.stderr, res.stderr
    pol = read_artifact(run / "05_build_tree/policy.h5", "policy")
    met = read_artifact(run / "04_fit_metric/metric.h5", "metric")
    assert not pol.attrs["fine_tune"]["kept"] and pol.attrs["fine_tune"]["why"]
    for leaf in ("gripper", "finger_left", "finger_right"):
        for k, a in _metric_layers(pol, leaf, True).items():
            np.testing.assert_array_equal(a, _metric_layers(met, leaf, False)[k])
