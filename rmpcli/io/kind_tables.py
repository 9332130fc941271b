"""Every artifact kind's layout (:class:`~rmpcli.io.kinds.Kind`): the one declaration that the writer
and the reader check and that ``docs/artifacts.md``'s tables are generated from (the shape symbols K, N, m, T,
R, S, ...: :class:`~rmpcli.io.kinds.Entry`).
"""

from __future__ import annotations

from rmpcli.io.kinds import Condition, Entry, Kind

_S = "subtasks/<s>/"
_ROBOT = {"robot": Condition("robot", "panda|fr3", "robot tasks")}

DEMOS = Kind(
    "demos", "rmp preprocess", 2, 2,
    ("task", "units", "subtasks", "dim", "robot", "sources"),
    (
        Entry("demo_names", ("K",), "str", "file stem or `<shape>_<i>`"),
        Entry("duration", ("K",), "float", "s, the moving part after static-segment removal"),
        Entry("speed", ("K",), "float", "unit/s, `path_length` / `duration`"),
        Entry("path_length", ("K",), "float",
              "unit, per demo: the first subtask's path (robots: the first control point's, the gripper by default)"),
        Entry("n_static_start", ("K",), "int", "raw samples removed as static at the start"),
        Entry("n_static_end", ("K",), "int", "raw samples removed as static at the end"),
        Entry("static_threshold", ("K", 2), "float",
              "start / end static thresholds used per demo (task units: rad for robots; "
              "`preprocess.static_threshold=auto` derives them from each demo)"),
        Entry(_S + "x", ("N", "m"), "float",
              "unit, subtask frame shifted so each demo ends at the origin (`goal_shift=per_demo`)"),
        Entry(_S + "v", ("N", "m"), "float", "unit/s, finite differences of `x`"),
        Entry(_S + "u", ("N", "m"), "float", "unit directions of motion (dimensionless)"),
        Entry(_S + "t", ("N",), "float", "s from each demo's motion start"),
        Entry(_S + "offsets", ("K+1",), "int", "demo k is rows `offsets[k]:offsets[k+1]`"),
        Entry(_S + "shift", ("K", "m"), "float", "unit, what was subtracted from demo k"),
        Entry(_S + "raw_x", ("R", "m"), "float", "unit, the loaded demos, every sample, same shift (evaluation "
              "reference)"),
        Entry(_S + "raw_t", ("R",), "float", "s, the loaded samples' times"),
        Entry(_S + "raw_offsets", ("K+1",), "int", "demo k is raw rows `raw_offsets[k]:raw_offsets[k+1]`"),
        Entry(_S + "path_length", ("K",), "float", "unit, per demo in this subtask"),
        Entry(_S + "used", ("K",), "bool", "the demos this subtask's leaf learns from (robots: its grasp group's, and "
              "any other that ends within `preprocess.grasp_tolerance` of its goal; point tasks: all)"),
        Entry(_S + "goal", ("m",), "float", "unit, subtask frame before the shift: the leaf's goal (robots: on the "
              "chosen grasp's rigid hand pose, attrs `grasp/goal_rule`; point tasks: the mean end point)"),
        Entry("grasp/group", ("K",), "int", "each demo's grasp group by its end hand pose, 0 = the largest "
              "(rmpcli/demos/grasps.py)", "robot"),
        Entry("grasp/swapped", ("K",), "bool", "the demo ends turned 180° about the approach axis (the same grasp): "
              "its turn-symmetric points' labels are swapped for the whole demo", "robot"),
        Entry("joints/q", ("N", 7), "float", "rad, resampled joint trajectories (static removal, smoothing in joint "
              "space)", "robot"),
        Entry("joints/offsets", ("K+1",), "int", "demo k is rows `offsets[k]:offsets[k+1]` of `joints/q`", "robot"),
        Entry("joints/raw_q", ("R", 7), "float", "rad, the loaded joint trajectories", "robot"),
        Entry("joints/raw_offsets", ("K+1",), "int", "demo k's rows of `joints/raw_q`", "robot"),
        Entry("T_base_object", ("K", 4, 4), "float", "object frame in the base frame `panda_link0`, m (virtual or "
              "measured)", "robot"),
    ),
    _ROBOT,
)

