"""One subtask's metric training as ``rmp fit-metric`` runs it: the direction fit of eq. (8) and, with
``metric.loss=path``, the path fine-tune, with one progress bar and the fit's record."""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from rmpcli.errors import FitError
from rmpcli.inputs import plain
from rmpcli.learn.metric import CholeskyMetric, Training, alignment_mask, direction_objective, fit_metric
from rmpcli.learn.path import PathSettings, fine_tune
from rmpcli.progress import progress_bar

log = logging.getLogger("rmpcli")


def train_subtask(s: str, x: np.ndarray, u: np.ndarray, offsets: np.ndarray, pot: Any, mc: Any, seed: int,
                  units: str) -> tuple[CholeskyMetric, dict, dict]:
    """The trained model, the fit's record (the artifact's ``fit`` attrs of ``s``) and the histories
    (``loss_history``, and ``path_loss_history``, ``path_error_history`` for the path loss); ``mc``
    the ``metric`` config section, ``pot`` the fitted potential. ``x``, ``u`` (N, m) every demo's points
    (subtask units) and unit directions, ``offsets`` (K + 1,) the demos' ragged offsets.

    The training points are those kept by ``metric.max_angle_deg``; the direction fit is
    :func:`rmpcli.learn.metric.fit_metric`, the path fine-tune :func:`rmpcli.learn.path.fine_tune`. The stage
    writes the artifact."""
    grad = pot.grad(x)
    keep = alignment_mask(grad, np.asarray(u), float(mc.max_angle_deg))
    if not keep.any():
        raise FitError(f"fit-metric[{s}]: metric.max_angle_deg={mc.max_angle_deg:g} leaves none of the "
                       f"{len(keep)} training points; use a larger angle (90 drops only the unfittable ones)")
    if not keep.all():
        log.info("fit-metric[%s]: %d of %d points are %g° or more from -∇Φ; left out of the loss",
                 s, int((~keep).sum()), len(keep), mc.max_angle_deg)
    path = mc.loss == "path"
    with progress_bar(f"fit-metric [{s}]", mc.n_updates + (mc.path.updates if path else 0)) as advance:
        fit = fit_metric(x[keep], u[keep], grad[keep],
                         Training(hidden=tuple(mc.hidden), eps=mc.eps, lr=mc.lr, weight_decay=mc.weight_decay,
                                  n_updates=mc.n_updates, criterion=mc.criterion, seed=seed),
                         progress=lambda i, _loss: advance(i + 1))
        if not np.isfinite(fit.final_loss):
            raise FitError(f"fit-metric[{s}]: training diverged (loss {fit.final_loss}); lower metric.lr")
        log.info("fit-metric[%s]: direction loss (metric.criterion=%s, dimensionless) %.4f -> %.4f in %.2f s", s,
                 mc.criterion, fit.loss_history[0] if mc.n_updates else 0.0, fit.final_loss, fit.train_time_s)
        record = {"train_time_s": fit.train_time_s, "final_loss": fit.final_loss,
                  "initial_loss": float(fit.loss_history[0]) if len(fit.loss_history) else None,
                  "n_points": fit.n_points, "n_updates": mc.n_updates, "lr": mc.lr,
                  "weight_decay": mc.weight_decay, "loss": mc.loss, "criterion": mc.criterion,
                  "max_angle_deg": float(mc.max_angle_deg), "n_left_out": int((~keep).sum())}
        histories = {"loss_history": fit.loss_history}
        if not path:
            return fit.model, record, histories
        pf = fine_tune(fit.model, x, np.asarray(offsets),
                       direction_objective(fit.model, x[keep], u[keep], grad[keep], mc.criterion), pot,
                       PathSettings(**plain(mc.path)), mc.weight_decay,
                       progress=lambda i, _loss: advance(mc.n_updates + i + 1))
    done = mc.path.updates > 0
    record["path"] = {**plain(mc.path), "train_time_s": pf.train_time_s, "n_windows": pf.n_windows,
                      "n_steps": pf.n_steps,
                      "initial_path_error": float(pf.path_error_history[0]) if done else None,
                      "final_path_error": float(pf.path_error_history[-1]) if done else None}
    histories.update(path_loss_history=pf.loss_history, path_error_history=pf.path_error_history)
    if done:
        log.info("fit-metric[%s]: path fine-tune, %d windows x %d steps: path error %.3g -> %.3g %s in %.2f s",
                 s, pf.n_windows, pf.n_steps, pf.path_error_history[0], pf.path_error_history[-1], units,
                 pf.train_time_s)
    return fit.model, record, histories

