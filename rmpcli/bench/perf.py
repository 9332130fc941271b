"""Latency and throughput of the policy a user loads (:func:`rmpcli.load_policy`), and pipeline timings."""

from __future__ import annotations

import gc
import json
import multiprocessing as mp
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rmpcli.bench.markdown import cpu_model

if TYPE_CHECKING:
    from multiprocessing.synchronize import Event

    from rmpcli.policy import Policy
    from rmpcli.robots.panda import PandaModel


def _states(model: PandaModel, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = model.lower, model.upper
    return lo + (hi - lo) * rng.uniform(size=(n, 7)), rng.normal(0.0, 0.5, size=(n, 7))


def _latency(fn: Callable[..., Any], args: list, n_calls: int, warmup: int) -> dict:
    """p50/p99/max/mean (µs) of ``fn(*args[i % len(args)])`` over ``n_calls`` calls."""
    for i in range(warmup):
        fn(*args[i % len(args)])
    times = np.empty(n_calls)
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for i in range(n_calls):
            a = args[i % len(args)]
            t0 = time.perf_counter()
            fn(*a)
            times[i] = time.perf_counter() - t0
    finally:
        if gc_was:
            gc.enable()
    us = times * 1e6
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)),
            "max_us": float(us.max()), "mean_us": float(us.mean()), "n_calls": int(n_calls)}


def _throughput(fn: Callable[..., Any], q: np.ndarray, qd: np.ndarray, reps: int) -> dict:
    """Evaluations/s at batch len(q): batch size / median wall time of ``reps`` calls."""
    fn(q, qd)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn(q, qd)
        times.append(time.perf_counter() - t0)
    med = float(np.median(times))
    return {"batch": int(len(q)), "evals_per_s": len(q) / med, "median_call_ms": med * 1e3,
            "best_call_ms": float(min(times)) * 1e3, "reps": int(reps)}


def _spin(stop: Event) -> None:  # a CPU-bound neighbour (pure Python, holds its own core)
    x = 0
    while not stop.is_set():
        x = (x * 1103515245 + 12345) % 2147483648


class Busy:
    """``with Busy(n):`` runs n CPU-bound processes (a loaded machine) for the block's duration."""

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self._procs: list = []

    def __enter__(self) -> Busy:
        ctx = mp.get_context("spawn")
        self._stop = ctx.Event()
        self._procs = [ctx.Process(target=_spin, args=(self._stop,), daemon=True) for _ in range(self.n)]
        for p in self._procs:
            p.start()
        time.sleep(0.5 if self.n else 0.0)
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        for p in self._procs:
            p.join(5)
            if p.is_alive():
                p.terminate()


def _measure(policy: Policy, q1: np.ndarray, qd1: np.ndarray, qb: np.ndarray, qdb: np.ndarray, n_calls: int) -> dict:
    """Per input type: the latency at batch 1, calling on the rows of ``q1``, ``qd1`` (N, 7) rad, rad/s in
    turn, and the throughput at the batch ``qb``, ``qdb`` (B, 7)."""
    import torch

    torch.set_num_threads(1)
    warm = min(200, n_calls)
    nq = [(q1[i].copy(), qd1[i].copy()) for i in range(len(q1))]
    nq32 = [(a.astype(np.float32), b.astype(np.float32)) for a, b in nq]
    tq = [(torch.from_numpy(a), torch.from_numpy(b)) for a, b in nq]
    lat = {"numpy_float64": _latency(policy, nq, n_calls, warm),
           "numpy_float32": _latency(policy, nq32, n_calls, warm),
           "torch_float64": _latency(policy, tq, n_calls, warm)}
    thr = {"numpy_float64": _throughput(policy, qb, qdb, 20),
           "numpy_float32": _throughput(policy, qb.astype(np.float32), qdb.astype(np.float32), 20)}
    return {"latency_batch1": lat, "throughput": thr}


