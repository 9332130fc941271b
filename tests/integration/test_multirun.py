"""Hydra multiruns through the joblib launcher, and the sweep comparison table."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from helpers import assert_names, number
from test_cli_lasa import rmp


def test_two_variants_two_seeds_in_parallel_give_one_table(tmp_path: Path):
    sweep = tmp_path / "sweep"
    res = rmp("run", "-m", "metric=default,identity", "seed=0,1", "profile=smoke", "simulate.max_starts=1",
              "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "--sweep-dir", str(sweep), cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    printed = res.stdout + res.stderr  # parallel jobs' lines interleave: each says whose it is
    assert "[job 0][INFO] rmp run" in printed and "[job 3][INFO] rmp run" in printed
    jobs = sorted(p for p in sweep.iterdir() if p.is_dir())
    assert [p.name for p in jobs] == ["0", "1", "2", "3"]
    for job in jobs:  # each job: its own run folder, config, log and status
        assert (job / "07_evaluate/metrics.json").is_file() and (job / ".hydra/overrides.yaml").is_file()
        assert json.loads((job / "job_status.json").read_text())["ok"] is True
        assert (job / "run.log").stat().st_size > 0
    seeds = {json.loads((j / "job_status.json").read_text())["overrides"][1] for j in jobs}
    assert seeds == {"seed=0", "seed=1"}
    res = rmp("report", "--sweep", str(sweep))
    assert res.returncode == 0, res.stderr
    summ = pd.read_csv(sweep / "sweep_summary.csv")
    assert len(summ) == 2 and summ["n_jobs"].tolist() == [2, 2]
    assert {"metric=default profile=smoke simulate.max_starts=1",
            "metric=identity profile=smoke simulate.max_starts=1"} == set(summ["variant"])
    per_job = pd.read_csv(sweep / "sweep.csv")
    for v, g in per_job.groupby("variant"):  # the table's mean is the mean over that variant's seeds
        row = summ[summ["variant"] == v].iloc[0]
        assert abs(row["mean_dtw_mean"] - g["mean_dtw"].mean()) < 1e-9
        ref = float(np.std(g["mean_dtw"].to_numpy(), ddof=1))  # the sample std, by numpy
        assert abs(row["mean_dtw_std"] - ref) < 1e-12
    assert "sweep.png" in (sweep / "sweep.md").read_text() and "sample std" in (sweep / "sweep.md").read_text()
    page = (sweep / "sweep.html").read_text()
    assert "id='sweep_chart'" in page and "DTW per point to the demo, mean" in page  # the interactive chart
    # the comparison table is printed in the terminal too, not only a path
    assert "variant" in res.stdout and "metric=identity" in res.stdout and "sweep.html" in res.stdout


def test_a_failing_job_fails_the_sweep_and_quiet_keeps_only_the_errors(tmp_path: Path):
    sweep = tmp_path / "sweep"
    res = rmp("run", "-m", "task.shape=Sshape,Nope", "profile=smoke", "--sweep-dir", str(sweep), "-q", cwd=tmp_path)
    assert res.returncode == 2
    printed = res.stdout + res.stderr
    assert "INFO" not in printed and "Launching" not in printed  # -q: no job or Hydra progress lines
    assert "[ERROR]" in printed and "Nope" in printed  # ... but the failing job's error
    assert "INFO" in (sweep / "0/run.log").read_text()  # the job's own log keeps everything
    last = [ln for ln in res.stderr.splitlines() if ln.strip()][-1]
    assert last.startswith("error: "), res.stderr  # how many failed and which, where, and what to read
    assert_names(last.replace(str(sweep), "<sweep>"), number(1), "<sweep>", "job_status.json")
    status = json.loads((sweep / "1/job_status.json").read_text())
    assert status["ok"] is False and "Nope" in status["error"]


def test_a_sweep_through_the_submitit_launcher_runs_locally(tmp_path: Path):
    """The cluster path (hydra-submitit-launcher, the `cluster` extra) with its local executor: the
    same pickling, submission and result collection as on SLURM, without a cluster."""
    import pytest

    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    sweep = tmp_path / "sweep"
    res = rmp("run", "-m", "seed=0,1", "profile=smoke", "simulate.max_starts=1", "hydra/launcher=submitit_local",
              "hydra.launcher.timeout_min=20", "--sweep-dir", str(sweep), "-q", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-6000:]
    for job in ("0", "1"):
        assert json.loads((sweep / job / "job_status.json").read_text())["ok"] is True
        assert (sweep / job / "07_evaluate/metrics.json").is_file()
    logs = sorted((sweep / ".submitit").glob("*_log.out"))  # submitit's own per-job logs, one folder
    assert len(logs) == 2, sorted(p.name for p in (sweep / ".submitit").rglob("*"))
    a, b = (json.loads((sweep / j / "07_evaluate/metrics.json").read_text()) for j in ("0", "1"))
    assert a["aggregate"]["mean_dtw"] != b["aggregate"]["mean_dtw"]  # two seeds, two fits


def test_a_deleted_key_reaches_every_job_and_a_misspelt_one_fails_before_any(tmp_path: Path):
    """``~task.scene`` in a multirun: Hydra cannot delete a schema field, so the jobs reset it to its
    schema default (no scene objects), as a single run does; the job's status shows ``~task.scene``.
    A key the schema lacks is refused in one line before any job starts."""
    from rmpcli.io import read_artifact

    sweep = tmp_path / "sweep"
    res = rmp("run", "-m", "task=drawer_closing", "~task.scene", "~tree.obstacles.cabinet",
              "~tree.leaves.avoid_cabinet", "seed=0,1", "profile=smoke", "simulate.max_starts=1", "--no-report",
              "--sweep-dir", str(sweep), "-q", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    for job in ("0", "1"):
        status = json.loads((sweep / job / "job_status.json").read_text())
        assert status["ok"] is True and "~task.scene" in status["overrides"]
        assert read_artifact(sweep / job / "06_simulate/rollouts.h5", "rollouts").attrs["objects"] == {}
    bad = rmp("run", "-m", "task=drawer_closing", "~task.sceen", "seed=0,1", "--sweep-dir", str(tmp_path / "bad"),
              cwd=tmp_path)
    lines = [ln for ln in bad.stderr.splitlines() if ln.strip()]
    assert bad.returncode == 2 and lines == ["error: ~task.sceen: no such key to delete (check its spelling)"]
    assert not (tmp_path / "bad").exists()
    # a misspelt key inside the YAML's tree: the first job's config is composed once, before any job
    bad = rmp("run", "-m", "task=drawer_closing", "~tree.leaves.avoid_cabnet", "seed=0,1", "--sweep-dir",
              str(tmp_path / "bad2"), cwd=tmp_path)
    lines = [ln for ln in bad.stderr.splitlines() if ln.strip()]
    assert bad.returncode == 2 and lines == ["error: ~tree.leaves.avoid_cabnet: no such key to delete (check its "
                                             "spelling)"]
    assert not (tmp_path / "bad2").exists()


def test_a_sweep_over_a_task_of_your_own_config_folder(tmp_path: Path):
    """-m with --config-dir: the first job is composed (to refuse a bad override at once) with the user's folder."""
    conf = tmp_path / "my_conf" / "task"
    conf.mkdir(parents=True)
    (conf / "mine.yaml").write_text("# @package _global_\ndefaults:\n  - lasa\n  - _self_\ntask:\n  name: mine\n"
                                    "  shape: Angle\n")
    sweep = tmp_path / "sweep"
    res = rmp("run", "-m", "--config-dir", str(tmp_path / "my_conf"), "task=mine", "seed=0,1", "profile=smoke",
              "simulate.max_starts=1", "--sweep-dir", str(sweep), "-q", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert sorted(p.name for p in sweep.iterdir() if p.is_dir()) == ["0", "1"]
    assert all(json.loads((sweep / j / "job_status.json").read_text())["ok"] for j in ("0", "1"))
