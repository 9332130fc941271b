"""The policy a user loads runs on the calling thread only, even where BLAS may use more.

The learned metrics of a block of states are matrix products through BLAS (numba's ``np.dot``,
scipy's OpenBLAS); the engine cuts the blocks so that every product stays below OpenBLAS's
one-thread size. Checked here by the CPU time each thread of the process spends during calls
with the BLAS pools allowed two threads: every tick must land on the calling thread.
"""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from rmpcli.bench.synthetic import READY_Q, synthetic_policy

threadpoolctl = pytest.importorskip("threadpoolctl")


def _cpu_ticks() -> dict[int, int]:
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended meanwhile
            continue
        out[int(tid)] = int(fields[11]) + int(fields[12])  # utime + stime, clock ticks
    return out


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux /proc")
@pytest.mark.parametrize("hidden", [(128, 64), (256, 256)])
def test_a_large_batch_runs_on_the_calling_thread(hidden):
    policy = synthetic_policy(hidden=hidden)
    rng = np.random.default_rng(0)
    q = np.asarray(READY_Q) + rng.normal(0, 0.2, (2000, 7))
    qd = rng.normal(0, 0.5, (2000, 7))
    policy(q[:20], qd[:20])  # compile
    me = threading.get_native_id()
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        # the check means something only where a pool could run a thread beside the caller
        if max(i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas") < 2:
            pytest.skip("BLAS here runs one thread whatever it is allowed")
        _quiet()  # a pool that just grew spins its new threads for a while before they sleep
        before = _cpu_ticks()
        for _ in range(10):
            policy(q, qd)
        after = _cpu_ticks()
        x = rng.normal(size=(1500, 1500))
        x @ x  # the control: a product this large does run on a BLAS worker thread
        control = _cpu_ticks()
    others = {t: after[t] - before.get(t, 0) for t in after if t != me and after[t] - before.get(t, 0) > 0}
    assert after[me] - before[me] >= 10  # the calls did work that the clock saw (≥ 0.1 s)
    assert not others, f"threads other than the caller ran during the calls: {others} ticks"
    assert any(control[t] - after.get(t, 0) > 0 for t in control if t != me), "the control saw no worker thread"


def _quiet(timeout: float = 5.0) -> None:
    """Wait until no thread but the caller gains CPU time for 0.3 s."""
    me = threading.get_native_id()
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        a = _cpu_ticks()
        time.sleep(0.3)
        b = _cpu_ticks()
        if not any(b[t] - a.get(t, 0) for t in b if t != me):
            return
