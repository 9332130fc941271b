"""``rmp deploy``: the run's policy on a Franka (FR3) through libfranka — checks, the move to the
start, the 1 kHz torque loop inside the safety envelope (:mod:`rmpcli.deploy`, ``docs/deploy.md``).

Writes ``<run_dir>/08_deploy/rollouts.h5`` (the rollouts layout, ``mode: deploy``) whenever the
torque loop ran, also when it stopped on a fault, a tripped check or Ctrl-C; then a stop that is
not an arrival is a :class:`DeployStopped` error (one line, exit 2)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rmpcli.errors import RmpError
from rmpcli.io import ensure_outputs_free, write_artifact
from rmpcli.stages.common import new_artifact, read_input, stage_path
from rmpcli.stages.table import DEPLOY


class DeployStopped(RmpError):
    """The robot stopped before the policy arrived; the recording was kept."""


def run(cfg: Any, force: bool = False) -> Path:
    from rmpcli.deploy.run import deploy

    out = DEPLOY.path(cfg)
    ensure_outputs_free([out], force)
    tsrc = stage_path(cfg, "build_tree")
    art = read_input(cfg, "build_tree")  # the policy was built for this run's robot (robot=fr3)
    data, attrs, failed = deploy(cfg, art, tsrc)
    write_artifact(out, new_artifact("rollouts", cfg, [tsrc], attrs, data), force=True)
    if failed is not None:
        raise DeployStopped(f"{failed}; the robot stopped (motion finished), recording kept: {out}")
    return out
