# @package _global_
# Cabinet door reaching (Rana et al. 2019): 6 real Franka demonstrations, joint space; the door
# handle's pose was measured by a camera per demonstration (first sample used, as the authors).
defaults:
  - override /robot: panda
  - override /tree: door
task:
  name: door_reaching
  source: franka
  demos: data/franka/chewie_door_reaching
  units: m
  object_frame: measured
  frame_point: gripper
  control_points: null
  # PyBullet scene, object frame = each demonstration's measured handle frame: the handle, a vertical bar through
  # the mean demonstrated gripper end point. No door panel: the demonstrated arm crosses where one would be
  # (docs/benchmarks/scene_geometry.md).
  scene:
    handle: {shape: cylinder, role: target, frame: object, position: [0.0429, 0.0205, 0.0435], radius: 0.01, length: 0.12}
# The paper's leaf (metric.loss=direction, no warp) is the default; fine_tune=tree gives the closest paths, at a
# cost (docs/benchmarks/warp.md, tree_fit.md).
potential:
  sigma: 0.01
  eta: 100.0
preprocess:
  static_threshold: 0.01    # rad, joint space (1e-3 keeps the slow creeping starts: docs/benchmarks/own_demos_derived.md)
  endpoint_tolerance: 0.05
evaluate:
  success_tolerance: 0.01  # m: every control point within 1 cm of its goal
simulate:
  dt: 0.001
  record_every: 20
  horizon_factor: 3.0
