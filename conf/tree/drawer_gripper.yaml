# Ablation: drawer closing with the gripper centre only (no fingertip leaves): the wrist's
# orientation is left to the joint-space damping. Same hand-designed leaves as tree=drawer.
name: drawer_gripper
leaves:
  gripper: {type: learned, subtask: gripper, damping: 10.0}
  joint_limits: {type: joint_limit, active_distance: 0.2, weight: 1.0, gain: 1.0, damping: 10.0, epsilon: 1.0}
  damping: {type: damping, gain: 1.0, weight: 0.01}
obstacles: {}
