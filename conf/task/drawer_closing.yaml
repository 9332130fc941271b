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
  # PyBullet scene (rmpcli/sim/scene.py), object frame = the virtual drawer frame. The front's
  # face is 2.6 cm beyond the mean demonstrated gripper end point along the demonstrated closing
  # direction (0.633, -0.774, 0) (yaw -50.7°), so that the 6 demonstrated end configurations
  # touch it within -2.4..+13 mm; the cabinet body behind it clears every demonstration by >= 17 mm.
  scene:
    drawer_front: {shape: box, role: target, frame: object, position: [0.0228, -0.0279, -0.06], rpy_deg: [0, 0, -50.7], half_extents: [0.01, 0.2, 0.08]}
    cabinet: {shape: box, role: fixture, frame: object, position: [0.1557, -0.1904, -0.18], rpy_deg: [0, 0, -50.7], half_extents: [0.2, 0.25, 0.2]}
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
