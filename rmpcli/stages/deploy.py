"""``rmp deploy``: the run's policy on a Franka (FR3) through libfranka (:mod:`rmpcli.deploy`, docs/deploy.md).

The recording (``08_deploy/rollouts.h5``) is written whenever the torque loop ran, also after a fault, a
tripped check or Ctrl-C; a stop short of the goal is then a one-line :class:`DeployStopped` error.
"""

from __future__ import annotations

from typing import Any

from rmpcli.errors import RmpError
from rmpcli.stages.common import stage_path
from rmpcli.stages.runner import Output
from rmpcli.stages.table import DEPLOY


class DeployStopped(RmpError):
    """The robot stopped before the policy arrived; the recording was kept."""


def compute(cfg: Any, inputs: dict[str, Any]) -> Output:
    from rmpcli.deploy.run import deploy

    # the policy was built for this run's robot (robot=fr3): read_input checked it
    data, attrs, failed = deploy(cfg, inputs["build_tree"], stage_path(cfg, "build_tree"))
    error = None if failed is None else DeployStopped(
        f"{failed}; the robot stopped (motion finished), recording kept: {DEPLOY.path(cfg)}")
    return Output(attrs, data, error=error)
