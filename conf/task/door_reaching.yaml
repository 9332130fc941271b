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
  # PyBullet scene, object frame = each demonstration's measured handle frame. The handle is a
  # vertical bar through the mean demonstrated gripper end point. No door panel: every vertical
  # plane 2-4 cm behind the grasp point is crossed by the demonstrated arm (by >= 1.4 cm, scanned
  # over all yaws), so a panel there would contradict the real recordings.
  scene:
    handle: {shape: cylinder, role: target, frame: object, position: [0.0429, 0.0205, 0.0435], radius: 0.01, length: 0.12}
# The paper's leaf (metric.loss=direction, no warp) is the default; fine_tune=tree gives the closest paths. What
# the options cost (the path loss strikes the moved handle harder under physics): docs/benchmarks/warp.md and
# docs/benchmarks/tree_fit.md.
potential:
  sigma: 0.01
  eta: 100.0
preprocess:
  static_threshold: 0.01    # rad, joint space (1e-3 left slow creeping starts: a spurious minimum beside the nominal's start)
  endpoint_tolerance: 0.05
evaluate:
  success_tolerance: 0.01  # m: every control point within 1 cm of its goal
simulate:
  dt: 0.001
  record_every: 20
  horizon_factor: 3.0
