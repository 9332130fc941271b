"""``rmp fit-metric``: the Cholesky-MLP metric of eq. (8), and with ``metric.warp.type=residual`` the warp, for
each subtask the tree learns; certified and refitted while a certificate fails (:mod:`rmpcli.learn.certified`).
Kind ``metric``; its layout: docs/artifacts.md.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from rmpcli.demos.views import learning_view
from rmpcli.learn.certified import fit_certified
from rmpcli.learn.stored import load_potential
from rmpcli.learn.warp import fit_warp
from rmpcli.stages.common import demo_goal, learned_subtasks, log, split
from rmpcli.stages.runner import Output
from rmpcli.stages.settings import metric_fit


def compute(cfg: Any, inputs: dict[str, Any]) -> Output:
    demos, pot_art = inputs["preprocess"], inputs["fit_potential"]
    mc = cfg.metric
    torch.set_num_threads(int(cfg.fit_metric.threads))
    data: dict = {"subtasks": {}}
    arch: dict = {}
    fits: dict = {}
    certs: dict = {}
    warps: dict = {}
    mf = metric_fit(cfg)
    fitted = learned_subtasks(cfg, demos)  # those the tree's learned leaves use (every subtask on point tasks)
    for s in fitted:
        view = learning_view(demos, s).demos  # the demos this subtask learns from (its grasp group's)
        sub = view.data["subtasks"][s]
        x = sub["x"]
        if mc.warp.type == "residual":
            warps[s], data["subtasks"][s] = _warp(s, sub, mc.warp, str(demos.attrs["units"]))
            certs[s] = {"warp_lipschitz": {k: warps[s]["certificate"][k] for k in ("value", "limit", "passed")}}
        if mc.type == "identity":
            arch[s] = {"type": "identity", "dim": int(x.shape[1])}
            fits[s] = {"train_time_s": 0.0, "n_points": len(x)}
            certs[s] = {**certs.get(s, {}), "min_eigenvalue": {"value": 1.0, "limit": 0.0, "passed": True}}
            data["subtasks"][s] = {**data["subtasks"].get(s, {}), "loss_history": np.zeros(0)}
            continue
        arch[s], fits[s], certs[s], arrays, histories = fit_certified(mf, view, s, load_potential(pot_art, s),
                                                                      certs.get(s, {}))
        data["subtasks"][s] = {**data["subtasks"].get(s, {}), **arrays, **histories}
    attrs = {"task": demos.attrs["task"], "subtasks": fitted, "architecture": arch, "fit": fits,
             "certificate": certs, **({"warp": warps} if warps else {})}
    return Output(attrs, data)


def _warp(s: str, sub: dict, wc: Any, units: str) -> tuple[dict, dict]:
    """The residual warp of subtask ``s`` (rmpcli.learn.warp): its record and its arrays."""
    paths = split(np.asarray(sub["x"]), np.asarray(sub["offsets"]))
    shift = np.asarray(sub["shift"])
    w = fit_warp(paths, shift - demo_goal(sub), length=float(wc.length), ramp=float(wc.ramp),
                 slope=float(wc.slope), centres_per_demo=int(wc.centres_per_demo))
    i, c = w.info, w.info["certificate"]
    log.info("fit-metric[%s]: residual warp, %d centres, l=%.3g %s: fit residual mean %.3g / start max %.3g %s "
             "(demo end offsets up to %.3g); max |grad delta| %.3f on %d grid points (limit %g)%s", s, i["n_centres"],
             w.length, units, i["residual_mean"], i["start_residual_max"], units, i["offset_max"], c["value"],
             c["n_points"], c["limit"], "" if c["passed"] else " FAILED")
    return i, {"warp": {"centers": w.centers, "weights": w.weights, "length": np.float64(w.length)}}

