"""Shared test utilities (importable as ``helpers``: tests/ is on pytest's pythonpath)."""

from __future__ import annotations


def rk4(tree, q, qd, dt, steps, record=None):
    """Integrate q̈ = tree.evaluate(q, q̇) with classical RK4; ``record(q, qd)`` after each step."""
    for _ in range(steps):
        k1v, k1a = qd, tree.evaluate(q, qd)
        k2v = qd + 0.5 * dt * k1a
        k2a = tree.evaluate(q + 0.5 * dt * k1v, k2v)
        k3v = qd + 0.5 * dt * k2a
        k3a = tree.evaluate(q + 0.5 * dt * k2v, k3v)
        k4v = qd + dt * k3a
        k4a = tree.evaluate(q + dt * k3v, k4v)
        q = q + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        qd = qd + dt / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
        if record is not None:
            record(q, qd)
    return q, qd
