"""The learned leaves fine-tuned together through the tree (``build_tree.fit``), certified, kept or refused."""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rmpcli.errors import FitError
from rmpcli.io.ragged import split
from rmpcli.learn.settings import Arrival, Certification, TreeRun

log = logging.getLogger("rmpcli")
#: with build_tree.fit.warp: the fractions of the trained warps' change tried, largest first, until every warp passes
#: its invertibility certificate (the per-leaf warp, fraction 0, passed it)
WARP_BACKOFF = (1.0, 0.8, 0.6, 0.4, 0.2)
_NO_HISTORY = {"loss_history": np.zeros(0), "path_error_history": np.zeros(0)}


@dataclass(frozen=True)
class TreeTune:
    """What the fine-tune and its acceptance read."""

    fit: Any  # rmpcli.learn.tree_fit.TreeFitSettings: the training
    threads: int  # torch threads while training
    run: TreeRun  # the acceptance rollouts from the demo starts
    arrival: Arrival  # when they arrive (evaluate.success_tolerance) and DTW's resampling
    cert: Certification  # each fine-tuned leaf's certificates, as fit-metric makes them


def _demo_paths(demos: Any, parts: dict, subs: dict) -> list:
    """One :class:`~rmpcli.learn.tree_fit.DemoPaths` per demonstration every learned leaf learns from."""
    from rmpcli.learn.tree_fit import DemoPaths

    J = demos.data["joints"]
    qs = split(J["q"], J["offsets"])
    poses = np.asarray(demos.data["T_base_object"])
    names = list(parts)
    used = np.all([np.asarray(demos.data["subtasks"][s]["used"]) for s in subs.values()], axis=0)
    out = []
    for k in np.flatnonzero(used):
        paths = []
        for n in names:
            sd = demos.data["subtasks"][subs[n]]
            paths.append(split(sd["x"], sd["offsets"])[k] + sd["shift"][k] - np.asarray(parts[n].goal_shift))
        sd = demos.data["subtasks"][subs[names[0]]]
        out.append(DemoPaths(qs[k], split(sd["t"], sd["offsets"])[k], poses[k], np.stack(paths)))
    return out


def tree_check(run: TreeRun, arrival: Arrival, policy: Any, demos: Any, q0: np.ndarray, poses: np.ndarray,
               subtasks: list[str]) -> dict:
    """The tree from every demo start (kinematic, simulate's integrator and rates, no scene): {arrived,
    n_arrived, n, max_final_error (m), final_error (per rollout, the farthest learned point from its goal at the
    stop, m), dtw_per_point (m, mean over rollouts and points, to the nearest demo), stop_reasons}."""
    from rmpcli.engine.robot_rollout import RolloutSettings, rollout_robot
    from rmpcli.eval.curves import compare_paths

    gs = {s: np.asarray(demos.data["subtasks"][s]["goal"]) for s in subtasks}
    st = RolloutSettings(dt=run.dt, learned_every=run.learned_every, hand_every=run.hand_every, check_every=10,
                         record_every=run.record_every, point_leaves={s: policy.model.point_names.index(s)
                                                                      for s in subtasks},
                         goal_shift=gs, stop_points=subtasks, stop_tolerance=run.stop_tolerance,
                         stop_speed=run.stop_speed)
    ro = rollout_robot(policy, q0, poses, float(run.horizon_factor) * np.asarray(demos.data["duration"]), st)
    tol, n = arrival.tolerance, arrival.n_resample
    finals, dtws = np.zeros((len(q0), len(subtasks))), []
    for j, s in enumerate(subtasks):
        sd = demos.data["subtasks"][s]
        ref = [p + sd["shift"][i] - gs[s] for i, p in enumerate(split(sd["raw_x"], sd["raw_offsets"]))]
        for r in range(len(q0)):
            x = ro.points[r, :, j]
            x = x[np.isfinite(x).all(1)]
            finals[r, j] = np.linalg.norm(x[-1])
            dtws.append(min(compare_paths(x, d, n=n)["dtw"] for d in ref) / n)
    ok = (finals.max(1) < tol) & np.isin(ro.stop_reason, ("settled", "timeout"))
    return {"arrived": bool(ok.all()), "n_arrived": int(ok.sum()), "n": len(q0),
            "max_final_error": float(finals.max()), "final_error": finals.max(1).tolist(),
            "dtw_per_point": float(np.mean(dtws)),
            "stop_reasons": list(ro.stop_reason)}


