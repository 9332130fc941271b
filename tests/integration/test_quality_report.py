"""preprocess writes a demonstration quality report and flags the demo that differs."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from rmpcli.cli import main


def _demo(path: Path, bump: float, duration: float = 2.0) -> None:
    t = np.linspace(0, duration, 80)
    s = t / duration
    x = 40 * (1 - s)
    y = 20 * np.sin(np.pi * s) * (1 + bump) + 0.3 * np.sin(7 * s + bump)
    path.write_text("t,x,y\n" + "\n".join(f"{a:.6f},{b:.6f},{c:.6f}" for a, b, c in zip(t, x, y, strict=True)) + "\n")


def test_the_odd_demo_is_flagged(tmp_path: Path, monkeypatch, caplog):
    d = tmp_path / "demos"
    d.mkdir()
    for i in range(6):
        _demo(d / f"demo_{i:02d}.csv", bump=0.02 * i)
    _demo(d / "demo_06.csv", bump=-2.0)  # bulges the other way
    _demo(d / "demo_07.csv", bump=0.05, duration=9.0)  # the same path, 4.5 x slower
    run = tmp_path / "run"
    monkeypatch.setattr(sys, "argv", ["rmp", "preprocess", "task.source=point", "task.name=mine", f"task.demos={d}",
                                      "--run-dir", str(run)])
    with pytest.raises(SystemExit) as exc:
        main()
    assert exc.value.code in (0, None)
    q = pd.read_csv(run / "01_preprocess/quality.csv", keep_default_na=False)
    assert list(q["demo"]) == [f"demo_{i:02d}" for i in range(8)]
    flags = dict(zip(q["demo"], q["flags"], strict=True))
    assert flags["demo_06"] == "dtw_outlier:x" and flags["demo_07"] == "duration"
    assert all(flags[f"demo_{i:02d}"] == "" for i in range(6))
    assert q["samples"].tolist() == [80] * 8 and (q["dtw_to_nominal_per_point_x"] >= 0).all()
    assert (run / "01_preprocess/quality.md").read_text().count("| demo_") == 8
