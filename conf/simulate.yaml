# The simulate section. Every key, its default and its unit are in rmpcli/config/schema.py (the one place;
# `rmp simulate --help` lists them): write a key here only to change it for every task.
# Robot runs: the start sets, rates, scene checks and events (rmpcli/sim/, rmpcli/engine/robot_rollout.py);
# simulate.mode=dynamics: PyBullet physics at 1/dt Hz, the policy's q̈ integrated into a desired (q, q̇)
# tracked by computed torque + joint PD (rmpcli/sim/dynamics.py, docs/control.md).
simulate: {}