def run_perf_bench(out_md: Path, policy_path: str | Path | None = None, *, n_calls: int = 20000,
                   batch: int = 1000, busy: int = 2, seed: int = 0) -> dict:
    """Time ``policy(q, qd)``; writes ``out_md`` and its ``.json``.

    Times ``policy(q, qd)`` — the documented API, numpy and torch in, float64 and float32 — at batch 1
    (per-call latency p50/p99 over ``n_calls`` calls after a warm-up, each timed with ``time.perf_counter``,
    the garbage collector paused) and its throughput (evaluations/s) at batch ``batch``, once on an idle
    machine and once while ``busy`` other CPU-bound processes run (a pure-Python spin loop each). States: q
    uniform within the joint limits, q̇ ~ N(0, 0.5) rad/s, the policy's default object pose. It writes a
    Markdown table to ``out_md`` and the same numbers as JSON beside it. The policy is ``policy_path`` (a
    ``policy.h5``) or, without one, the drawer-sized :func:`rmpcli.bench.synthetic.synthetic_policy`.
    """
    from rmpcli.bench.synthetic import synthetic_policy
    from rmpcli.policy import load_policy

    out_md = Path(out_md)
    t0 = time.perf_counter()
    policy = load_policy(policy_path) if policy_path is not None else synthetic_policy(seed=seed)
    rng = np.random.default_rng(seed)
    q1, qd1 = _states(policy.model, 64, rng)
    policy(q1[0], qd1[0])  # compile / load the kernels
    load_s = time.perf_counter() - t0
    qb, qdb = _states(policy.model, batch, rng)
    sets = {"uniform": (q1, qd1, qb, qdb)}
    ro = _rollout_states(policy_path, batch, rng)
    if ro is not None:
        sets["rollouts"] = (ro[0][:64], ro[1][:64], ro[0], ro[1])
    runs = {f"idle, {k} states": _measure(policy, *v, n_calls) for k, v in sets.items()}
    if busy:
        with Busy(busy):
            runs.update({f"busy ({busy} other processes), {k} states": _measure(policy, *v, n_calls)
                         for k, v in sets.items()})
    meta = {"input_checks": _guard_cost(policy, q1[0], qd1[0]),
            "machine": platform.processor() or platform.machine(), "cpu": cpu_model(), "platform": platform.platform(),
            "python": platform.python_version(), "numpy": np.__version__, "numba": _version("numba"),
            "policy": str(policy_path) if policy_path else "synthetic", "leaves": policy.leaf_names,
            "seed": seed, "load_and_first_call_s": load_s, "busy_processes": busy, "n_calls": n_calls}
    return {"meta": meta, "runs": runs}


def _guard_cost(policy: Policy, q: np.ndarray, qd: np.ndarray, n: int = 20000) -> dict:
    """µs (p50, p99) of the policy call's own checks on one state (rmpcli.engine.guards): the input
    states (NaN, inf, limits), the output q̈, and an object pose (rigid transform)."""
    from rmpcli.engine.guards import check_poses, check_states, first_not_finite

    Q, QD, T = q[None].copy(), qd[None].copy(), np.eye(4)[None].copy()
    lo, hi, margin = policy.model.lower, policy.model.upper, policy.limit_margin
    out = {}
    for name, f in (("states", lambda: check_states(Q, QD, lo, hi, margin)), ("output", lambda: first_not_finite(Q)),
                    ("pose", lambda: check_poses(T, 1e-6))):
        f()
        ts = np.empty(n)
        for i in range(n):
            t0 = time.perf_counter()
            f()
            ts[i] = time.perf_counter() - t0
        out[name] = {"p50_us": float(np.percentile(ts, 50) * 1e6), "p99_us": float(np.percentile(ts, 99) * 1e6)}
    return out


_MARKER = "<!-- hand-written notes below this line are kept when the bench reruns -->"


def write_performance(out_md: Path, **parts: dict | None) -> dict:
    """Merge ``parts`` (perf=..., pipeline=..., loop=...) into ``out_md``'s JSON and rewrite the
    Markdown from every part present, keeping the hand-written tail below the marker."""
    out_md = Path(out_md)
    js = out_md.with_suffix(".json")
    try:
        data = json.loads(js.read_text())
        if "perf" not in data and "pipeline" not in data and "loop" not in data:
            data = {}
    except (OSError, ValueError):
        data = {}
    data.update({k: v for k, v in parts.items() if v is not None})
    tail = ""
    if out_md.exists() and _MARKER in out_md.read_text():
        tail = out_md.read_text().split(_MARKER, 1)[1]
    from rmpcli.bench.loop import loop_markdown

    text = ""
    if "perf" in data:
        text += markdown(data["perf"])
    if "pipeline" in data:
        text += pipeline_markdown(data["pipeline"])
    if "loop" in data:
        text += loop_markdown(data["loop"])
    out_md.parent.mkdir(parents=True, exist_ok=True)
    js.write_text(json.dumps(data, indent=1))
    out_md.write_text(text + "\n" + _MARKER + (tail or "\n"))
    return data


