# RMP tree of the generic Franka task (task=franka_reach, rmp new-task): the drawer tree's three learned
# leaves on the hand (gripper centre, both fingertips, in the object frame) + joint limits + damping, and a
# joint velocity cap (rmpcli/engine/leaves.py velocity_cap_row: damping that grows as |q̇_j| nears its
# datasheet limit). Faster demonstrations than the drawer's (1 m reaches in 2.5-4.5 s, whose joints reach
# 37-80 % of their limits) drove the wrist past its limit when the hand's orientation was corrected near the
# goal; with the cap none did (docs/benchmarks/own_demos_derived.md). A posture leaf (weight 0.01) pulls the arm's null space toward the
# demonstrations' mean final joint configuration, so the arm settles instead of drifting (docs/benchmarks/own_demos_derived.md).
# Override e.g. tree.leaves.velocity_cap.max_ratio=0.9
name: reach
leaves:
  gripper: {type: learned, subtask: gripper, damping: 10.0}
  finger_left: {type: learned, subtask: finger_left, damping: 10.0}
  finger_right: {type: learned, subtask: finger_right, damping: 10.0}
  joint_limits: {type: joint_limit, active_distance: 0.2, weight: 1.0, gain: 1.0, damping: 10.0}
  damping: {type: damping, gain: 1.0, weight: 0.01}
  velocity_cap: {type: velocity_cap}
  posture: {type: posture, target: demo_end}   # a weak null-space pull toward the demos' mean final configuration
obstacles: {}
