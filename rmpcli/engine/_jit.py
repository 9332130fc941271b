"""The one JIT configuration of the engine (numba).

Every kernel is compiled with ``cache=True``, ``nogil=True`` and numpy's error model (a division
by zero gives inf/NaN, as in numpy, instead of raising). ``fastjit`` additionally lets LLVM
reassociate sums and contract multiply-adds (``fastmath={"reassoc", "contract"}``): used only by
the dense inner loops (the metric network's dot products), whose results then differ from a
strict left-to-right sum by rounding only. No kernel assumes finite inputs (``nnan``/``ninf`` stay
off), so NaN and inf propagate as in numpy.

Cache. numba keys a cached kernel on its own source file only, so a kernel calling into another
engine file would keep stale machine code after that file changed. The cache folder is therefore
named by a hash of every engine source file: ``$NUMBA_CACHE_DIR`` (or ``~/.cache/rmpcli``, or the
system temp folder where that is not writable) ``/numba-<hash>``. A first process compiles the
kernels (~20-40 s on 2 cores); later ones load them in well under a second.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path


def _cache_dir() -> str:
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
