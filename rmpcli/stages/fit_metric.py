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
rollouts from sampled starts, relative to the dissipation (rmpcli/learn/certificate.py).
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
from rmpcli.stages.common import new_artifact, read_input, stage_path, subtasks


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
    for s in subtasks(demos):
        sub = demos.data["subtasks"][s]
        x, u = sub["x"], sub["u"]
        if mc.type == "identity":
            arch[s] = {"type": "identity", "dim": int(x.shape[1])}
            fits[s] = {"train_time_s": 0.0, "n_points": len(x)}
            certs[s] = {"min_eigenvalue": {"value": 1.0, "limit": 0.0, "passed": True}}
            data["subtasks"][s] = {"loss_history": np.zeros(0)}
            continue
        pot = load_potential(pot_art, s)
        model_t, fits[s], histories = train_subtask(s, x, u, np.asarray(sub["offsets"]), pot, mc, int(cfg.seed),
                                                    str(demos.attrs["units"]))
        arrays = metric_to_arrays(model_t)
        arch[s] = model_t.architecture()
        # certificate on the model as stored (float32 weights evaluated in float64)
        model = MetricPack.from_arrays(arch[s], arrays)
        lam = min_eigenvalue(model, certification_points(x, int(cfg.seed)))
        certs[s] = {"min_eigenvalue": {"value": lam, "limit": 0.0, "passed": bool(lam > 0)},
                    "energy_rate": _energy_certificate(cfg, demos, s, pot, model, x)}
        if not lam > 0:
            raise FitError(f"fit-metric[{s}]: metric not positive definite (min eigenvalue {lam:.3g})")
        data["subtasks"][s] = {**arrays, **histories}
    attrs = {"task": demos.attrs["task"], "subtasks": subtasks(demos), "architecture": arch, "fit": fits,
             "certificate": certs}
    write_artifact(out, new_artifact("metric", cfg, [src, psrc], attrs, data), force=force)
    return out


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
