"""``rmp fit-metric``: the Cholesky-MLP metric of eq. (8) on all demonstrations of each subtask the
tree learns (every subtask of a point task; ``tree=drawer_gripper``: the gripper alone).

Layout (kind ``metric``): ``subtasks/s/layers/NN/{weight, bias}`` float32 (Linear layers in
order), ``subtasks/s/shift`` (m,) and ``scale`` () input normalisation (subtask unit),
``subtasks/s/loss_history`` (n_updates,) the direction loss; with ``metric.loss=path`` also
``subtasks/s/path_loss_history`` and ``path_error_history`` (metric.path.updates,), the latter the
windows' mean distance to their demo (subtask unit; rmpcli/learn/path.py). attrs
``architecture`` {s: {...}} (``type`` is ``cholesky_mlp`` or ``identity``), ``fit`` {s: {train_time_s,
final_loss, ...}} (rmpcli/learn/training.py),
``certificate`` {s: {check: {value, limit, passed}}}: ``min_eigenvalue`` of M over a dense sample
of the demos' box and a 10x larger one; ``energy_rate``: the largest dE/dt of system (1) along
rollouts from sampled starts, relative to the dissipation (rmpcli/learn/certificate.py); with
``metric.warp.type=residual`` also ``warp_lipschitz``: the warp's largest ‖∇δ‖₂ on a grid over the
demos' box (rmpcli/learn/warp.py); point tasks: ``convergence`` (rmpcli/stages/certified_fit.py), refitted
with seed + 1000 k up to ``fit_metric.convergence_refits`` times. The warp: ``subtasks/s/warp/{centers,
weights}`` (K, m) subtask unit, ``length`` () the RBF length (subtask unit); attrs ``warp`` {s: its record}.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from rmpcli.demos.views import learning_view
from rmpcli.io import ensure_outputs_free, write_artifact
from rmpcli.learn.stored import load_potential
from rmpcli.learn.warp import fit_warp
from rmpcli.stages.certified_fit import fit_certified
from rmpcli.stages.common import demo_goal, learned_subtasks, log, new_artifact, read_input, split, stage_path


def run(cfg: Any, force: bool = False) -> Path:
    src = stage_path(cfg, "preprocess")
    psrc = stage_path(cfg, "fit_potential")
    out = stage_path(cfg, "fit_metric")
    ensure_outputs_free([out], force)
    demos = read_input(cfg, "preprocess")
    pot_art = read_input(cfg, "fit_potential")
    mc = cfg.metric
    torch.set_num_threads(int(cfg.fit_metric.threads))
    data: dict = {"subtasks": {}}
    arch: dict = {}
    fits: dict = {}
    certs: dict = {}
    warps: dict = {}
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
        arch[s], fits[s], certs[s], arrays, histories = fit_certified(cfg, view, s, load_potential(pot_art, s),
                                                                      certs.get(s, {}))
        data["subtasks"][s] = {**data["subtasks"].get(s, {}), **arrays, **histories}
    attrs = {"task": demos.attrs["task"], "subtasks": fitted, "architecture": arch, "fit": fits,
             "certificate": certs, **({"warp": warps} if warps else {})}
    write_artifact(out, new_artifact("metric", cfg, [src, psrc], attrs, data), force=force)
    return out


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

