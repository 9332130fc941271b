"""Typed schemas of the composed config (OmegaConf structured configs).

Composition (``conf/``) gives the values; merging them into these dataclasses rejects
unknown keys and wrong types; :func:`validate` then checks values and ranges. Everything
happens before any work starts, so a typo costs nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rmpcli.errors import ConfigError
from rmpcli.inputs import has_display
from rmpcli.robots.panda import is_arm


@dataclass
class TaskCfg:
    name: str = "lasa_Sshape"  # names the run folder outputs/<name>
    source: str = "lasa"  # lasa | point | franka
    shape: str | None = None  # task=lasa: the LASA shape (rmp shapes lists them)
    demos: str | None = None  # demonstrations: a CSV folder, a ROS 2 bag (folder), robomimic .hdf5, LeRobot folder
    format: str = "auto"  # franka: auto | csv | rosbag | robomimic | lerobot (rmpcli/demos/formats.py)
    topic: str = "/joint_states"  # rosbag: the sensor_msgs/JointState topic
    split_gap: float = 1.0  # s, rosbag: one bag is cut into demonstrations at stamp gaps longer than this
    rate_hz: float | None = None  # Hz, robomimic: the sampling rate when the file does not say
    state_joints: list[int] | None = None  # lerobot: the 7 entries of observation.state that are the joints
    units: str = "m"  # length unit of the demonstrations: m or mm
    object_frame: str = "none"  # robot tasks: virtual | measured (none: point tasks, no object frame)
    frame_point: str = "gripper"  # control point whose mean end point places a virtual frame
    control_points: list[str] | None = None  # subtasks of a robot task (null = all of the robot's)
    grasp: Any = "auto"  # robot tasks: the grasp group whose hand pose sets the goals: auto (the largest) or its number
    # PyBullet scene objects (rmpcli/sim/scene.py); task.scene=null (or ~task.scene) clears a task's scene
    scene: dict[str, Any] | None = field(default_factory=dict)  # name -> object
    articulated: dict[str, Any] | None = field(default_factory=dict)  # jointed bodies, dynamics (sim/articulated.py)


@dataclass
class PotentialCfg:
    sigma: Any = 0.02  # task units: width of each Gaussian basis; auto: sigma_per_length x the mean demo path length
    sigma_per_length: float = 0.0147  # dimensionless, for sigma=auto: the drawer's 1 cm / its 0.68 m mean path
    eta: Any = 100.0  # 1/task unit: sharpness of the soft-min over the bases (1/eta is a length); auto: 1/sigma
    ridge: float = 1e-6  # ridge on the QP weights (dimensionless)
    min_slope: float = 0.0  # dimensionless: least bias drop per path length / nominal length
    max_slope: float = float("inf")  # dimensionless: largest bias drop per path length / nominal length


@dataclass
class MetricPathCfg:
    updates: int = 100  # Adam updates of the fine-tune
    lr: float = 1e-3  # its Adam learning rate (dimensionless, on the network weights)
    window: float = 0.25  # arc length of each window / the mean demo length
    step: float = 0.015  # Euler step of the windows' rollouts / the mean demo length
    starts_per_demo: int = 12  # windows per demonstration, evenly spaced along it
    direction_weight: float = 0.01  # weight of the direction loss against the path error / the mean demo length


@dataclass
class MetricWarpCfg:
    type: str = "none"  # none | residual: an invertible map y + delta(y) under potential and metric (learn/warp.py)
    length: float = 0.08  # RBF length of delta / the demos' mean path length
    ramp: float = 4.0  # the demo's end offset fades as (1 - tau^ramp) along its arc-length fraction tau
    slope: float = 0.3  # bound on each entry of grad delta at the demo points (invertible needs ||grad delta|| < 1)
    centres_per_demo: int = 25  # RBF centres per demonstration, evenly spaced along it


@dataclass
class MetricCfg:
    type: str = "cholesky_mlp"  # cholesky_mlp | identity
    hidden: list[int] = field(default_factory=lambda: [128, 64])  # hidden layer widths of the MLP
    eps: float = 1e-3  # added to the metric's diagonal: M >= eps I (dimensionless)
    lr: float = 5e-3  # Adam learning rate (dimensionless, on the network weights)
    weight_decay: float = 3e-5  # Adam weight decay
    n_updates: int = 1000  # optimizer steps
    loss: str = "direction"  # direction (eq. 8) | path (direction fit, then the path fine-tune: rmpcli/learn/path.py)
    criterion: str = "l2"  # l2 | smooth_l1: penalty on the direction error of eq. 8
    path: MetricPathCfg = field(default_factory=lambda: MetricPathCfg())  # the path fine-tune (metric.loss=path)
    warp: MetricWarpCfg = field(default_factory=lambda: MetricWarpCfg())  # the leaf's residual warp (robot tasks)
    max_angle_deg: float = 180.0  # deg: demo directions further than this from -grad Phi are dropped


@dataclass
class RobotCfg:
    name: str = "point"  # point (the learned leaves alone) | panda | fr3 (the Panda's chain, the FR3's limits)
    urdf: str | None = None  # the robot's URDF (null = pybullet_data's Panda)
    finger_opening: float = 0.04  # m, each finger's opening
    joint_names: list[str] = field(default_factory=list)  # the arm's joints, in order
    lower: list[float] = field(default_factory=list)  # rad, joint lower limits
    upper: list[float] = field(default_factory=list)  # rad, joint upper limits
    velocity_limit: list[float] = field(default_factory=list)  # rad/s per joint
    torque_limit: list[float] = field(default_factory=list)  # N·m per joint (the drives' limits)
    control_points: dict[str, Any] = field(default_factory=dict)  # name -> {link, offset (m)}
    collision_spheres: list[Any] = field(default_factory=list)  # (link, offset m, radius m) for obstacles
    hand: dict[str, Any] = field(default_factory=dict)  # {link, approach_axis (link frame), turn_symmetric}: grasps


@dataclass
class PreprocessCfg:
    static_threshold: Any = 1e-3  # task units (rad for robots): moving less is static; auto: from each demo
    smooth_window: int = 15  # samples, Savitzky-Golay window
    smooth_order: int = 3  # Savitzky-Golay polynomial order
    n_points: int = 200  # samples per demo after resampling
    goal_shift: str = "per_demo"  # per_demo | mean: subtract each demo's own end point, or their mean
    min_demos: int = 2  # fewer usable demos is an error
    endpoint_tolerance: float | None = None  # task units: demos ending further from the goal are refused
    grasp_tolerance: float = 0.025  # m: hand points ending this close (hand centred) share a grasp (36° for the Panda)


@dataclass
class SelectNominalCfg:
    nominal: Any = "auto"  # auto (one demo shared by every subtask) | per_subtask | an int (that demo)


@dataclass
class FitPotentialCfg:
    solver: str = "CLARABEL"  # cvxpy QP solver: CLARABEL (exact here) | OSQP (struggles) | SCS | ECOS | PIQP | PROXQP
    goal_constraint: str = "penalty"  # penalty | exact: grad Phi(goal) = 0 as a penalty or a constraint
    goal_weight: float = 1e3  # dimensionless weight of the goal penalty (goal_constraint=penalty)
    sigma_escalation: list[float] = field(default_factory=lambda: [1.0, 1.5, 2.0])  # x sigma tried in turn
    goal_tolerance_sigmas: float = 2.0  # sigmas: the only stationary point must lie this close to the goal


@dataclass
class FitMetricCfg:
    threads: int = 1  # torch threads of the training
    cert_starts: int = 32  # energy certificate: sampled starts of its rollouts
    cert_dt: float = 0.01  # s, energy certificate: integration step of its rollouts
    cert_steps: int = 300  # energy certificate: steps of each rollout
    convergence_refits: int = 2  # refits (seed + 1000 k) of a leaf failing a certificate (point tasks: or stalling)
    min_flow_gain: float = 0.3  # dimensionless: least median |M^-1 grad Phi|/|grad Phi| on the demos (0: no check)


@dataclass
class BuildTreeCfg:
    allow_uncertified: bool = False  # build a policy from a leaf whose certificate failed
    goal: str = "mean_shift"  # mean_shift: goals at the demos' mean end points in the object frame


@dataclass
class SimulateCfg:
    dt: float = 0.005  # s, integration step
    horizon_factor: float = 5.0  # timeout = this x the demo's duration
    damping: float = 10.0  # 1/s, damping of the learned leaves
    speed: Any = "auto"  # "auto" or a float: task units/s, the learned leaves' terminal speed
    starts: str = "demos"  # demos | perturbed | explicit (robot tasks)
    max_starts: int | None = None  # at most this many rollouts (null = one per start)
    record_every: int = 4  # steps between stored samples
    n_perturbed: int = 20  # starts for starts=perturbed
    perturbation: float = 0.1  # rad, per joint, uniform
    start_q: list[Any] = field(default_factory=list)  # rad, (N, 7) joint starts for starts=explicit
    learned_rate: float = 50.0  # Hz, robot: rate of the learned leaves (held between updates)
    hand_rate: float = 1000.0  # Hz, robot: rate of the hand-designed leaves
    check_rate: float = 100.0  # Hz, robot: rate of the PyBullet contact and clearance checks
    stop_tolerance: float = 0.002  # m, robot: converged when every control point is this close ...
    stop_speed: float = 0.01  # rad/s, robot: ... and every joint this slow
    contact_distance: float = 0.0  # m, robot: closer than this counts as a contact
    max_clearance: float = 0.5  # m, robot: clearances are computed up to this distance
    gui: bool = False  # watch the first rollout in PyBullet's window (needs a display)
    # scripted events, e.g. [{type: move_object, at_fraction: 0.3, translate: [dx, dy, dz] m, rotate_deg: 10},
    # {type: add_obstacle, obstacle: NAME, at: 2.0 s}]
    events: list[Any] = field(default_factory=list)  # move_object (translate m, rotate_deg), add_obstacle; at (s)
    pybullet: bool = True  # robot rollouts: PyBullet scenes (contacts, clearance); false = kinematics only
    mode: str = "kinematic"  # robot: kinematic (q̈ integrated) | dynamics (torque control in PyBullet physics)
    kp: float = 900.0  # 1/s², dynamics: computed-torque joint PD stiffness per unit inertia (ω = 30 rad/s)
    kd: float = 60.0  # 1/s, dynamics: joint PD damping of the computed-torque tracking (2ω: critically damped)
    delay_ticks: int = 0  # dynamics: torque applied this many control ticks late (0 or 1)
    encoder_noise: float = 0.0  # rad, dynamics: std of the seeded Gaussian noise on the measured q
    # e.g. [{at_fraction: 0.3 | random, force: 20 N, duration: 0.2 s, direction: random | [x, y, z]}]
    pushes: list[Any] = field(default_factory=list)  # dynamics: hand forces: force N, duration s, at s | at_fraction
    settle_time: float = 1.0  # s, dynamics: a converged rollout runs on this long (pushed objects come to rest)
    # desired: the policy runs on the desired state (open loop), the arm tracks it; integrated: on the measured
    # state, desired open loop (winds up in contact); anchored: desired one tick ahead of the measured (stalls on
    # friction)
    reference: str = "desired"  # dynamics: where the policy runs: desired | integrated | anchored (sim/dynamics.py)


@dataclass
class EvaluateCfg:
    n_resample: int = 250  # points per path (even in arc length) for DTW and Frechet
    converge_tolerance: float = 1.0  # task units: point tasks converge this close to the goal
    success_tolerance: float = 0.01  # m, robot tasks: every control point this close to its goal
    source: str = "simulate"  # simulate | deploy: the recording evaluated (deploy: 08_deploy/metrics.json)


@dataclass
class DeploySafetyCfg:
    joint_margin: float = 0.02  # rad: stop when a joint comes this close to the policy's limit
    velocity_fraction: float = 0.9  # stop when a joint moves faster than this x its velocity limit
    torque_rate: float = 1000.0  # N·m/s: the commanded torque's change is limited to this (libfranka's limit)
    max_clipped_ticks: int = 50  # stop when the torque is clipped to the drives' limits this many ticks in a row
    workspace_lower: list[float] = field(default_factory=lambda: [-0.9, -0.9, 0.0])  # m, base frame: the box ...
    workspace_upper: list[float] = field(default_factory=lambda: [0.9, 0.9, 1.2])  # m ... every control point stays in
    max_late_ticks: int = 20  # stop after this many control ticks in a row arrive late (a period over 1 ms)
    max_external_force: float = 30.0  # N: stop when the robot's estimate of the force on the hand exceeds this


@dataclass
class DeployCfg:
    robot_ip: str = "127.0.0.1"  # the robot's (or the libfranka-protocol simulator's) address
    start: Any = "demo:0"  # demo:K (demonstration K's start) | current | 7 joint angles (rad)
    object_pose: Any = "start"  # start: demo K's with start=demo:K, else the default; default; or 4x4 (m, base)
    start_speed: float = 0.3  # rad/s: the largest joint speed of the smooth move to the start
    max_duration: float = 20.0  # s: the torque loop stops after this long
    settle_time: float = 0.5  # s: run on this long under control once every control point has arrived
    stop_tolerance: float = 0.002  # m: arrived when every control point is this close to its goal ...
    stop_speed: float = 0.01  # rad/s: ... and every joint this slow
    learned_rate: float = 50.0  # Hz: rate of the learned leaves (held between updates)
    kp: float = 900.0  # 1/s²: joint PD stiffness per unit inertia (as simulate.kp)
    kd: float = 60.0  # 1/s: joint PD damping (as simulate.kd)
    # the drives' reflected inertia, which libfranka's rigid-body model leaves out (franky-sim's MuJoCo FR3)
    armature: list[float] = field(default_factory=lambda: [0.195] * 4 + [0.074] * 3)  # kg·m², added to M's diagonal
    realtime: str = "ignore"  # ignore | enforce: libfranka's real-time check (enforce needs a real-time kernel)
    safety: DeploySafetyCfg = field(default_factory=lambda: DeploySafetyCfg())  # checked every tick (docs/deploy.md)


@dataclass
class RootCfg:
    task: TaskCfg = field(default_factory=TaskCfg)
    potential: PotentialCfg = field(default_factory=PotentialCfg)
    metric: MetricCfg = field(default_factory=MetricCfg)
    robot: RobotCfg = field(default_factory=RobotCfg)
    preprocess: PreprocessCfg = field(default_factory=PreprocessCfg)
    select_nominal: SelectNominalCfg = field(default_factory=SelectNominalCfg)
    fit_potential: FitPotentialCfg = field(default_factory=FitPotentialCfg)
    fit_metric: FitMetricCfg = field(default_factory=FitMetricCfg)
    build_tree: BuildTreeCfg = field(default_factory=BuildTreeCfg)
    simulate: SimulateCfg = field(default_factory=SimulateCfg)
    tree: Any = field(default_factory=dict)
    evaluate: EvaluateCfg = field(default_factory=EvaluateCfg)
    deploy: DeployCfg = field(default_factory=DeployCfg)
    run_dir: str = "outputs/run"  # this run's folder (default outputs/<task>[/<variant>])
    seed: int = 0  # seeds every random draw (torch, numpy)
    threads: int = 1  # torch and BLAS/OpenMP pools (rmpcli.threads); small problems: 1
    allow_stale: bool = False  # use inputs made from files that changed since (--allow-stale)
    profile_name: str = "full"  # set by profile=...: full | smoke
    scenario_name: str = "nominal"  # set by scenario=...
    # name of this run's variant of its task (set by compose from the groups chosen on the command
    # line, e.g. "tree-drawer_gripper"; "" = the task's nominal run). Given by hand (variant=NAME),
    # it names the run folder outputs/<task>/NAME.
    variant: str = ""  # this run's variant of its task (e.g. tree-drawer_gripper; "" = nominal)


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
    """Value and range checks on a schema-typed config (raises ConfigError, one line)."""
    t = cfg.task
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
    p = cfg.preprocess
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
    _need(0 < m.max_angle_deg <= 180, "metric.max_angle_deg", m.max_angle_deg, "must be in (0, 180] degrees")
    _need(cfg.threads >= 1, "threads", cfg.threads, "must be >= 1 (threads of torch and BLAS)")
    _need(cfg.fit_metric.threads >= 1, "fit_metric.threads", cfg.fit_metric.threads, "must be >= 1")
    _need(cfg.fit_metric.cert_starts >= 1, "fit_metric.cert_starts", cfg.fit_metric.cert_starts, "must be >= 1")
    _need(cfg.fit_metric.cert_dt > 0, "fit_metric.cert_dt", cfg.fit_metric.cert_dt, "must be > 0 (s)")
    fm = cfg.fit_metric
    _need(fm.convergence_refits >= 0, "fit_metric.convergence_refits", fm.convergence_refits, "must be >= 0")
    _need(fm.min_flow_gain >= 0, "fit_metric.min_flow_gain", fm.min_flow_gain, "must be >= 0 (0 turns the check off)")
    _need(cfg.fit_metric.cert_steps >= 1, "fit_metric.cert_steps", cfg.fit_metric.cert_steps, "must be >= 1")
    s = cfg.simulate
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
        from rmpcli.sim.dynamics import parse_pushes

        parse_pushes(s.pushes)  # ConfigError naming the push and field
        _need(bool(s.pybullet), "simulate.pybullet", s.pybullet, "dynamics runs in PyBullet: leave it true")
    if t.articulated and s.mode == "dynamics":
        from rmpcli.sim.articulated import parse_articulated

        parse_articulated(t.articulated, list(t.scene or {}))
    _need(cfg.build_tree.goal == "mean_shift", "build_tree.goal", cfg.build_tree.goal, "use mean_shift")
    e = cfg.evaluate
    _need(e.n_resample >= 2, "evaluate.n_resample", e.n_resample, "must be >= 2")
    _need(e.converge_tolerance > 0, "evaluate.converge_tolerance", e.converge_tolerance, "must be > 0")
    _need(e.success_tolerance > 0, "evaluate.success_tolerance", e.success_tolerance, "must be > 0 (m)")
    _need(e.source in ("simulate", "deploy"), "evaluate.source", e.source, "use simulate or deploy (rmp deploy's)")
    _need(cfg.robot.name == "point" or is_arm(cfg.robot.name), "robot", cfg.robot.name, "use point, panda or fr3")
    _need(t.source != "franka" or t.object_frame in ("virtual", "measured"), "task.object_frame", t.object_frame,
          "use virtual or measured for a robot task")
