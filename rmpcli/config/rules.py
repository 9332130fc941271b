"""The value and range rules of a composed config (:func:`validate`), run when it is composed.

Fields and types are :mod:`rmpcli.config.schema`'s; each rule names the key, the value and what would be valid.
"""

from __future__ import annotations

from typing import Any

from rmpcli.errors import ConfigError
from rmpcli.inputs import has_display
from rmpcli.robots.panda import is_arm

SOLVERS = ("CLARABEL", "OSQP", "SCS", "ECOS", "PIQP", "PROXQP")


def _need(cond: bool, key: str, value: Any, valid: str) -> None:
    if not cond:
        raise ConfigError(f"{key}={value!r} is not valid; {valid}")


def _auto_or_number(value: Any, *, zero_ok: bool) -> bool:
    """``value`` is ``"auto"`` or a real number (not a bool) > 0, or >= 0 with ``zero_ok``."""
    if value == "auto":
        return True
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return False
    return value >= 0 if zero_ok else value > 0


def validate(cfg: Any) -> None:
    """Value and range checks on a schema-typed config (raises ConfigError, one line).

    The groups run in this order, each rule in its written order: the first rule that fails is the one reported."""
    _task_rules(cfg.task)
    _preprocess_rules(cfg)
    _potential_rules(cfg)
    _metric_rules(cfg)
    _fit_rules(cfg)
    _simulate_rules(cfg)
    _evaluate_rules(cfg)


def _task_rules(t: Any) -> None:
    """``task``: where the demonstrations come from and their units."""
    _need(t.source in ("lasa", "point", "franka"), "task.source", t.source, "use lasa, point or franka")
    from rmpcli.demos.formats import FORMATS

    _need(t.format in FORMATS, "task.format", t.format, f"use {', '.join(FORMATS)}")
    _need(t.format in ("auto", "csv") or t.source == "franka", "task.format", t.format,
          "bags, robomimic and LeRobot files hold joint recordings: they need task.source=franka")
    _need(t.units in ("m", "mm"), "task.units", t.units, "use m or mm (the length unit of the demonstrations)")
    _need(t.source != "franka" or t.units == "m", "task.units", t.units,
          "robot tasks (task.source=franka) are in m: joint recordings give hand positions in m")
    _need(t.split_gap > 0, "task.split_gap", t.split_gap, "must be > 0 (s)")
    _need(t.rate_hz is None or t.rate_hz > 0, "task.rate_hz", t.rate_hz, "null or > 0 (Hz)")


def _preprocess_rules(cfg: Any) -> None:
    """``preprocess``, ``task.grasp`` and ``select_nominal``: cleaning the demos and choosing among them."""
    t, p = cfg.task, cfg.preprocess
    _need(p.smooth_window >= 1, "preprocess.smooth_window", p.smooth_window, "must be >= 1")
    _need(p.smooth_window == 1 or p.smooth_window % 2 == 1, "preprocess.smooth_window", p.smooth_window,
          "must be odd (or 1 for no smoothing)")
    _need(p.smooth_window == 1 or 0 <= p.smooth_order < p.smooth_window, "preprocess.smooth_order",
          p.smooth_order, f"must be >= 0 and < smooth_window={p.smooth_window}")
    _need(p.n_points >= 3, "preprocess.n_points", p.n_points, "must be >= 3")
    _need(_auto_or_number(p.static_threshold, zero_ok=True), "preprocess.static_threshold", p.static_threshold,
          "give a number >= 0 (task units) or auto")
    _need(p.goal_shift in ("per_demo", "mean"), "preprocess.goal_shift", p.goal_shift, "use per_demo or mean")
    _need(p.min_demos >= 1, "preprocess.min_demos", p.min_demos, "must be >= 1")
    _need(p.grasp_tolerance > 0, "preprocess.grasp_tolerance", p.grasp_tolerance, "must be > 0 (m)")
    _need(t.grasp == "auto" or (type(t.grasp) is int and t.grasp >= 0), "task.grasp", t.grasp, "use auto or K >= 0")
    nom = cfg.select_nominal.nominal
    _need(nom in ("auto", "per_subtask") or (isinstance(nom, int) and not isinstance(nom, bool) and nom >= 0),
          "select_nominal.nominal", nom, "use auto, per_subtask or a demo index >= 0")


