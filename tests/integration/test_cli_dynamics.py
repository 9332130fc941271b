"""The dynamics mode through the real ``rmp`` command: a pushed, torque-controlled Panda closes the
articulated drawer (smoke-sized fits, physics at 1 kHz as in the full run)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_cli_lasa import rmp

from rmpcli.io import read_artifact

pytestmark = pytest.mark.sim


@pytest.mark.slow  # the README usage test runs this same run and checks its outcome
def test_a_pushed_drawer_run_closes_the_drawer_and_records_the_physics(tmp_path: Path):
    run = tmp_path / "push"
    res = rmp("run", "task=drawer_closing", "scenario=push", "profile=smoke", "simulate.dt=0.001",
              "simulate.hand_rate=1000", "simulate.check_rate=100", "simulate.record_every=20",
              "simulate.max_starts=1", "--run-dir", str(run), "-q")
    assert res.returncode == 0, res.stderr[-3000:]
    ro = read_artifact(run / "06_simulate/rollouts.h5", "rollouts")
    assert ro.attrs["mode"] == "dynamics" and ro.attrs["controller"]["torque_limit"][0] == 87.0
    d = ro.data
    S = len(d["t"])
    assert d["objects"]["drawer"]["q"].shape == (1, S) and d["dynamics"]["tau_applied"].shape == (1, S, 7)
    opening = d["objects"]["drawer"]["q"][0]
    assert opening[0] == pytest.approx(float(d["objects"]["drawer"]["q_start"][0])) and opening[0] > 0.1
    # one seeded 20 N push of 0.2 s at 30 % of the demo's duration, recorded
    assert d["pushes"]["rollout"].tolist() == [0] and np.linalg.norm(d["pushes"]["force"][0]) == pytest.approx(20.0)
    assert d["pushes"]["duration"][0] == pytest.approx(0.2)
    t, err, t0 = d["t"], d["dynamics"]["tracking_error"][0], d["pushes"]["start"][0]
    during, before = (t >= t0) & (t < t0 + 0.3), (t > 0.5) & (t < t0)
    assert np.nanmax(err[during]) > 1e-3 > 1e3 * np.nanmax(err[before])  # the push moved the arm off its reference
    tau = d["dynamics"]["tau_applied"][0]
    assert np.nanmax(np.abs(tau) / np.asarray(ro.attrs["controller"]["torque_limit"])) <= 1.0 + 1e-12
    m = json.loads((run / "07_evaluate/metrics.json").read_text())
    row = m["per_rollout"][0]
    assert row["drawer_closed"] and row["drawer_opening_final"] <= 0.005 and row["success"]
    assert row["peak_force_drawer_front"] > 0 and row["clipped_fraction"] <= 0.01
    assert "drawer closed at the end" in (run / "07_evaluate/summary.md").read_text()
    assert (run / "report/dynamics.png").is_file()
