# @package _global_
# The task with physics: a torque-controlled Panda (computed torque + joint PD at 1 kHz) in
# PyBullet's dynamics, articulated objects on their joints (the drawer starts open).
scenario_name: dynamics
simulate:
  mode: dynamics