def _potential_rules(cfg: Any) -> None:
    """``potential`` and ``fit_potential``: the learned potential and its solver."""
    pot = cfg.potential
    _need(_auto_or_number(pot.sigma, zero_ok=False), "potential.sigma", pot.sigma,
          "give a number > 0 (task length unit) or auto")
    _need(pot.sigma_per_length > 0, "potential.sigma_per_length", pot.sigma_per_length, "must be > 0 (dimensionless)")
    _need(_auto_or_number(pot.eta, zero_ok=False), "potential.eta", pot.eta,
          "give a number > 0 (1/length unit) or auto (1/sigma)")
    _need(pot.ridge >= 0, "potential.ridge", pot.ridge, "must be >= 0")
    _need(pot.max_slope > pot.min_slope, "potential.max_slope", pot.max_slope,
          f"must be > potential.min_slope={pot.min_slope} (use .inf for no bound)")
    _need(0 <= pot.min_slope < 1, "potential.min_slope", pot.min_slope, "must be in [0, 1) (dimensionless)")
    fp = cfg.fit_potential
    _need(fp.solver.upper() in SOLVERS, "fit_potential.solver", fp.solver, f"use one of {', '.join(SOLVERS)}")
    _need(fp.goal_constraint in ("penalty", "exact"), "fit_potential.goal_constraint", fp.goal_constraint,
          "use penalty or exact")
    _need(fp.goal_weight > 0, "fit_potential.goal_weight", fp.goal_weight, "must be > 0")
    _need(len(fp.sigma_escalation) >= 1 and all(f > 0 for f in fp.sigma_escalation), "fit_potential.sigma_escalation",
          list(fp.sigma_escalation), "a non-empty list of positive factors of potential.sigma")
    _need(fp.goal_tolerance_sigmas > 0, "fit_potential.goal_tolerance_sigmas", fp.goal_tolerance_sigmas, "must be > 0")


def _metric_rules(cfg: Any) -> None:
    """``metric``, ``metric.warp`` and ``metric.path``: the learned metric and its losses."""
    m = cfg.metric
    _need(m.type in ("cholesky_mlp", "identity"), "metric.type", m.type, "use cholesky_mlp or identity")
    _need(len(m.hidden) >= 1 and all(h > 0 for h in m.hidden), "metric.hidden", list(m.hidden),
          "a non-empty list of positive layer widths")
    _need(m.eps > 0, "metric.eps", m.eps, "must be > 0 (keeps M positive definite)")
    _need(m.lr > 0, "metric.lr", m.lr, "must be > 0")
    _need(m.weight_decay >= 0, "metric.weight_decay", m.weight_decay, "must be >= 0")
    _need(m.n_updates >= 0, "metric.n_updates", m.n_updates, "must be >= 0")
    _need(m.loss in ("direction", "path"), "metric.loss", m.loss,
          "use direction or path" + (f" (the direction penalty is now metric.criterion={m.loss})"
                                     if m.loss in ("l2", "smooth_l1") else ""))
    _need(m.criterion in ("l2", "smooth_l1"), "metric.criterion", m.criterion, "use l2 or smooth_l1")
    mw = m.warp
    _need(mw.type in ("none", "residual"), "metric.warp.type", mw.type, "use none or residual")
    _need(mw.length > 0, "metric.warp.length", mw.length, "must be > 0 (a fraction of the mean demo length)")
    _need(mw.ramp > 0, "metric.warp.ramp", mw.ramp, "must be > 0")
    _need(0 < mw.slope < 1, "metric.warp.slope", mw.slope, "must be in (0, 1) (an invertible warp needs < 1)")
    _need(mw.centres_per_demo >= 1, "metric.warp.centres_per_demo", mw.centres_per_demo, "must be >= 1")
    _need(mw.type == "none" or cfg.robot.name != "point", "metric.warp.type", mw.type,
          "needs a robot task (robot=panda): the warp maps the recorded frame onto the per-demo training frame for the "
          "robot's one goal, and point rollouts (robot=point) already run in the training frame")
    mp = m.path
    _need(mp.updates >= 0, "metric.path.updates", mp.updates, "must be >= 0")
    _need(mp.lr > 0, "metric.path.lr", mp.lr, "must be > 0")
    _need(0 < mp.step <= mp.window, "metric.path.step", mp.step,
          f"must be > 0 and at most metric.path.window={mp.window:g} (fractions of the demo length)")
    _need(mp.window <= 2, "metric.path.window", mp.window, "must be in (0, 2] (a fraction of the demo length)")
    _need(mp.starts_per_demo >= 1, "metric.path.starts_per_demo", mp.starts_per_demo, "must be >= 1")
    _need(mp.direction_weight >= 0, "metric.path.direction_weight", mp.direction_weight, "must be >= 0")


