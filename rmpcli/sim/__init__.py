"""Simulation: point-robot rollouts in torch; the PyBullet Panda comes with the robot issue."""