NOMINAL = Kind(
    "nominal", "rmp select-nominal", 1, 1,
    ("task", "subtasks", "nominal", "outliers"),
    (
        Entry(_S + "dtw", ("K", "K"), "float", "unit; classic DTW, accumulated Euclidean cost (dtw-python, "
              "symmetric1)"),
        Entry(_S + "mean_dtw", ("K",), "float", "unit; mean DTW to the other demos"),
    ),
)

POTENTIAL = Kind(
    "potential", "rmp fit-potential", 1, 1,
    ("task", "subtasks", "fit", "certificate"),
    (
        Entry(_S + "centers", ("T", "m"), "float", "unit; the nominal's points ζ*, goal last (at the origin)"),
        Entry(_S + "biases", ("T",), "float", "unit; φ0, non-increasing, ≥ 0"),
        Entry(_S + "tilt", ("m",), "float", "dimensionless; residual ∇Φ(goal) cancelled by the linear goal "
              "correction"),
    ),
)

_WARP_DOC = ("the residual warp ψ(y) = y + Σ W_i exp(−‖y − c_i‖²/2ℓ²) (subtask unit, the frame relative to the "
             "demos' mean end point; `rmpcli/engine/warp.py`)")

METRIC = Kind(
    "metric", "rmp fit-metric", 1, 1,
    ("task", "subtasks", "architecture", "fit", "certificate"),
    (
        Entry(_S + "layers/NN/weight", ("*", "*"), "float32", "(out, in) of Linear layer NN, in order; the input is "
              "(x − shift)/scale", "cholesky"),
        Entry(_S + "layers/NN/bias", ("*",), "float32", "(out,) of Linear layer NN", "cholesky"),
        Entry(_S + "shift", ("m",), "float32", "unit, the input normalisation's offset", "cholesky"),
        Entry(_S + "scale", (), "float", "unit, the input normalisation's scale", "cholesky"),
        Entry(_S + "loss_history", ("U",), "float", "the loss of eq. (8) per full-batch update (empty for an "
              "identity metric)"),
        Entry(_S + "path_loss_history", ("P",), "float", "path error / mean demo length + the weighted direction "
              "loss per path update, dimensionless", "path"),
        Entry(_S + "path_error_history", ("P",), "float", "the windows' mean distance to their demo per path "
              "update, subtask unit", "path"),
        Entry(_S + "warp/centers", ("W", "m"), "float", "c_i of " + _WARP_DOC, "warp"),
        Entry(_S + "warp/weights", ("W", "m"), "float", "W_i of the warp, subtask unit", "warp"),
        Entry(_S + "warp/length", (), "float", "ℓ of the warp, subtask unit", "warp"),
    ),
    {"cholesky": Condition("architecture/<s>/type", "cholesky_mlp", "`metric.type=cholesky_mlp`"),
     "path": Condition("fit/<s>/loss", "path", "`metric.loss=path`"),
     "warp": Condition("warp/<s>/type", "residual", "`metric.warp.type=residual`")},
)

_L = "learned/<leaf>/"

