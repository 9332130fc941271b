# Franka Research 3: the Panda's kinematic chain and control points (robot/panda.yaml, taken in whole),
# with the FR3's limits from franka_description's fr3.urdf (data/robots/fr3/, Apache-2.0): a policy learned
# from Panda demonstrations is built for it with `rmp build-tree robot=fr3`. tests/unit/test_fr3.py checks
# the chain against that URDF and these numbers against its <limit> tags. Units: rad, rad/s, N·m.
defaults:
  - panda
  - _self_
name: fr3
lower: [-2.9007, -1.8361, -2.9007, -3.077, -2.8763, 0.4398, -3.0508]
upper: [2.9007, 1.8361, 2.9007, -0.1169, 2.8763, 4.6216, 3.0508]
velocity_limit: [2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26]
torque_limit: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
