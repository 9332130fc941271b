# RMP tree for door reaching: three learned leaves (the hand's control points in the handle's
# frame, measured per demonstration) + joint limits + damping. Leaves keyed by name: override
# e.g. tree.leaves.damping.gain=2
name: door
leaves:
  gripper: {type: learned, subtask: gripper, damping: 10.0}
  finger_left: {type: learned, subtask: finger_left, damping: 10.0}
  finger_right: {type: learned, subtask: finger_right, damping: 10.0}
  joint_limits: {type: joint_limit, active_distance: 0.2, weight: 1.0, gain: 1.0, damping: 10.0}
  damping: {type: damping, gain: 1.0, weight: 0.01}
obstacles: {}
