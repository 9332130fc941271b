# @package _global_
# A Franka task of your own: your joint recordings (task.demos: a CSV folder, a ROS 2 bag or a
# folder of bags, a robomimic .hdf5, a LeRobot dataset; task.format=auto picks by layout), the
# three learned hand leaves + joint limits + damping, no scene (add yours under task.scene), the
# object frame virtual (identity rotation at the mean demonstrated end point of the gripper).
# The static threshold is derived from each demonstration (auto), one nominal demonstration serves every
# leaf (select_nominal.nominal=auto), the tree caps the joint velocities and pulls the null space toward the
# demonstrated final posture (conf/tree/reach.yaml), the horizon is 5x the demo's duration, and σ scales with
# each leaf's demonstrated path length (potential.sigma: auto); η and the tolerances are the drawer task's
# (tuned to 0.6-0.75 m motions recorded at ~30 Hz) — check the summary (docs/own-demos.md).
# Demos that end in different grasps are grouped by their end hand pose: the goals come from the largest
# group's hand pose (task.grasp=K picks another), a 180° turn of the gripper is the same grasp with the fingers
# swapped (rmpcli/demos/grasps.py, docs/method.md §3).
defaults:
  - override /robot: panda
  - override /tree: reach   # the drawer tree + a joint velocity cap (conf/tree/reach.yaml)
task:
  name: franka_reach
  source: franka
  demos: null          # required: task.demos=PATH
  units: m
  object_frame: virtual
  frame_point: gripper
  control_points: null
  scene: {}
  articulated: {}
potential:
  sigma: auto          # m: 0.0147 x each leaf's mean demonstrated path length (1 cm for the drawer's 0.68 m)
  eta: 100.0           # 1/m
metric:
  max_angle_deg: 90.0  # deg: points whose demonstrated direction is 90° or more from -grad Phi are not fitted
                       # (no positive-definite metric can turn -grad Phi that far; fitting them drove the metric
                       # toward singular and froze whole rollout sets: docs/benchmarks/own_demos_derived.md)
preprocess:
  static_threshold: auto    # rad, joint space: per demo, from its excursion (rmpcli/demos/preprocess.py)
  endpoint_tolerance: 0.05  # m, in the object frame
evaluate:
  success_tolerance: 0.01   # m
simulate:
  dt: 0.001
  record_every: 20
  horizon_factor: 5.0 # timeout = 5 x the demo's duration: with the velocity cap, 1 m reaches demonstrated in
                      # 2.5-4 s took up to 4x that to settle within 2 mm (3x timed 10/10 out, 1-3 cm short)
