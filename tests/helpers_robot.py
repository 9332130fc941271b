"""The deploy tests' simulator: rmpcli's own launcher of franky-sim (rmpcli/deploy/simulator.py), and
the skip where the robot extra is not installed."""

from __future__ import annotations

import shutil

import pytest

from rmpcli.deploy.simulator import franky_sim  # noqa: F401  (the tests' simulator)


def need_robot_extra() -> None:
    pytest.importorskip("pylibfranka", reason="the robot extra (pip install -e '.[robot]')")
    if shutil.which("franky-sim") is None:
        pytest.skip("franky-sim is not installed (the robot extra)")
