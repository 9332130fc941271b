"""The one RMP engine: every leaf's, task map's and the robot chain's maths, compiled with numba.

Used by ``rmp simulate`` (robot and point), the certificates, ``rmp bench`` and
:func:`rmpcli.load_policy`. Modules, lowest first: :mod:`~rmpcli.engine.linalg` (resolve),
:mod:`~rmpcli.engine.kinematics` (serial-chain FK, J, J̇q̇), :mod:`~rmpcli.engine.potential` (Φ, ∇Φ),
:mod:`~rmpcli.engine.metric` (L, ξ_M), :mod:`~rmpcli.engine.leaves` (every leaf type),
:mod:`~rmpcli.engine.tree` (RMPflow over the robot), :mod:`~rmpcli.engine.point` (a learned leaf
in its own space, batched rollouts), :mod:`~rmpcli.engine.registry` (leaf types and their
parameters), :mod:`~rmpcli.engine.urdf` (a minimal URDF reader). Kernels are compiled on
first use and cached on disk (see ``_jit``); they run on
the calling thread only. Importing this package does not import numba.
"""
