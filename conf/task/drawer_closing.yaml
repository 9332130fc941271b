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
  # PyBullet scene (rmpcli/sim/scene.py), object frame: the front faces the demonstrated closing direction and
  # is closed when the hand is at its goal; the cabinet sits flush behind it (docs/benchmarks/scene_geometry.md).
  scene:
    drawer_front: {shape: box, role: target, frame: object, position: [0.0181, -0.0221, -0.06], rpy_deg: [0, 0, -50.7], half_extents: [0.01, 0.2, 0.08]}
    cabinet: {shape: box, role: fixture, frame: object, position: [0.1510, -0.1846, -0.18], rpy_deg: [0, 0, -50.7], half_extents: [0.2, 0.25, 0.2]}
  # simulate.mode=dynamics: the front on a prismatic joint (docs/control.md). opening auto: the demos' median
  # final push. mass kg, friction N, damping N·s/m: a kitchen drawer's, chosen, not measured.
  articulated:
    drawer: {fixed: cabinet, moving: drawer_front, axis: [-0.633, 0.774, 0.0], mass: 2.0, friction: 2.0, damping: 5.0, opening: auto, max_opening: 0.4, closed_tolerance: 0.005}
# Keeps the arm off the scene's cabinet whatever the tree: a collision leaf acting within 2 cm, idle on the
# demonstrated motion, that catches perturbed starts heading for the cabinet (docs/benchmarks/warp.md).
# With task.scene=null drop it too: ~tree.obstacles.cabinet ~tree.leaves.avoid_cabinet.
tree:
  obstacles:
    cabinet: {scene: cabinet}
  leaves:
    avoid_cabinet: {type: collision, obstacle: cabinet, active_distance: 0.02, min_distance: 0.0005}
# The paper's leaf (metric.loss=direction, no warp) is the default. Closer paths, at a cost:
# metric.warp.type=residual metric.loss=path, and fine_tune=tree (docs/benchmarks/warp.md, tree_fit.md).
potential:
  sigma: 0.01
  eta: 100.0
preprocess:
  static_threshold: 0.001   # rad, joint space (0.01 makes finger_left miss on one demo)
  endpoint_tolerance: 0.05  # m, in the object frame
evaluate:
  success_tolerance: 0.01  # m: every control point within 1 cm of its goal
simulate:
  dt: 0.001           # 1 kHz integration
  record_every: 20    # store at 50 Hz
  horizon_factor: 3.0 # timeout = 3 x the demo's duration
