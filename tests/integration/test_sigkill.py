"""A stage killed with SIGKILL (here fit-metric, mid-training or mid-write) leaves the previous
artifact intact and no partial file; rerunning completes."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from test_cli_lasa import RMP, rmp

from rmpcli.io import read_artifact


@pytest.mark.skipif(os.name != "posix", reason="needs SIGKILL")
def test_sigkill_during_fit_metric_keeps_the_previous_artifact(tmp_path: Path):
    run = tmp_path / "run"
    for stage in ("preprocess", "select-nominal", "fit-potential", "fit-metric"):
        res = rmp(stage, "profile=smoke", "--run-dir", str(run), "-q")
        assert res.returncode == 0, res.stderr
    metric = run / "04_fit_metric/metric.h5"
    before = metric.read_bytes()
    # kill at several points of a longer fit: during start-up, training, the certificate and the write
    for delay in (0.5, 1.5, 2.5, 3.5, 4.5):
        proc = subprocess.Popen([*RMP, "fit-metric", "profile=smoke", "metric.n_updates=400", "--run-dir", str(run),
                                 "--force", "-q"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        finished = proc.poll() is not None
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        leftovers = [p.name for p in metric.parent.iterdir() if p.name != metric.name]
        # nothing but (at most) the hidden temp file of a write that SIGKILL interrupted, which is
        # never read and is removed by the next write
        assert all(re.fullmatch(r"\.metric\.h5\.\d+\.[0-9a-f]{8}\.tmp", n) for n in leftovers), leftovers
        now = metric.read_bytes()
        assert now == before or finished or read_artifact(metric, "metric").kind == "metric"
        if now != before:  # the run got to its atomic rename: the new file is complete
            before = now
    res = rmp("fit-metric", "profile=smoke", "--run-dir", str(run), "--force", "-q")
    assert res.returncode == 0, res.stderr
    read_artifact(metric, "metric")
    assert [p.name for p in metric.parent.iterdir()] == ["metric.h5"]
