"""rmp: learn stable reactive Riemannian Motion Policies from demonstrations.

Implements Rana et al., *Learning Reactive Motion Policies in Multiple Task Spaces
from Human Demonstrations* (CoRL 2019). Heavy modules (torch, cvxpy, pybullet) are
imported lazily so that ``rmp --help`` stays fast.
"""

__version__ = "0.1.0"


def load_policy(path, dtype=None):
    """Load a compiled ``policy.h5``: a callable (q, q̇, object_pose=None) -> q̈, batched.

    See :func:`rmpcli.policy.load_policy`.
    """
    import torch

    from rmpcli.policy import load_policy as _load

    return _load(path, dtype or torch.float64)