POLICY = Kind(
    "policy", "rmp build-tree", 1, 1,
    ("task", "spec", "robot", "learned", "certificates", "leaves"),
    (
        Entry("urdf", (), "str", "the robot's URDF text"),
        Entry("default_object_pose", (4, 4), "float", "T_base_object (base frame `panda_link0`, m)"),
        Entry("object_poses", ("K", 4, 4), "float", "each demonstration's object pose"),
        Entry("start_q", ("K", 7), "float", "rad, each demonstration's start configuration"),
        Entry(_L + "centers", ("T", 3), "float", "m, subtask frame: the potential's centres", "learned"),
        Entry(_L + "biases", ("T",), "float", "m: the potential's biases", "learned"),
        Entry(_L + "tilt", (3,), "float", "the potential's goal correction, dimensionless", "learned"),
        Entry(_L + "goal_shift", (3,), "float", "m, object frame: the leaf's goal (the demos' `subtasks/<s>/goal`)",
              "learned"),
        Entry(_L + "metric/layers/NN/weight", ("*", "*"), "float32", "the metric network, as in the metric artifact",
              "cholesky"),
        Entry(_L + "metric/layers/NN/bias", ("*",), "float32", "the metric network", "cholesky"),
        Entry(_L + "metric/shift", (3,), "float32", "m, the metric's input offset", "cholesky"),
        Entry(_L + "metric/scale", (), "float", "m, the metric's input scale", "cholesky"),
        Entry(_L + "warp/centers", ("W", 3), "float", "m, the leaf's residual warp (subtask frame relative to "
              "`goal_shift`), as in the metric artifact", "warp"),
        Entry(_L + "warp/weights", ("W", 3), "float", "m, the warp's weights", "warp"),
        Entry(_L + "warp/length", (), "float", "m, the warp's ℓ", "warp"),
        Entry("demos/duration", ("K",), "float", "s, each demonstration's duration after static removal (simulate's "
              "horizons and event times)"),
        Entry("demos/goal_shift/<subtask>", (3,), "float", "m, object frame: each control point's goal (the demos' "
              "`subtasks/<s>/goal`: on one rigid hand pose)"),
        Entry("demos/frame_point/x", ("N", 3), "float", "m, object frame, shifted: `task.frame_point`'s demonstrated "
              "paths (the dynamics mode's demonstrated push)"),
        Entry("demos/frame_point/offsets", ("K+1",), "int", "demo k is rows `offsets[k]:offsets[k+1]` of `x`"),
        Entry("fine_tune/loss_history", ("U",), "float", "m, the fine-tune's loss per update (the rollouts' distance "
              "to their demo's path plus the demo's to the rollout's; rmpcli/learn/tree_fit.py)", "fine_tune"),
        Entry("fine_tune/path_error_history", ("U",), "float", "m, the training rollouts' mean control-point distance "
              "to their demo's path, per update", "fine_tune"),
    ),
    {"learned": Condition("learned/<s>/metric_arch", "*", "trees with learned leaves", "<leaf>"),
     "fine_tune": Condition("fine_tune", "*", "`build_tree.fit.enabled`"),
     "cholesky": Condition("learned/<s>/metric_arch/type", "cholesky_mlp", "learned leaves with a network metric",
                           "<leaf>"),
     "warp": Condition("learned/<s>/warp", "residual", "`metric.warp.type=residual`", "<leaf>")},
)

_DYN = {"robot": Condition("robot", "panda|fr3", "robot rollouts"),
        "point": Condition("robot", "point", "point rollouts"),
        "dynamics": Condition("mode", "dynamics|deploy", "`simulate.mode=dynamics` and `rmp deploy`"),
        "deploy": Condition("mode", "deploy", "`rmp deploy` (08_deploy/rollouts.h5)")}