def _rollout_states(policy_path: str | Path | None, n: int,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray] | None:
    """n (q, q̇) samples along the run's own rollouts (``06_simulate/rollouts.h5`` beside the policy),
    shuffled: the states the policy meets in use (near the demonstrations, where more potential
    centres are within reach than at uniform random states)."""
    if policy_path is None:
        return None
    path = Path(policy_path).parent.parent / "06_simulate" / "rollouts.h5"
    if not path.exists():
        return None
    from rmpcli.io import read_artifact

    art = read_artifact(path, "rollouts")
    q = np.asarray(art.data["q"]).reshape(-1, 7)
    qd = np.asarray(art.data["qd"]).reshape(-1, 7)
    ok = np.isfinite(q).all(1) & np.isfinite(qd).all(1)
    idx = rng.permutation(np.flatnonzero(ok))[:n]
    return np.ascontiguousarray(q[idx]), np.ascontiguousarray(qd[idx])


def _version(mod: str) -> str | None:
    try:
        return __import__(mod).__version__
    except ImportError:
        return None


def markdown(result: dict) -> str:
    m = result["meta"]
    names = {"numpy_float64": "numpy in/out, float64", "numpy_float32": "numpy in/out, float32",
             "torch_float64": "torch in/out, float64"}
    lines = [
        "# Policy evaluation speed: `rmpcli.load_policy(path)(q, qd)`",
        "",
        f"Policy: {m['policy']} ({len(m['leaves'])} leaves: {', '.join(m['leaves'])}).",
        f"Machine: {m['machine']}, {m.get('cpu') or 'unknown CPU'} ({m['platform']}), Python {m['python']}, "
        f"numpy {m['numpy']}, numba {m['numba']}; the call runs on the calling thread only.",
        "States: 'uniform' = q uniform within the joint limits, q̇ ~ N(0, 0.5) rad/s; 'rollouts' = samples "
        "of the run's own rollouts (the states met in use, near the demonstrations). Latency per call of q (7,), "
        "q̇ (7,) after a warm-up (`time.perf_counter`, GC paused); 'busy' = while "
        f"{m['busy_processes']} other CPU-bound processes run on the 2 cores.",
        "",
        "| machine, states | input | batch-1 p50 (µs) | p99 (µs) | max (µs) | batch-1000 evaluations/s |",
        "|---|---|---|---|---|---|",
    ]
    for run, r in result["runs"].items():
        lat, thr = r["latency_batch1"], r["throughput"]
        for k, label in names.items():
            t = f"{thr[k]['evals_per_s']:,.0f}" if k in thr else "—"
            lines.append(f"| {run} | {label} | {lat[k]['p50_us']:.1f} | {lat[k]['p99_us']:.1f} | "
                         f"{lat[k]['max_us']:.0f} | {t} |")
    g = m.get("input_checks")
    if g:
        lines += ["", "The call's own checks (NaN, inf, q within the limits ± 0.1 rad on the way in, q̈ finite on the "
                  "way out; a pose given with the call: a rigid transform), included in the times above: "
                  + ", ".join(f"{k} p50 {v['p50_us']:.2f} µs, p99 {v['p99_us']:.2f} µs" for k, v in g.items()) + "."]
    lines.append("")
    return "\n".join(lines)


