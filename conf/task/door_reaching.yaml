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
potential:
  sigma: 0.01
  eta: 100.0
preprocess:
  static_threshold: 0.01    # rad, joint space (1e-3 left slow creeping starts: a spurious minimum beside the nominal's start)
  endpoint_tolerance: 0.05
evaluate:
  converge_tolerance: 0.01
