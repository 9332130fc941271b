# RMP tree of the generic Franka task (task=franka_reach, rmp new-task): the drawer tree's three learned
# leaves on the hand (gripper centre, both fingertips, in the object frame) + joint limits + damping, and a
# joint velocity cap (rmpcli/engine/leaves.py velocity_cap_row: damping that grows as |q̇_j| nears its
# datasheet limit), so fast demonstrations do not drive the wrist past its limit near the goal, and a posture
# leaf that pulls the null space toward the demos' mean final configuration, so the arm settles instead of
# drifting (docs/benchmarks/own_demos_derived.md).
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
