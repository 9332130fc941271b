"""rmp: learn stable reactive Riemannian Motion Policies from demonstrations.

Implements Rana et al., *Learning Reactive Motion Policies in Multiple Task Spaces
from Human Demonstrations* (CoRL 2019). Heavy modules (torch, cvxpy, pybullet) are
imported lazily so that ``rmp --help`` stays fast.
"""

__version__ = "0.1.0"
