"""``rmp fit-metric``: the Cholesky-MLP metric of eq. (8) on all demonstrations of each subtask.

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
demos' box (rmpcli/learn/warp.py); point tasks: ``convergence`` (rmpcli/stages/convergence.py), refitted
with seed + 1000 k up to ``fit_metric.convergence_refits`` times. The warp: ``subtasks/s/warp/{centers,
weights}`` (K, m) subtask unit, ``length`` () the RBF length (subtask unit); attrs ``warp`` {s: its record}.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from rmpcli.demos.tasks import mean_speed
from rmpcli.engine.metric import MetricPack
from rmpcli.errors import FitError
from rmpcli.io import ensure_outputs_free, write_artifact
from rmpcli.learn.metric import certification_points, metric_to_arrays, min_eigenvalue
from rmpcli.learn.stored import load_potential
from rmpcli.learn.training import train_subtask
from rmpcli.learn.warp import fit_warp
from rmpcli.stages.common import log, new_artifact, read_input, split, stage_path, subtasks
from rmpcli.stages.convergence import convergence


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
    for s in subtasks(demos):
        sub = demos.data["subtasks"][s]
        x, u = sub["x"], sub["u"]
        if mc.warp.type == "residual":
            warps[s], data["subtasks"][s] = _warp(s, sub, mc.warp, str(demos.attrs["units"]))
            certs[s] = {"warp_lipschitz": {k: warps[s]["certificate"][k] for k in ("value", "limit", "passed")}}
        if mc.type == "identity":
            arch[s] = {"type": "identity", "dim": int(x.shape[1])}
            fits[s] = {"train_time_s": 0.0, "n_points": len(x)}
            certs[s] = {**certs.get(s, {}), "min_eigenvalue": {"value": 1.0, "limit": 0.0, "passed": True}}
            data["subtasks"][s] = {**data["subtasks"].get(s, {}), "loss_history": np.zeros(0)}
            continue
        pot = load_potential(pot_art, s)
        warp_cert = certs.get(s, {})
        for attempt in range(int(cfg.fit_metric.convergence_refits) + 1):  # a leaf that crawls is refitted
            seed = int(cfg.seed) + 1000 * attempt
            model_t, fits[s], histories = train_subtask(s, x, u, np.asarray(sub["offsets"]), pot, mc, seed,
                                                        str(demos.attrs["units"]))
            arrays = metric_to_arrays(model_t)
            arch[s] = model_t.architecture()
            # certificate on the model as stored (float32 weights evaluated in float64)
            model = MetricPack.from_arrays(arch[s], arrays)
            lam = min_eigenvalue(model, certification_points(x, int(cfg.seed)))
            certs[s] = {**warp_cert, "min_eigenvalue": {"value": lam, "limit": 0.0, "passed": bool(lam > 0)},
                        "energy_rate": _energy_certificate(cfg, demos, s, pot, model, x)}
            if not lam > 0:
                raise FitError(f"fit-metric[{s}]: metric not positive definite (min eigenvalue {lam:.3g})")
            conv = convergence(cfg, demos, s, pot, model, seed, attempt)
            if conv is None:
                break
            certs[s]["convergence"] = {k: conv[k] for k in ("value", "limit", "passed")}
            fits[s]["convergence"] = {**conv, "attempt": attempt, "seed": seed}
            if conv["passed"]:
                break
        data["subtasks"][s] = {**data["subtasks"].get(s, {}), **arrays, **histories}
    attrs = {"task": demos.attrs["task"], "subtasks": subtasks(demos), "architecture": arch, "fit": fits,
             "certificate": certs, **({"warp": warps} if warps else {})}
    write_artifact(out, new_artifact("metric", cfg, [src, psrc], attrs, data), force=force)
    return out


def _warp(s: str, sub: dict, wc: Any, units: str) -> tuple[dict, dict]:
    """The residual warp of subtask ``s`` (rmpcli.learn.warp): its record and its arrays."""
    paths = split(np.asarray(sub["x"]), np.asarray(sub["offsets"]))
    shift = np.asarray(sub["shift"])
    w = fit_warp(paths, shift - shift.mean(axis=0), length=float(wc.length), ramp=float(wc.ramp),
                 slope=float(wc.slope), centres_per_demo=int(wc.centres_per_demo))
    i, c = w.info, w.info["certificate"]
    log.info("fit-metric[%s]: residual warp, %d centres, l=%.3g %s: fit residual mean %.3g / start max %.3g %s "
             "(demo end offsets up to %.3g); max |grad delta| %.3f on %d grid points (limit %g)%s", s, i["n_centres"],
             w.length, units, i["residual_mean"], i["start_residual_max"], units, i["offset_max"], c["value"],
             c["n_points"], c["limit"], "" if c["passed"] else " FAILED")
    return i, {"warp": {"centers": w.centers, "weights": w.weights, "length": np.float64(w.length)}}


def _energy_certificate(cfg: Any, demos: Any, s: str, pot: Any, model: Any, x: np.ndarray) -> dict:
    """dE/dt ≤ 0 along rollouts of the leaf (rmpcli.learn.certificate) from
    ``fit_metric.cert_starts`` starts sampled in the demos' box grown by 50 %, with the gain and
    damping the rollouts use (simulate.damping × the mean demonstrated speed)."""
    from rmpcli.engine.point import LearnedLeaf
    from rmpcli.learn.certificate import energy_rate_check

    fm = cfg.fit_metric
    speed = mean_speed(demos.data, s)
    damping = float(cfg.simulate.damping)
    leaf = LearnedLeaf(pot, model, gain=damping * speed, damping=damping)
    starts = certification_points(x, int(cfg.seed) + 1, n=int(fm.cert_starts))[: int(fm.cert_starts)]
    return energy_rate_check(leaf, starts, dt=float(fm.cert_dt), n_steps=int(fm.cert_steps))
