"""Simulation: PyBullet scenes and whole-robot rollouts (the integration runs in :mod:`rmpcli.engine`)."""
