# RMP tree for drawer closing: three learned leaves (the hand's control points in the drawer's
# frame) + joint limits + damping. Leaves keyed by name: override e.g. tree.leaves.damping.gain=2
# epsilon = 1 (registry default 0.1): the joint-limit barrier keeps its full metric when a joint moves away from its
# limit, so a start inside the 0.2 rad buffer does not throw another joint past its velocity limit
# (docs/benchmarks/warp.md). task=drawer_closing adds a collision leaf on its cabinet (conf/task).
name: drawer
leaves:
  gripper: {type: learned, subtask: gripper, damping: 10.0}
  finger_left: {type: learned, subtask: finger_left, damping: 10.0}
  finger_right: {type: learned, subtask: finger_right, damping: 10.0}
  joint_limits: {type: joint_limit, active_distance: 0.2, weight: 1.0, gain: 1.0, damping: 10.0, epsilon: 1.0}
  damping: {type: damping, gain: 1.0, weight: 0.01}
obstacles: {}
