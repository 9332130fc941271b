# Drawer closing with a cylindrical obstacle across the demonstrated path (as in the paper):
# the drawer tree + one collision RMP against the arm's collision spheres. The obstacle is a
# horizontal bar (base frame, m) placed by a search over positions and orientations so that 3 of
# the 6 demonstrated arms would pass through it, while every demonstrated start and the last
# quarter of every demonstration stays >= 8 cm clear of it (so the skill is still feasible).
name: drawer_obstacle
leaves:
  gripper: {type: learned, subtask: gripper, damping: 10.0}
  finger_left: {type: learned, subtask: finger_left, damping: 10.0}
  finger_right: {type: learned, subtask: finger_right, damping: 10.0}
  joint_limits: {type: joint_limit, active_distance: 0.2, weight: 1.0, gain: 1.0, damping: 10.0, epsilon: 1.0}
  obstacle: {type: collision, obstacle: pole, active_distance: 0.1}
  damping: {type: damping, gain: 1.0, weight: 0.01}
obstacles:
  pole: {shape: cylinder, center: [0.70, -0.15, 0.25], axis: [1.0, 0.0, 0.0], radius: 0.04, half_length: 0.10}
