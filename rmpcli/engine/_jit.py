"""The one JIT configuration of the engine: ``njit`` (``cache``, ``nogil``, numpy's error model: x/0 gives inf/NaN; no
``nnan``/``ninf``, so NaN and inf propagate) and ``fastjit``, which adds ``fastmath={"reassoc", "contract"}`` for the
dense inner loops only (the metric network's dot products: rounding differences only). Cache folder: :func:`_cache_dir`.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path


def _cache_dir() -> str:
    """The numba cache folder, created and writable, or "" (no cache) if none is.

    numba keys a cached kernel on its own source file only, so a kernel calling into another engine file would keep
    stale machine code after that file changed. The folder is therefore named by a hash of every engine source file:
    ``$NUMBA_CACHE_DIR`` (or ``~/.cache/rmpcli``, or the system temp folder where that is not writable)
    ``/numba-<hash>``. A first process compiles the kernels (docs/benchmarks/performance.md); later ones load them.
    """
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for f in sorted(here.glob("*.py")):
        digest.update(f.name.encode())
        digest.update(f.read_bytes())
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "rmpcli")
    for root in (base, os.path.join(tempfile.gettempdir(), "rmpcli-numba")):
        path = os.path.join(root, f"numba-{digest.hexdigest()[:16]}")
        try:
            os.makedirs(path, exist_ok=True)
            probe = os.path.join(path, ".write-test")
            with open(probe, "w") as fh:
                fh.write("")
            os.remove(probe)
            return path
        except OSError:
            continue
    return ""


_DIR = _cache_dir()

import numba  # noqa: E402  (after the cache folder is chosen)

if _DIR:
    numba.config.CACHE_DIR = _DIR  # type: ignore[attr-defined]

njit = numba.njit(cache=bool(_DIR), nogil=True, error_model="numpy")
fastjit = numba.njit(cache=bool(_DIR), nogil=True, error_model="numpy", fastmath={"reassoc", "contract"})
