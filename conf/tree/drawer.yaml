# RMP tree for drawer closing: three learned leaves (the hand's control points in the drawer's
# frame) + joint limits + damping. Leaves keyed by name: override e.g. tree.leaves.damping.gain=2
# The joint-limit barrier keeps its full metric when a joint moves away from its limit (epsilon = 1, the
# registry's default is 0.1): with 0.1, a start inside the 0.2 rad buffer asked 40 rad/s² of joint 4 against a
# metric of 0.1 and the root solve threw joint 2 past its velocity limit (drawer seed 1, 2 of 20 perturbed
# starts; docs/benchmarks/warp.md). task=drawer_closing adds a collision leaf on its cabinet (conf/task).
name: drawer
leaves:
  gripper: {type: learned, subtask: gripper, damping: 10.0}
  finger_left: {type: learned, subtask: finger_left, damping: 10.0}
  finger_right: {type: learned, subtask: finger_right, damping: 10.0}
  joint_limits: {type: joint_limit, active_distance: 0.2, weight: 1.0, gain: 1.0, damping: 10.0, epsilon: 1.0}
  damping: {type: damping, gain: 1.0, weight: 0.01}
obstacles: {}
