"""Shared test utilities (importable as ``helpers``: tests/ is on pytest's pythonpath)."""

from __future__ import annotations

import numpy as np
import torch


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


def random_metric(m: int = 3, seed: int = 0, scale: float = 2.0, std: float = 0.6):
    """A float64 CholeskyMetric with N(0, std) weights (seeded), input scale ``scale``; no grad."""
    from rmpcli.learn.metric import CholeskyMetric

    torch.manual_seed(seed)
    net = CholeskyMetric(m, shift=np.zeros(m), scale=scale).double()
    with torch.no_grad():
        for p in net.parameters():
            p.normal_(0, std)
    return net.requires_grad_(False)


def random_learned_leaf(m: int = 3, seed: int = 0, *, scale: float, std: float, n: int, step: float,
                        top_bias: float, sigma: float, eta: float, gain: float, damping: float):
    """A LearnedLeaf: :func:`random_metric` plus a potential on a random walk of ``n`` centres
    (steps N(0, step)) ending at the origin, biases falling linearly from ``top_bias`` to 0."""
    from rmpcli.learn.potential import Potential
    from rmpcli.rmp.learned import LearnedLeaf

    net = random_metric(m, seed, scale, std)
    centers = torch.cumsum(torch.randn(n, m, dtype=torch.float64) * step, 0)
    centers = centers - centers[-1]
    pot = Potential(centers, torch.linspace(top_bias, 0.0, n, dtype=torch.float64), sigma=sigma, eta=eta)
    return LearnedLeaf(pot, net, gain=gain, damping=damping)
