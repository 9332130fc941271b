"""rmp: learn stable reactive Riemannian Motion Policies from demonstrations.

Implements Rana et al., *Learning Reactive Motion Policies in Multiple Task Spaces from Human Demonstrations*
(CoRL 2019); heavy modules (torch, numba, cvxpy, pybullet) are imported lazily so that ``rmp --help`` stays fast.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rmpcli._version import __version__

if TYPE_CHECKING:
    from pathlib import Path

    from rmpcli.policy import Policy

__all__ = ["__version__", "load_policy"]


def load_policy(path: str | Path) -> Policy:
    """Load a compiled ``policy.h5``: ``policy(q, qd, object_pose=None) -> q̈``.

    ``q``, ``qd`` (7,) or (B, 7) rad, rad/s (numpy or torch, float32 or float64) -> q̈ rad/s² of the
    same shape, type and dtype. One call evaluates the whole tree in the engine's compiled kernel on
    the calling thread (no thread pool). See :class:`rmpcli.policy.Policy`.
    """
    from rmpcli.policy import load_policy as _load

    return _load(path)
