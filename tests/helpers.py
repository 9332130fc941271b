"""Shared test utilities (importable as ``helpers``: tests/ is on pytest's pythonpath)."""

from __future__ import annotations

import re

import numpy as np


def rk4(accel, q, qd, dt, steps, record=None):
    """Integrate q̈ = accel(q, q̇) with classical RK4; ``record(q, qd)`` after each step."""
    for _ in range(steps):
        k1v, k1a = qd, accel(q, qd)
        k2v = qd + 0.5 * dt * k1a
        k2a = accel(q + 0.5 * dt * k1v, k2v)
        k3v = qd + 0.5 * dt * k2a
        k3a = accel(q + 0.5 * dt * k2v, k3v)
        k4v = qd + dt * k3a
        k4a = accel(q + dt * k3v, k4v)
        q = q + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        qd = qd + dt / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
        if record is not None:
            record(q, qd)
    return q, qd


def assert_energy_falls_along_rk4(policy, q, qd, dt: float, steps: int) -> None:
    """The tree's Lyapunov function (``policy.energy``) never rises along an RK4 rollout of
    ``policy`` (beyond 1e-6 relative: integration error) and ends below where it started."""
    energies = [policy.energy(q, qd)]
    rk4(policy, q, qd, dt, steps, record=lambda a, b: energies.append(policy.energy(a, b)))
    e = np.stack(energies)
    assert np.isfinite(e).all()
    assert np.diff(e, axis=0).max() <= 1e-6 * np.abs(e).max()
    assert (e[-1] < e[0]).all()


def random_metric(m: int = 3, seed: int = 0, scale: float = 2.0, std: float = 0.6, hidden=(128, 64)):
    """A float64 CholeskyMetric (the torch training model) with N(0, std) weights (seeded)."""
    import torch

    from rmpcli.learn.metric import CholeskyMetric

    torch.manual_seed(seed)
    net = CholeskyMetric(m, hidden=hidden, shift=np.zeros(m), scale=scale).double()
    with torch.no_grad():
        for p in net.parameters():
            p.normal_(0, std)
    return net.requires_grad_(False)


def metric_pack(net):
    """The engine's MetricPack of a torch CholeskyMetric (its stored arrays)."""
    from rmpcli.engine.metric import MetricPack
    from rmpcli.learn.metric import metric_to_arrays

    return MetricPack.from_arrays(net.architecture(), metric_to_arrays(net))


def random_potential(m: int = 3, seed: int = 0, *, n: int, step: float, top_bias: float, sigma: float, eta: float):
    """A Potential on a random walk of ``n`` centres (steps N(0, step)) ending at the origin, biases
    falling linearly from ``top_bias`` to 0."""
    from rmpcli.learn.potential import Potential

    rng = np.random.default_rng(seed)
    centers = np.cumsum(rng.normal(size=(n, m)) * step, 0)
    centers -= centers[-1]
    return Potential(centers, np.linspace(top_bias, 0.0, n), sigma=sigma, eta=eta)


def random_learned_leaf(m: int = 3, seed: int = 0, *, scale: float, std: float, n: int, step: float,
                        top_bias: float, sigma: float, eta: float, gain: float, damping: float, hidden=(128, 64)):
    """An engine LearnedLeaf: :func:`random_metric` plus :func:`random_potential`."""
    from rmpcli.engine.point import LearnedLeaf

    pot = random_potential(m, seed, n=n, step=step, top_bias=top_bias, sigma=sigma, eta=eta)
    return LearnedLeaf(pot, metric_pack(random_metric(m, seed, scale, std, hidden)), gain=gain, damping=damping)


def fd_energy_rate(energy, accel, q, qd, h=1e-6):
    """dE/dt along q̈ = accel(q, q̇) by central differences with step h and h/2: (rate_h, rate_h/2)."""
    a = accel(q, qd)

    def rate(s):
        return (energy(q + s * qd, qd + s * a) - energy(q - s * qd, qd - s * a)) / (2 * s)

    return rate(h), rate(h / 2)


def assert_names(message, *parts) -> str:
    """An error message (an exception or its text) is one line, no traceback, and names every one of ``parts``.

    ``parts`` are what the message must name, not its wording: the key or field, the file, the offending value,
    and the valid alternative or command where the message promises one. So the prose can improve without breaking
    a test, while a wrong name or value still fails. A part is a substring (``str()`` of it: a Path names the file
    in full) or a compiled regex, such as :func:`number` for a count that must stand alone. Returns the message's
    text.
    """
    text = str(message).strip()
    assert text, "empty error message"
    assert "\n" not in text, f"not one line: {text!r}"
    assert "Traceback" not in text, text
    missing = [p.pattern if isinstance(p, re.Pattern) else str(p) for p in parts
               if not (p.search(text) if isinstance(p, re.Pattern) else str(p) in text)]
    assert not missing, f"{missing} not named in {text!r}"
    return text


def number(value) -> re.Pattern:
    """A part for :func:`assert_names`: ``value`` as a number standing alone (3, not the 3 of 0.3, q3, 30 or 3.5)."""
    return re.compile(rf"(?<![\w.]){re.escape(str(value))}(?![\w]|\.\d)")


def cli_error(returncode: int, stderr: str, *parts) -> str:
    """A CLI user error: exit code 2, no traceback, and one ``error: ...`` line on stderr naming every part.

    Log or warning lines beside it are allowed. Returns the error line.
    """
    assert "Traceback" not in stderr, stderr
    assert returncode == 2, (returncode, stderr)
    errors = [ln for ln in stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, stderr
    return assert_names(errors[0], *parts)