def _certify(cert: Certification, demos: Any, p: Any, subtask: str, paths: np.ndarray) -> dict:
    """The fit-metric certificates of one fine-tuned leaf (``p`` its LearnedParts, its potential unchanged; with a
    warp, the warp's invertibility on ``paths`` (N, 3), the demos in the leaf's coordinates)."""
    from rmpcli.engine.metric import MetricPack
    from rmpcli.engine.point import LearnedLeaf
    from rmpcli.learn.certificate import energy_rate_check, flow_gain_check
    from rmpcli.learn.metric import certification_points, min_eigenvalue
    from rmpcli.learn.potential import Potential

    pot = Potential(p.centers, p.biases, p.sigma, p.eta, p.tilt)
    metric = MetricPack.from_arrays(p.metric_arch, p.metric_arrays)
    x = np.asarray(demos.data["subtasks"][subtask]["x"])
    lam = min_eigenvalue(metric, certification_points(x, cert.seed))
    starts = certification_points(x, cert.seed + 1, n=cert.starts)[: cert.starts]
    energy = energy_rate_check(LearnedLeaf(pot, metric, gain=p.gain, damping=p.damping), starts,
                               dt=cert.dt, n_steps=cert.steps)
    out = {"min_eigenvalue": {"value": lam, "limit": 0.0, "passed": bool(lam > 0)}, "energy_rate": energy,
           "flow_gain": {**flow_gain_check(pot, metric, x, cert.min_flow_gain), "advisory": True}}
    if p.warp is not None:
        from rmpcli.learn.warp import certify

        out["warp_lipschitz"] = certify(np.asarray(p.warp["centers"]), np.asarray(p.warp["weights"]),
                                        float(p.warp["length"]), paths)
    return out


