"""``rmp fit-potential``: the bias QP of eq. (7) on each subtask's nominal demonstration, widening σ while
sampled starts stall; kind ``potential`` (docs/artifacts.md).
"""

from __future__ import annotations

from typing import Any

from rmpcli.demos.views import learning_view
from rmpcli.learn.potential import QP
from rmpcli.learn.potential_fit import PotentialFit, fit_subtask
from rmpcli.stages.common import subtasks
from rmpcli.stages.runner import Output


def compute(cfg: Any, inputs: dict[str, Any]) -> Output:
    demos, nominal = inputs["preprocess"], inputs["select_nominal"]
    pc, fc = cfg.potential, cfg.fit_potential
    qp = QP(sigma=0.0, eta=0.0, ridge=pc.ridge, solver=fc.solver.upper(), goal_constraint=fc.goal_constraint,
            goal_weight=fc.goal_weight, min_slope=pc.min_slope, max_slope=pc.max_slope)
    pf = PotentialFit(sigma=pc.sigma, sigma_per_length=pc.sigma_per_length, eta=pc.eta, qp=qp,
                      escalation=tuple(fc.sigma_escalation), goal_tolerance_sigmas=fc.goal_tolerance_sigmas)
    data: dict = {"subtasks": {}}
    fits: dict = {}
    certs: dict = {}
    for s in subtasks(demos):
        view = learning_view(demos, s)  # the demos this subtask learns from (its grasp group's)
        idx = view.local(int(nominal.attrs["nominal"][s]))
        fits[s], certs[s], data["subtasks"][s] = fit_subtask(s, view.demos.data["subtasks"][s], idx, pf,
                                                             demos.attrs["units"])
    attrs = {"task": demos.attrs["task"], "subtasks": subtasks(demos), "units": demos.attrs["units"],
             "fit": fits, "certificate": certs}
    return Output(attrs, data)