def _fit_rules(cfg: Any) -> None:
    """``build_tree.fit``, ``metric.max_angle_deg``, ``threads`` and ``fit_metric``: the fits' settings."""
    m = cfg.metric
    tf = cfg.build_tree.fit
    _need(tf.updates >= 1, "build_tree.fit.updates", tf.updates, "must be >= 1 (build_tree.fit.enabled=false: none)")
    _need(tf.lr > 0, "build_tree.fit.lr", tf.lr, "must be > 0")
    _need(0 < tf.dt <= 0.1, "build_tree.fit.dt", tf.dt, "must be in (0, 0.1] s (an explicit step; "
          "the learned leaves damp over 1/10 s by default)")
    _need(tf.horizon > 0, "build_tree.fit.horizon", tf.horizon, "must be > 0 (a fraction of the longest demo)")
    _need(0 <= tf.end_blend <= 1, "build_tree.fit.end_blend", tf.end_blend, "must be in [0, 1]")
    _need(tf.threads >= 1, "build_tree.fit.threads", tf.threads, "must be >= 1")
    _need(0 < m.max_angle_deg <= 180, "metric.max_angle_deg", m.max_angle_deg, "must be in (0, 180] degrees")
    _need(cfg.threads >= 1, "threads", cfg.threads, "must be >= 1 (threads of torch and BLAS)")
    _need(cfg.fit_metric.threads >= 1, "fit_metric.threads", cfg.fit_metric.threads, "must be >= 1")
    _need(cfg.fit_metric.cert_starts >= 1, "fit_metric.cert_starts", cfg.fit_metric.cert_starts, "must be >= 1")
    _need(cfg.fit_metric.cert_dt > 0, "fit_metric.cert_dt", cfg.fit_metric.cert_dt, "must be > 0 (s)")
    fm = cfg.fit_metric
    _need(fm.convergence_refits >= 0, "fit_metric.convergence_refits", fm.convergence_refits, "must be >= 0")
    _need(fm.min_flow_gain >= 0, "fit_metric.min_flow_gain", fm.min_flow_gain, "must be >= 0 (0 turns the check off)")
    _need(cfg.fit_metric.cert_steps >= 1, "fit_metric.cert_steps", cfg.fit_metric.cert_steps, "must be >= 1")


