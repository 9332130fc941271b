# @package _global_
# Drawer closing (Rana et al. 2019): 6 real Franka kinesthetic demonstrations, ~30 Hz, joint space.
# No drawer pose was measured: the object frame is virtual (identity rotation at the mean
# demonstrated end point of the gripper centre), as the authors did.
defaults:
  - override /robot: panda
  - override /tree: drawer
task:
  name: drawer_closing
  source: franka
  demos: data/franka/drawer_closing
  units: m
  object_frame: virtual
  frame_point: gripper
  control_points: null   # all of robot.control_points: gripper, finger_left, finger_right
  # PyBullet scene (rmpcli/sim/scene.py), object frame = the virtual drawer frame. The drawer
  # front faces the demonstrated closing direction (0.633, -0.774, 0) (yaw -50.7°) and is placed
  # so that the drawer is closed exactly when the hand is at its goal (the mean demonstrated end
  # points of the three control points); the closed front sits flush against the cabinet body,
  # which clears every demonstration by >= 10 mm (the placement's measurements: docs/control.md).
  scene:
    drawer_front: {shape: box, role: target, frame: object, position: [0.0181, -0.0221, -0.06], rpy_deg: [0, 0, -50.7], half_extents: [0.01, 0.2, 0.08]}
    cabinet: {shape: box, role: fixture, frame: object, position: [0.1510, -0.1846, -0.18], rpy_deg: [0, 0, -50.7], half_extents: [0.2, 0.25, 0.2]}
  # simulate.mode=dynamics (rmpcli/sim/articulated.py): the drawer front slides on a prismatic joint
  # out of the cabinet. Opening along the demonstrated closing direction reversed; `auto` starts it
  # open by the demonstrated final push (the stretch over which the gripper stays within 2 cm of
  # the closing line: 0.147-0.231 m over the 6 demos, median 0.195 m). A kitchen drawer's
  # front: 2 kg, 2 N of sliding friction, 5 N·s/m of viscous damping (chosen, not measured).
  articulated:
    drawer: {fixed: cabinet, moving: drawer_front, axis: [-0.633, 0.774, 0.0], mass: 2.0, friction: 2.0, damping: 5.0, opening: auto, max_opening: 0.4, closed_tolerance: 0.005}
# The task keeps the arm off its own cabinet, whichever tree is chosen: a collision leaf on the scene's cabinet
# body (rmpcli/sim/obstacles.py: its geometry, in the object frame), acting only within 2 cm of it. The closing
# hand's collision spheres stay >= 3.1 cm from the cabinet (4.2 cm at the goal), so it is idle on the
# demonstrated motion (6/6, DTW unchanged); it catches the perturbed starts that leave the joint-limit buffer
# toward the cabinet (with the drawer trees' joint-limit epsilon = 1: 20/20 perturbed starts on seeds 0-2,
# kinematic and under physics, where the drawer tree without it gave 20/18/19; docs/benchmarks/warp.md). With
# task.scene=null (your own demonstrations on this task) drop it too: ~tree.obstacles.cabinet ~tree.leaves.avoid_cabinet.
tree:
  obstacles:
    cabinet: {scene: cabinet}
  leaves:
    avoid_cabinet: {type: collision, obstacle: cabinet, active_distance: 0.02, min_distance: 0.0005}
# The paper's leaf (metric.loss=direction, no warp) is the default. Closer paths: the residual warp with the
# path loss (metric.warp.type=residual metric.loss=path), and fine_tune=tree on top of them (the leaves
# fine-tuned together through the tree). What each costs (fit time, contact forces under physics):
# docs/benchmarks/warp.md and docs/benchmarks/tree_fit.md.
potential:
  sigma: 0.01
  eta: 100.0
preprocess:
  static_threshold: 0.001   # rad, joint space (0.01 made finger_left miss on one demo; the door needs 0.01)
  endpoint_tolerance: 0.05  # m, in the object frame
evaluate:
  success_tolerance: 0.01  # m: every control point within 1 cm of its goal
simulate:
  dt: 0.001           # 1 kHz integration
  record_every: 20    # store at 50 Hz
  horizon_factor: 3.0 # timeout = 3 x the demo's duration (rollouts stop earlier when converged)
