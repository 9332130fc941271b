"""Thread pools, set on purpose: every stage's problems are small, so one thread is the default (:func:`apply`)."""

from __future__ import annotations

import os
import sys

_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_limits = None  # the global threadpoolctl limit, kept alive


def default_threads() -> int:
    try:
        return max(1, int(os.environ.get("RMP_THREADS", "1")))
    except ValueError:
        return 1


def set_env_defaults(n: int | None = None) -> None:
    """Before heavy imports: the pools' sizes for libraries not loaded yet (existing values kept).

    numba's own pool serves only ``parallel=True`` kernels, which the engine has none of:
    ``NUMBA_NUM_THREADS`` is set once, here, before numba loads, and never changed afterwards (numba
    refuses a changed value at its next compilation once its pool exists)."""
    n = default_threads() if n is None else int(n)
    for k in _ENV:
        os.environ.setdefault(k, str(n))
    if "numba" not in sys.modules:
        os.environ.setdefault("NUMBA_NUM_THREADS", str(n))


def apply(n: int) -> None:
    """Limit torch and BLAS/OpenMP to ``n`` threads now.

    On a small machine that another job shares, torch's default thread count makes the pools spin against
    each other. This limits, to ``n`` threads, torch's intra-op pool and the BLAS/OpenMP pools of numpy and
    scipy (threadpoolctl), and sets ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` and ``MKL_NUM_THREADS`` for
    libraries loaded later and for child processes (numba: :func:`set_env_defaults`). The ``rmp`` command
    calls it with the config key ``threads`` (default 1; e.g. ``rmp run threads=2``) before any stage runs;
    ``RMP_THREADS`` sets the default the command starts with. The engine's kernels themselves never start a
    thread: :func:`rmpcli.load_policy` runs on the calling thread whatever these settings are."""
    global _limits
    n = int(n)
    for k in _ENV:
        os.environ[k] = str(n)
    if "torch" in sys.modules:
        import torch

        if torch.get_num_threads() != n:
            torch.set_num_threads(n)
    try:
        from threadpoolctl import threadpool_limits

        _limits = threadpool_limits(limits=n)
    except ImportError:  # BLAS keeps the size OPENBLAS_NUM_THREADS gave it at load
        pass
