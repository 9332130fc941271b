"""``rmp bench loop``: the policy a user loads, called from a Python loop paced to wall-clock 1 kHz, from a
demonstration start, whole (``full``) or with the learned leaves at a lower rate (``split``).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rmpcli.policy import Policy


def paced_loop(policy: Policy, q0: np.ndarray, *, duration_s: float, rate_hz: float = 1000.0, variant: str = "full",
               learned_every: int = 20, pose: np.ndarray | None = None, wait: str = "spin") -> dict:
    """Run one variant from ``q0`` (7,) rad at rest, ``pose`` T_base_object (4, 4) m (None: the policy's
    current one); returns its statistics.

    Each tick waits for its deadline on a fixed grid — ``wait="spin"``: busy-waiting on ``time.perf_counter``
    (a real-time loop on its own core); ``"sleep"``: ``time.sleep`` until ~300 µs before it, then a spin (the
    core is free in between, the cache and clock cool down) — evaluates the policy on the current state and
    integrates it (semi-implicit Euler at the tick period: a kinematic robot, so the states are the ones the
    policy itself produces). Two variants:

    - ``full``: ``policy(q, qd)`` — the whole tree — every tick;
    - ``split``: the learned leaves' root RMP (``policy.root_rmp(q, qd, leaves=learned)``) every
      ``learned_every`` ticks (50 Hz) and held, the hand-designed leaves every tick, then
      ``policy.resolve(f, M)`` — as ``rmp simulate`` and the paper run it.

    Returns ticks, missed deadlines (the tick's work ended after the next tick's start), tick work time
    p50/p99/max (µs), and jitter: the tick's start past its deadline, p50/p99/max (µs).
    """
    period = 1.0 / rate_hz
    n = int(round(duration_s * rate_hz))
    learned = list(policy.learned_leaves)
    hand = [x for x in policy.leaf_names if x not in learned]
    q = np.array(q0, dtype=np.float64).reshape(7)
    qd = np.zeros(7)
    if pose is not None:
        policy.set_object_pose(pose)
    # warm every call the loop makes (kernels loaded, masks cached) before the clock starts
    fl, ml = policy.root_rmp(q, qd, leaves=learned)
    fh, mh = policy.root_rmp(q, qd, leaves=hand)
    policy.resolve(fl + fh, ml + mh)
    policy(q, qd)
    work = np.empty(n)
    late = np.empty(n)
    misses = 0
    t_tick = time.perf_counter() + 0.01
    for k in range(n):
        while True:
            now = time.perf_counter()
            rest = t_tick - now
            if rest <= 0:
                break
            if wait == "sleep" and rest > 3e-4:
                time.sleep(rest - 3e-4)
        start = time.perf_counter()
        if variant == "full":
            qdd = policy(q, qd)
        else:
            if k % learned_every == 0:
                fl, ml = policy.root_rmp(q, qd, leaves=learned)
            fh, mh = policy.root_rmp(q, qd, leaves=hand)
            qdd = policy.resolve(fl + fh, ml + mh)[0]
        qd = qd + period * qdd
        q = q + period * qd
        end = time.perf_counter()
        work[k] = end - start
        late[k] = start - t_tick
        if end > t_tick + period:
            misses += 1
        t_tick += period
    us, lus = work * 1e6, late * 1e6
    return {"variant": variant, "wait": wait, "ticks": n, "rate_hz": rate_hz, "missed": int(misses),
            "missed_frac": misses / n,
            "work_p50_us": float(np.percentile(us, 50)), "work_p99_us": float(np.percentile(us, 99)),
            "work_max_us": float(us.max()), "jitter_p50_us": float(np.percentile(lus, 50)),
            "jitter_p99_us": float(np.percentile(lus, 99)), "jitter_max_us": float(lus.max()),
            "final_q": q.tolist(), "finite": bool(np.isfinite(q).all())}


def run_loop_bench(policy_path: Path | None = None, *, duration_s: float = 60.0, rate_hz: float = 1000.0) -> dict:
    """Both variants on ``policy_path`` (a policy.h5; default the synthetic drawer-sized tree),
    from its first demonstration start (or the Panda's ready pose)."""
    import platform

    from rmpcli.bench.markdown import cpu_model
    from rmpcli.bench.synthetic import READY_Q, synthetic_policy

    if policy_path is not None:
        from rmpcli.io import read_artifact
        from rmpcli.policy import load_policy

        policy = load_policy(policy_path)
        starts = np.asarray(read_artifact(policy_path, "policy").data["start_q"])
        q0 = starts[0] if len(starts) else np.asarray(READY_Q)
    else:
        policy = synthetic_policy()
        q0 = np.asarray(READY_Q)
    policy(q0, np.zeros(7))  # load the compiled kernels before the clock starts
    res = {"meta": {"policy": str(policy_path) if policy_path else "synthetic", "cpu": cpu_model(),
                    "platform": platform.platform(), "python": platform.python_version(),
                    "duration_s": duration_s, "leaves": policy.leaf_names},
           "variants": [paced_loop(policy, q0, duration_s=duration_s, rate_hz=rate_hz, variant=v, wait=w)
                        for w in ("spin", "sleep") for v in ("full", "split")]}
    return res


def loop_markdown(res: dict) -> str:
    m = res["meta"]
    lines = ["", "## Real-time loop (`rmp bench loop`)", "",
             f"A Python loop paced to wall-clock {res['variants'][0]['rate_hz']:.0f} Hz for {m['duration_s']:.0f} s "
             f"per variant (spin, or sleep then spin, to each deadline on a fixed grid), policy {m['policy']}, "
             "integrating its own q̈ (kinematic robot). full = `policy(q, qd)` every tick; split = learned "
             "leaves at 50 Hz held + hand-designed leaves every tick + `policy.resolve`.", "",
             "| wait | variant | ticks | missed deadlines | work p50 (µs) | p99 (µs) | max (µs) | jitter p50 (µs) | "
             "p99 (µs) | max (µs) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for v in res["variants"]:
        lines.append(f"| {v['wait']} | {v['variant']} | {v['ticks']} | "
                     f"{v['missed']} ({100 * v['missed_frac']:.3f} %) | "
                     f"{v['work_p50_us']:.1f} | {v['work_p99_us']:.1f} | {v['work_max_us']:.0f} | "
                     f"{v['jitter_p50_us']:.1f} | {v['jitter_p99_us']:.1f} | {v['jitter_max_us']:.0f} |")
    lines.append("")
    return "\n".join(lines)