ROLLOUTS = Kind(
    "rollouts", "rmp simulate", 2, 2,
    ("task", "subtasks", "units", "robot", "space", "dt"),
    (
        Entry("t", ("S",), "float", "s, recorded samples (robot: every `simulate.record_every` steps)"),
        Entry("demo_index", ("R",), "int", "the demo whose start (and object pose) rollout r uses; −1 = explicit "
              "start"),
        Entry("horizon", ("R",), "float", "s, the simulated time that counts for rollout r (`simulate.horizon_factor`"
              " × its demo's duration)"),
        Entry("stop_reason", ("R",), "str", "point: `timeout` or `diverged`; robot: `settled`, `timeout`, "
              "`collision`, `limit`, `velocity`, `diverged`"),
        Entry(_S + "x", ("R", "S", "m"), "float", "unit, subtask frame (goal at the origin); robot: the control point "
              "in the object frame current at that sample, minus its goal"),
        Entry(_S + "xd", ("R", "S", "m"), "float", "unit/s", "point"),
        Entry(_S + "energy", ("R", "S"), "float", "the Lyapunov function: ½ẋᵀMẋ + kΦ (unit²/s²); robot: the tree's "
              "Σ(½ẏᵀGẏ + Φ)"),
        Entry("q", ("R", "S", 7), "float", "rad (dynamics: the simulated joint state)", "robot"),
        Entry("qd", ("R", "S", 7), "float", "rad/s", "robot"),
        Entry("clearance", ("R", "S", "O"), "float", "m, robot–obstacle distance per obstacle (PyBullet, capped at "
              "`simulate.max_clearance`; NaN = not yet present)", "robot"),
        Entry("contacts/rollout", ("C",), "int", "every checked contact (distance ≤ `simulate.contact_distance`): "
              "its rollout", "robot"),
        Entry("contacts/time", ("C",), "float", "s", "robot"),
        Entry("contacts/body", ("C",), "str", "the body touched", "robot"),
        Entry("contacts/distance", ("C",), "float", "m", "robot"),
        Entry("stop_time", ("R",), "float", "s", "robot"),
        Entry("joint_margin", ("R",), "float", "rad, smallest distance to a joint limit over every integrated step "
              "(< 0: violated)", "robot"),
        Entry("max_speed_ratio", ("R",), "float", "max over steps and joints of ∣q̇_j∣ / velocity limit", "robot"),
        Entry("start_q", ("R", 7), "float", "rad", "robot"),
        Entry("object_pose_start", ("R", 4, 4), "float", "T_base_object before the events", "robot"),
        Entry("object_pose_end", ("R", 4, 4), "float", "T_base_object after the events", "robot"),
        Entry("objects/<name>/q", ("R", "S"), "float", "m, the articulation's joint position (the drawer's opening; "
              "0 = closed)", "optional"),
        Entry("objects/<name>/q_start", ("R",), "float", "m, at the start", "optional"),
        Entry("objects/<name>/q_final", ("R",), "float", "m, at the stop", "optional"),
        Entry("dynamics/q_des", ("R", "S", 7), "float", "rad, the controller's reference for that tick", "dynamics"),
        Entry("dynamics/tau_cmd", ("R", "S", 7), "float", "N·m, the computed torque before clipping (of the tick "
              "before the sample)", "dynamics"),
        Entry("dynamics/tau_applied", ("R", "S", 7), "float", "N·m, what reached the joints (clipped, delayed by "
              "`delay_ticks`)", "dynamics"),
        Entry("dynamics/tracking_error", ("R", "S"), "float", "rad, max over joints of ∣q − q_des∣", "dynamics"),
        Entry("dynamics/tracking_p50", ("R",), "float", "rad, median of that error over every control tick",
              "dynamics"),
        Entry("dynamics/tracking_p99", ("R",), "float", "rad, its 99th percentile", "dynamics"),
        Entry("dynamics/n_clipped", ("R",), "int", "control ticks with a clipped torque", "dynamics"),
        Entry("dynamics/n_ticks", ("R",), "int", "control ticks run", "dynamics"),
        Entry("dynamics/peak_force/<body>", ("R",), "float", "N, the largest total normal contact force between the "
              "robot and that body in one tick", "optional"),
        Entry("events/rollout", ("V",), "int", "every scripted event (`simulate.events`) that fired: its rollout",
              "optional"),
        Entry("events/time", ("V",), "float", "s, when it fired", "optional"),
        Entry("events/kind", ("V",), "str", "`move_object` or `add_obstacle`", "optional"),
        Entry("events/what", ("V",), "str", "in words: the obstacle added, or the move", "optional"),
        Entry("pushes/rollout", ("P",), "int", "the pushed rollout", "optional"),
        Entry("pushes/start", ("P",), "float", "s", "optional"),
        Entry("pushes/duration", ("P",), "float", "s", "optional"),
        Entry("pushes/force", ("P", 3), "float", "N, base frame", "optional"),
        Entry("deploy/tau_measured", ("R", "S", 7), "float", "N·m, the robot's measured joint torque (`tau_J`)",
              "deploy"),
        Entry("deploy/period", ("R", "S"), "float", "s, since the previous tick (1 ms on time)", "deploy"),
        Entry("deploy/work", ("R", "S"), "float", "s, from reading the state to writing the torque", "deploy"),
        Entry("deploy/work_next", ("R", "S"), "float", "s, after the write: the policy evaluated for the next tick",
              "deploy"),
        Entry("deploy/f_ext", ("R", "S"), "float", "N, ∣O_F_ext_hat_K[:3]∣: the robot's estimate of the force on "
              "the hand", "deploy"),
        Entry("deploy/success_rate", ("R", "S"), "float", "libfranka's `control_command_success_rate`", "deploy"),
    ),
    _DYN,
)

#: every kind, in pipeline order
KINDS: dict[str, Kind] = {k.name: k for k in (DEMOS, NOMINAL, POTENTIAL, METRIC, POLICY, ROLLOUTS)}