def fine_tune_policy(tt: TreeTune, demos: Any, parts: dict, subs: dict, build: Any, q0: np.ndarray, poses: np.ndarray
                     ) -> tuple[dict, dict, dict]:
    """(the learned parts to build, the ``fine_tune`` record, its histories) for ``build_tree.fit``.

    ``parts`` {leaf: LearnedParts}, ``subs`` {leaf: its subtask}; ``build(parts)`` compiles a policy; ``q0``
    (K, 7) rad the demo starts, ``poses`` (K, 4, 4) their T_base_object.

    Trains the compiled tree's metric networks on the joint-space demonstrations (:mod:`rmpcli.learn.tree_fit`),
    then checks the result as fit-metric checks a leaf: each fine-tuned metric positive definite over the
    certification box and its leaf's energy non-increasing along rollouts (:mod:`rmpcli.learn.certificate`),
    and the whole tree, rolled out from every demo start with the simulator's integrator and rates, arriving
    (every learned control point within ``evaluate.success_tolerance``, no joint-limit, velocity or divergence
    stop) and following the demos no worse than before (DTW per point to the nearest demo). A fine-tune that
    fails any of these is not kept: the per-leaf fits stay, and the log says why. Record: ``fine_tune`` attrs
    of ``policy.h5`` (``docs/artifacts.md``)."""
    import torch

    from rmpcli.learn.tree_fit import fine_tune
    from rmpcli.learn.tree_torch import TorchTree
    from rmpcli.progress import progress_bar

    settings = tt.fit
    names = [n for n, p in parts.items() if p.metric_arrays is not None]
    if not names:
        return parts, {"kept": False, "why": "no learned leaf has a metric network"}, _NO_HISTORY
    subtasks = [subs[n] for n in parts]
    policy = build(parts)
    torch.set_num_threads(tt.threads)
    before = tree_check(tt.run, tt.arrival, policy, demos, q0, poses, subtasks)
    tree = TorchTree(policy.program)
    dp = _demo_paths(demos, parts, subs)
    try:
        with progress_bar("build-tree [fine-tune through the tree]", settings.updates) as advance:
            fit = fine_tune(tree, dp, settings, progress=lambda i, loss: advance(1))
    except FitError as exc:  # diverged: the per-leaf fits stay
        log.warning("build-tree: the fine-tune is not kept (%s): the per-leaf fits are used", exc)
        return parts, {"kept": False, "why": str(exc), "before": before}, _NO_HISTORY
    gi = {n: i for i, n in enumerate(parts)}
    for scale in WARP_BACKOFF if fit.warps else (1.0,):  # the warps' change scaled back until each is invertible
        tuned = {n: replace(parts[n], metric_arrays=_stored(fit.metrics[n]) if n in fit.metrics
                            else parts[n].metric_arrays, warp=parts[n].warp if n not in fit.warps else {
                                **parts[n].warp, "weights": parts[n].warp["weights"] + scale * (
                                    fit.warps[n] - parts[n].warp["weights"])}) for n in parts}
        certs = {n: _certify(tt.cert, demos, tuned[n], subs[n], np.concatenate([d.paths[gi[n]] for d in dp]))
                 for n in names}
        if all(c["warp_lipschitz"]["passed"] for c in certs.values() if "warp_lipschitz" in c):
            break
    after = tree_check(tt.run, tt.arrival, build(tuned), demos, q0, poses, subtasks)
    why = [f"{n}: {k} failed ({c['value']:.3g}, limit {c['limit']:g})" for n, cs in certs.items()
           for k, c in cs.items() if not c["passed"] and not c.get("advisory")]
    if not after["arrived"]:
        why.append(f"{after['n'] - after['n_arrived']} of {after['n']} rollouts from the demo starts do not arrive "
                   f"(largest final error {after['max_final_error'] * 1e3:.1f} mm)")
    if fit.best_update == 0:
        why.append("no update lowered the training loss: its best weights are the per-leaf fits'")
    if after["dtw_per_point"] > before["dtw_per_point"]:
        why.append(f"the paths from the demo starts end farther from the demos (DTW per point "
                   f"{before['dtw_per_point'] * 1e3:.1f} -> {after['dtw_per_point'] * 1e3:.1f} mm)")
    kept = not why
    log.info("build-tree: fine-tune through the tree, %d updates on %d rollouts of %d steps in %.0f s (%.2f s per "
             "update): path error %.2f -> %.2f mm; from the demo starts DTW per point %.1f -> %.1f mm, %d/%d -> %d/%d "
             "arrive", settings.updates, fit.n_rollouts, fit.n_steps, fit.train_time_s, fit.time_per_update_s,
             fit.path_error_history[0] * 1e3 if settings.updates else float("nan"),
             fit.path_error_history[-1] * 1e3 if settings.updates else float("nan"), before["dtw_per_point"] * 1e3,
             after["dtw_per_point"] * 1e3, before["n_arrived"], before["n"], after["n_arrived"], after["n"])
    if not kept:
        log.warning("build-tree: the fine-tune is not kept (%s): the per-leaf fits are used", "; ".join(why))
    record = {"kept": kept, "why": "; ".join(why), "settings": {k: getattr(settings, k) for k in
                                                                 settings.__dataclass_fields__},
              "train_time_s": fit.train_time_s, "time_per_update_s": fit.time_per_update_s,
              "n_rollouts": fit.n_rollouts, "n_steps": fit.n_steps, "best_update": fit.best_update,
              "warp_scale": scale if fit.warps else None,
              "before": before, "after": after, "certificates": certs}
    hist = {"loss_history": fit.loss_history, "path_error_history": fit.path_error_history}
    return (tuned if kept else parts), record, hist


def fine_tune_into(tt: TreeTune, demos: Any, learned: dict, meta: dict, data: dict, build: Any, q0: np.ndarray,
                   poses: np.ndarray) -> tuple[dict, dict]:
    """:func:`fine_tune_policy` for build-tree: the parts to compile and the root attrs to add; the kept metrics
    and the histories go into ``data`` (policy.h5's ``learned/<leaf>/metric``, ``fine_tune/``)."""
    learned, record, hist = fine_tune_policy(tt, demos, learned, {n: m["subtask"] for n, m in meta.items()}, build,
                                             q0, poses)
    data["fine_tune"] = hist
    for n, parts in learned.items():
        if parts.metric_arrays is not None:
            data["learned"][n]["metric"] = parts.metric_arrays
        if parts.warp is not None:
            data["learned"][n]["warp"] = parts.warp
    return learned, {"fine_tune": record}


def _stored(arrays: dict) -> dict:
    """A fine-tuned metric in the stored dtypes (float32 weights, as fit-metric writes them)."""
    return {"layers": {k: {"weight": np.asarray(v["weight"], np.float32), "bias": np.asarray(v["bias"], np.float32)}
                       for k, v in arrays["layers"].items()},
            "shift": np.asarray(arrays["shift"], np.float32), "scale": np.asarray(arrays["scale"])}
