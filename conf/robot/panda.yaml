# Franka Emika Panda (pybullet_data's franka_panda/panda.urdf): the one place its constants are written; read by
# rmpcli.robots.PandaModel.from_config (robot=panda) and by rmpcli/robots/panda.py for its defaults.
# Frames: positions in the base frame panda_link0; offsets are in the URDF frame of their link. Units: m, rad, rad/s.
name: panda
urdf: null            # null = pybullet_data's franka_panda/panda.urdf
finger_opening: 0.04  # m, per finger (prismatic joints 9/10), fixed
joint_names: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
lower: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]   # rad, datasheet (the demos respect these)
upper: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]         # rad, datasheet
velocity_limit: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]           # rad/s, datasheet
torque_limit: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]                  # N·m, datasheet
control_points:       # name -> link + fixed offset (m, in the link frame); the authors' points (data/franka/README.md)
  gripper: {link: panda_hand, offset: [0.0, 0.0, 0.100]}
  finger_left: {link: panda_hand, offset: [0.0, 0.03999, 0.1034]}
  finger_right: {link: panda_hand, offset: [0.0, -0.03999, 0.1034]}
hand:                 # the gripper, for the demos' grasp groups (rmpcli/demos/grasps.py)
  link: panda_hand
  approach_axis: [0.0, 0.0, 1.0]  # link frame: the direction the fingers point
  turn_symmetric: true  # turned 180° about the approach axis it is the same grasp with the fingers swapped
collision_spheres:    # {link, offset (m, link frame), radius (m)}: the arm from link3 to the hand, fitted to
                      # pybullet's collision meshes (the fit: docs/benchmarks/scene_geometry.md)
  - {link: panda_link3, offset: [0.0, 0.0, -0.09], radius: 0.08}
  - {link: panda_link3, offset: [0.065, 0.04, 0.0], radius: 0.08}
  - {link: panda_link4, offset: [0.0, 0.0, 0.05], radius: 0.08}
  - {link: panda_link4, offset: [-0.07, 0.06, 0.0], radius: 0.08}
  - {link: panda_link5, offset: [0.0, 0.0, -0.21], radius: 0.075}
  - {link: panda_link5, offset: [0.0, 0.04, -0.11], radius: 0.075}
  - {link: panda_link5, offset: [0.0, 0.07, 0.0], radius: 0.075}
  - {link: panda_link6, offset: [0.0, 0.0, 0.01], radius: 0.075}
  - {link: panda_link6, offset: [0.085, 0.0, 0.0], radius: 0.075}
  - {link: panda_link7, offset: [0.02, 0.02, 0.08], radius: 0.07}
  - {link: panda_hand, offset: [0.0, 0.0, 0.02], radius: 0.06}
  - {link: panda_hand, offset: [0.0, -0.06, 0.03], radius: 0.06}
  - {link: panda_hand, offset: [0.0, 0.06, 0.03], radius: 0.06}
