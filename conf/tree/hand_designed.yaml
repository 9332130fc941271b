# Hand-designed leaves only (no learning): a goal attractor on the gripper centre, joint
# limits, one spherical obstacle against the arm's collision spheres, damping.
name: hand_designed
leaves:
  reach: {type: goal_attractor, point: gripper, goal: [0.5, 0.0, 0.4], frame: base, gain: 2.0, damping: 4.0}
  joint_limits: {type: joint_limit, active_distance: 0.2, weight: 1.0, gain: 1.0, damping: 10.0}
  obstacle: {type: collision, obstacle: ball, active_distance: 0.1}
  damping: {type: damping, gain: 1.0, weight: 0.01}
obstacles:
  ball: {shape: sphere, center: [0.5, 0.4, 0.3], radius: 0.05}
