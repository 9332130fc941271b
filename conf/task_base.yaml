# @package _global_
# Keys every task has (a task file sets what it needs; these are the defaults), so that each one
# can be overridden on the command line for any task (Hydra refuses a key its YAML lacks). Demonstration
# formats (rmpcli/demos/formats.py, data/README.md):
task:
  format: auto          # auto | csv | rosbag | robomimic | lerobot (franka tasks)
  topic: /joint_states  # rosbag: the sensor_msgs/JointState topic
  split_gap: 1.0        # s, rosbag: one bag is cut into demonstrations at stamp gaps longer than this
  rate_hz: null         # Hz, robomimic: the sampling rate when the file does not say
  state_joints: null    # lerobot: the 7 entries of observation.state that are the joints (null = the first 7)
  shape: null           # task=lasa: the LASA shape
  object_frame: none    # robot tasks: virtual | measured
  frame_point: gripper  # robot tasks: the control point whose mean end point places a virtual frame
  control_points: null  # robot tasks: the subtasks (null = all of the robot's)
  scene: {}             # PyBullet scene objects (rmpcli/sim/scene.py)
  articulated: {}       # jointed scene bodies, dynamics mode (rmpcli/sim/articulated.py)
