"""The one RMP engine: every leaf's, task map's and the robot chain's maths, compiled with numba (used by
``rmp simulate``, the certificates, ``rmp bench``, :func:`rmpcli.load_policy`). Kernels compile on first use, are
cached on disk (``_jit``) and run on the calling thread only; importing this package does not import numba.
"""
