"""Typed schemas of the composed config (OmegaConf structured configs): merging ``conf/``'s values into them
rejects unknown keys and wrong types, :func:`rmpcli.config.rules.validate` checks values and ranges — all before
any work starts, so a typo costs nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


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
class TreeFitCfg:
    enabled: bool = False  # fine-tune the learned leaves together through the tree (learn/tree_fit.py; fine_tune=tree)
    updates: int = 50  # its Adam updates
    lr: float = 3e-4  # its Adam learning rate (on the metric networks' weights; the warps' in m)
    dt: float = 0.05  # s, integration step of its training rollouts
    horizon: float = 1.0  # simulated time of its training rollouts / the longest demo's duration
    end_blend: float = 0.3  # fraction of each demo's arc length over which its end offset from the goal is blended out
    warp: bool = False  # train the leaves' residual warps too (metric.warp.type=residual)
    threads: int = 1  # torch threads of the fine-tune


@dataclass
class BuildTreeCfg:
    allow_uncertified: bool = False  # build a policy from a leaf whose certificate failed
    goal: str = "mean_shift"  # mean_shift: goals at the demos' mean end points in the object frame
    fit: TreeFitCfg = field(default_factory=lambda: TreeFitCfg())  # the joint fine-tune through the tree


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
