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
potential:
  sigma: 0.01
  eta: 100.0
preprocess:
  static_threshold: 0.001   # rad, joint space (0.01 made finger_left miss on one demo; the door needs 0.01)
  endpoint_tolerance: 0.05  # m, in the object frame
evaluate:
  converge_tolerance: 0.01  # m
