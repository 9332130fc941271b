"""The composed config cut into the typed settings the layers below the stages take (rmpcli.learn.settings)."""

from __future__ import annotations

from typing import Any

from rmpcli.learn.settings import Arrival, Certification, CertifiedFit, LeafRun, TreeRun
from rmpcli.sim.settings import steps_per


def leaf_run(cfg: Any) -> LeafRun:
    sc = cfg.simulate
    return LeafRun(dt=sc.dt, damping=sc.damping, speed=None if sc.speed == "auto" else float(sc.speed),
                   record_every=sc.record_every, horizon_factor=sc.horizon_factor)


def certification(cfg: Any) -> Certification:
    fm = cfg.fit_metric
    return Certification(seed=int(cfg.seed), starts=int(fm.cert_starts), dt=float(fm.cert_dt),
                         steps=int(fm.cert_steps), min_flow_gain=float(fm.min_flow_gain))


def arrival(cfg: Any) -> Arrival:
    """A point task arrives within ``evaluate.converge_tolerance``, a robot task within ``success_tolerance``."""
    key = "converge_tolerance" if cfg.robot.name == "point" else "success_tolerance"
    return Arrival(tolerance=float(cfg.evaluate[key]), key=f"evaluate.{key}", n_resample=int(cfg.evaluate.n_resample))


def metric_fit(cfg: Any) -> CertifiedFit:
    return CertifiedFit(seed=int(cfg.seed), refits=int(cfg.fit_metric.convergence_refits), metric=cfg.metric,
                     run=leaf_run(cfg), cert=certification(cfg), arrival=arrival(cfg),
                     robot=cfg.robot.name != "point")


def tree_run(cfg: Any) -> TreeRun:
    sc = cfg.simulate
    return TreeRun(dt=sc.dt, learned_every=steps_per(sc.learned_rate, sc.dt, "simulate.learned_rate"),
                   hand_every=steps_per(sc.hand_rate, sc.dt, "simulate.hand_rate"), record_every=sc.record_every,
                   horizon_factor=sc.horizon_factor, stop_tolerance=sc.stop_tolerance, stop_speed=sc.stop_speed)


def tree_tune(cfg: Any) -> Any:
    """build-tree's fine-tune through the tree (:class:`rmpcli.learn.tree_tune.TreeTune`)."""
    from rmpcli.learn.tree_fit import TreeFitSettings
    from rmpcli.learn.tree_tune import TreeTune

    tf = cfg.build_tree.fit
    fit = TreeFitSettings(updates=int(tf.updates), lr=float(tf.lr), dt=float(tf.dt), horizon=float(tf.horizon),
                          end_blend=float(tf.end_blend), warp=bool(tf.warp))
    # a robot task's arrival: evaluate.success_tolerance
    return TreeTune(fit=fit, threads=int(tf.threads), run=tree_run(cfg), arrival=arrival(cfg), cert=certification(cfg))