def pipeline_timings(run_dir: Path, n_batch: int = 1000, n_steps: int = 2000) -> dict:
    """The whole ``rmp run task=drawer_closing`` (full profile) timed stage by stage into
    ``run_dir``, the fit times per subtask from its artifacts, ``rmp simulate``'s wall time per
    simulated second, and a batched study: ``n_batch`` perturbed starts × ``n_steps`` steps of
    1 ms without PyBullet (learned leaves at 50 Hz)."""
    from rmpcli.config.compose import compose, quoted
    from rmpcli.engine.robot_rollout import RolloutSettings, rollout_robot
    from rmpcli.io import read_artifact
    from rmpcli.policy import load_policy
    from rmpcli.sim.starts import robot_starts
    from rmpcli.stages.common import stage_path
    from rmpcli.stages.runner import run_stage
    from rmpcli.stages.table import ORDER

    cfg = compose(["task=drawer_closing", f"run_dir={quoted(run_dir)}"])
    times = {}

    t_all = time.perf_counter()
    for stage in ORDER:
        t0 = time.perf_counter()
        run_stage(stage, cfg, force=True)
        times[stage] = time.perf_counter() - t0
    total = time.perf_counter() - t_all
    pot = read_artifact(stage_path(cfg, "fit_potential"), "potential").attrs["fit"]
    met = read_artifact(stage_path(cfg, "fit_metric"), "metric").attrs["fit"]
    ro = read_artifact(stage_path(cfg, "simulate"), "rollouts")
    simulated = float(np.max(ro.data["stop_time"]))
    policy = load_policy(stage_path(cfg, "build_tree"))
    pol = read_artifact(stage_path(cfg, "build_tree"), "policy")
    model = policy.model
    sc = cfg.simulate
    from types import SimpleNamespace

    batch_sc = SimpleNamespace(starts="perturbed", n_perturbed=n_batch, perturbation=0.1, max_starts=None,
                               horizon_factor=sc.horizon_factor, start_q=[])
    q0, idx, _ = robot_starts(batch_sc, np.asarray(pol.data["start_q"]), np.asarray(ro.data["horizon"]) * 0 + 1.0,
                              model.lower, model.upper, 0)
    poses = np.asarray(pol.data["object_poses"])[idx]
    t0 = time.perf_counter()
    big = rollout_robot(policy, q0, poses, np.full(len(q0), n_steps * 1e-3),
                        RolloutSettings(dt=1e-3, learned_every=20, check_every=10, record_every=100))
    batch_s = time.perf_counter() - t0
    return {"stages_s": times, "total_s": total,
            "fit_potential_qp_s": {s: v["solve_time_s"] for s, v in pot.items()},
            "fit_potential_stage_s": {s: v.get("stage_time_s", float("nan")) for s, v in pot.items()},
            "fit_metric_s": {s: v["train_time_s"] for s, v in met.items()},
            "simulate_s_per_simulated_s": times["simulate"] / simulated, "simulated_s": simulated,
            "n_rollouts": int(len(ro.data["stop_reason"])),
            "batch": {"starts": int(len(q0)), "steps": n_steps, "wall_s": batch_s,
                      "stop_reasons": {r: big.stop_reason.count(r) for r in set(big.stop_reason)}}}


def pipeline_markdown(p: dict) -> str:
    st = p["stages_s"]
    lines = ["", "## The drawer pipeline (full profile, `rmp run task=drawer_closing`)", "",
             "| stage | " + " | ".join(st) + " | total |", "|" + "---|" * (len(st) + 2),
             "| wall (s) | " + " | ".join(f"{v:.2f}" for v in st.values()) + f" | {p['total_s']:.1f} |", "",
             "Per subtask: fit-potential QP " + ", ".join(f"{s} {v * 1e3:.0f} ms" for s, v in
                                                         p["fit_potential_qp_s"].items())
             + " for the QP alone; the whole stage per subtask (QP + the certificate's stationary-point search) "
             + ", ".join(f"{s} {v:.2f} s" for s, v in p["fit_potential_stage_s"].items()) + "; fit-metric "
             + ", ".join(f"{s} {v:.2f} s" for s, v in p["fit_metric_s"].items())
             + " (1000 full-batch Adam updates on the 1200 demo points, paper: 15.76 s).", "",
             f"`rmp simulate`: {p['simulate_s_per_simulated_s']:.2f} s of wall time per simulated second "
             f"({p['n_rollouts']} rollouts in one batch at 1 kHz, PyBullet checks at 100 Hz; "
             f"{p['simulated_s']:.1f} s simulated).", "",
             f"Batched study without PyBullet: {p['batch']['starts']} perturbed starts × {p['batch']['steps']} steps "
             f"of 1 ms in {p['batch']['wall_s']:.1f} s (learned leaves at 50 Hz; stop reasons "
             f"{p['batch']['stop_reasons']}).", ""]
    return "\n".join(lines)