def _simulate_rules(cfg: Any) -> None:
    """``simulate``: the rollouts (kinematic or dynamics), their starts, stops and pushes."""
    t, s = cfg.task, cfg.simulate
    _need(s.dt > 0, "simulate.dt", s.dt, "must be > 0 (s)")
    _need(not s.gui or has_display(), "simulate.gui", s.gui,
          "a PyBullet window needs a display and DISPLAY is not set (run under xvfb-run, or leave simulate.gui=false)")
    _need(s.horizon_factor > 0, "simulate.horizon_factor", s.horizon_factor, "must be > 0")
    _need(s.damping > 0, "simulate.damping", s.damping, "must be > 0 (1/s)")
    _need(s.speed == "auto" or (isinstance(s.speed, (int, float)) and s.speed > 0), "simulate.speed",
          s.speed, "use auto or a speed > 0 (task unit/s)")
    _need(s.speed == "auto" or not is_arm(cfg.robot.name), "simulate.speed", s.speed,
          "it sets the point tasks' leaf speed; on a robot task each learned leaf has its own: "
          "+tree.leaves.<leaf>.speed=V (m/s) or auto")
    _need(s.starts in ("demos", "perturbed", "explicit"), "simulate.starts", s.starts,
          "use demos, perturbed or explicit")
    _need(s.starts == "demos" or is_arm(cfg.robot.name), "simulate.starts", s.starts,
          "only demos for robot=point (perturbed and explicit starts are joint-space, robot=panda)")
    _need(s.n_perturbed >= 1, "simulate.n_perturbed", s.n_perturbed, "must be >= 1")
    _need(s.perturbation >= 0, "simulate.perturbation", s.perturbation, "must be >= 0 (rad)")
    _need(s.stop_tolerance > 0, "simulate.stop_tolerance", s.stop_tolerance, "must be > 0 (m)")
    _need(s.stop_speed > 0, "simulate.stop_speed", s.stop_speed, "must be > 0 (rad/s)")
    _need(s.max_clearance > 0, "simulate.max_clearance", s.max_clearance, "must be > 0 (m)")
    _need(s.max_starts is None or s.max_starts >= 1, "simulate.max_starts", s.max_starts, "null or >= 1")
    _need(s.record_every >= 1, "simulate.record_every", s.record_every, "must be >= 1")
    _need(s.mode in ("kinematic", "dynamics"), "simulate.mode", s.mode, "use kinematic or dynamics")
    _need(s.mode == "kinematic" or is_arm(cfg.robot.name), "simulate.mode", s.mode,
          "dynamics needs a robot task (robot=panda)")
    _need(s.kp > 0, "simulate.kp", s.kp, "must be > 0 (1/s²)")
    _need(s.kd > 0, "simulate.kd", s.kd, "must be > 0 (1/s)")
    _need(s.delay_ticks in (0, 1), "simulate.delay_ticks", s.delay_ticks, "use 0 or 1 (control ticks)")
    _need(s.encoder_noise >= 0, "simulate.encoder_noise", s.encoder_noise, "must be >= 0 (rad)")
    _need(s.settle_time >= 0, "simulate.settle_time", s.settle_time, "must be >= 0 (s)")
    _need(s.reference in ("anchored", "integrated", "desired"), "simulate.reference", s.reference,
          "use anchored, integrated or desired")
    _need(s.mode == "kinematic" or s.dt <= 0.002, "simulate.dt", s.dt,
          "dynamics steps PyBullet's contacts at 1/dt: use dt <= 0.002 s (500 Hz or more; 0.001 = the robot's 1 kHz)")
    _need(not s.pushes or s.mode == "dynamics", "simulate.pushes", list(s.pushes),
          "pushes are forces: they need simulate.mode=dynamics (or scenario=push)")
    if s.mode == "dynamics":
        from rmpcli.sim.pushes import parse_pushes

        parse_pushes(s.pushes)  # ConfigError naming the push and field
        _need(bool(s.pybullet), "simulate.pybullet", s.pybullet, "dynamics runs in PyBullet: leave it true")
    if t.articulated and s.mode == "dynamics":
        from rmpcli.sim.articulated import parse_articulated

        parse_articulated(t.articulated, list(t.scene or {}))


def _evaluate_rules(cfg: Any) -> None:
    """``build_tree.goal``, ``evaluate``, ``robot`` and ``task.object_frame``."""
    t = cfg.task
    _need(cfg.build_tree.goal == "mean_shift", "build_tree.goal", cfg.build_tree.goal, "use mean_shift")
    e = cfg.evaluate
    _need(e.n_resample >= 2, "evaluate.n_resample", e.n_resample, "must be >= 2")
    _need(e.converge_tolerance > 0, "evaluate.converge_tolerance", e.converge_tolerance, "must be > 0")
    _need(e.success_tolerance > 0, "evaluate.success_tolerance", e.success_tolerance, "must be > 0 (m)")
    _need(e.source in ("simulate", "deploy"), "evaluate.source", e.source, "use simulate or deploy (rmp deploy's)")
    _need(cfg.robot.name == "point" or is_arm(cfg.robot.name), "robot", cfg.robot.name, "use point, panda or fr3")
    _need(t.source != "franka" or t.object_frame in ("virtual", "measured"), "task.object_frame", t.object_frame,
          "use virtual or measured for a robot task")
