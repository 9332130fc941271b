# @package _global_
# A Franka task of your own: your joint recordings (task.demos: a CSV folder, a ROS 2 bag or a
# folder of bags, a robomimic .hdf5, a LeRobot dataset; task.format=auto picks by layout), the
# three learned hand leaves + joint limits + damping, no scene (add yours under task.scene), the
# object frame virtual (identity rotation at the mean demonstrated end point of the gripper).
# Derived from the demos (auto): the static threshold and σ; one nominal demo serves every leaf; the tree caps the
# joint velocities and pulls the null space toward the demonstrated final posture (conf/tree/reach.yaml).
# η and the tolerances are the drawer task's: check the summary (docs/own-demos.md; the measurements behind
# each choice: docs/benchmarks/own_demos_derived.md). Demos that end in different grasps are grouped by their
# end hand pose; the goals come from the largest group (task.grasp=K picks another; docs/method.md §3).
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
  sigma: auto          # m: potential.sigma_per_length x each leaf's mean demonstrated path length
  eta: 100.0           # 1/m
metric:
  max_angle_deg: 90.0  # deg: points whose demonstrated direction is 90° or more from -grad Phi are not fitted
                       # (no positive-definite metric turns -grad Phi that far; docs/benchmarks/own_demos_derived.md)
preprocess:
  static_threshold: auto    # rad, joint space: per demo, from its excursion (rmpcli/demos/preprocess.py)
  endpoint_tolerance: 0.05  # m, in the object frame
evaluate:
  success_tolerance: 0.01   # m
simulate:
  dt: 0.001
  record_every: 20
  horizon_factor: 5.0 # timeout = 5 x the demo's duration: the capped rollouts settle slower than the demos
                      # (docs/benchmarks/own_demos_derived.md)
