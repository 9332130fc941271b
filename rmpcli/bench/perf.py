"""Latency and throughput of the compiled policy: the torch path vs :class:`rmpcli.rmp.fast.FastPolicy`.

:func:`run_perf_bench` times ``Policy.tree.evaluate(q, qd)`` (torch, float64) and
``FastPolicy.evaluate(q, qd)`` (numpy, float64 and float32) on one thread
(``torch.set_num_threads(1)``, BLAS limited to one thread through threadpoolctl when it is
installed): per-call latency p50/p99 at batch 1 (``n_calls`` calls after a warm-up, each timed
with ``time.perf_counter``, the garbage collector paused) and throughput (evaluations/s) at batch
``batch``. States: q uniform within the joint limits, q̇ ~ N(0, 0.5) rad/s, the policy's default
object pose. It writes a Markdown table to ``out_md`` and the same numbers as JSON beside it.

The policy is ``policy_path`` (a ``policy.h5``) or, without one, :func:`synthetic_policy`: the
drawer-sized tree built without a run folder (3 learned leaves with 200 centres each and the
default 128-64 Cholesky metric, 7 joint limits, 1 cylinder obstacle against the 13 collision
spheres, damping), with randomly initialised but realistic arrays (the numbers depend on the
tree's size, not on its fitted values).
"""

from __future__ import annotations

import contextlib
import gc
import json
import platform
import time
from pathlib import Path

import numpy as np
import torch

#: nominal Panda configuration (rad), the "ready" pose the synthetic object is placed around
READY_Q = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
#: the drawer_obstacle tree's pole (base frame, m)
POLE = {"shape": "cylinder", "center": [0.70, -0.15, 0.25], "axis": [1.0, 0.0, 0.0], "radius": 0.04,
        "half_length": 0.10}


def synthetic_learned_parts(start: np.ndarray, *, n_centers: int = 200, metric: bool = True,
                            hidden: tuple[int, ...] = (128, 64), sigma: float = 0.01, eta: float = 100.0,
                            seed: int = 0, metric_gain: float = 10.0, goal_shift=(0.0, 0.0, 0.0)):
    """One learned leaf's arrays (:class:`rmpcli.policy.LearnedParts`) without a fit.

    Centres (T, 3) m along a bent curve from ``start`` (3,) m (subtask frame) to the goal at the
    origin; biases (T,) the remaining path length (monotone, 0 at the goal); a small random tilt;
    gain = 10 /s · 0.1 m/s, damping 10 /s. ``metric``: a randomly initialised
    :class:`~rmpcli.learn.metric.CholeskyMetric` (``hidden`` layers, normalised to the centres),
    its last layer scaled by ``metric_gain`` so that M(x) is far from the identity; else None
    (identity metric).
    """
    from rmpcli.learn.metric import CholeskyMetric, metric_to_arrays
    from rmpcli.policy import LearnedParts

    rng = np.random.default_rng(seed)
    start = np.asarray(start, dtype=np.float64)
    s = np.linspace(0.0, 1.0, n_centers)[:, None]
    bend = np.cross(start, [0.0, 0.0, 1.0]) + 1e-3
    bend = 0.3 * np.linalg.norm(start) * bend / np.linalg.norm(bend)
    centers = (1.0 - s) * start + np.sin(np.pi * s) * bend  # (T, 3), ends at the origin
    seg = np.linalg.norm(np.diff(centers, axis=0), axis=1)
    biases = np.r_[np.cumsum(seg[::-1])[::-1], 0.0]  # (T,) remaining length, m
    tilt = 1e-3 * rng.normal(size=3)
    arch: dict = {"type": "identity"}
    arrays = None
    if metric:
        torch.manual_seed(seed)
        shift = centers.mean(0)
        model = CholeskyMetric(3, hidden, 1e-3, shift, float(np.abs(centers - shift).max()))
        with torch.no_grad():
            model.layers[-1].weight.mul_(metric_gain)
        arch, arrays = model.architecture(), metric_to_arrays(model)
    return LearnedParts(centers=centers, biases=biases, tilt=tilt, sigma=sigma, eta=eta, metric_arch=arch,
                        metric_arrays=arrays, gain=1.0, damping=10.0, goal_shift=np.asarray(goal_shift, float))


def synthetic_policy(*, n_centers: int = 200, hidden: tuple[int, ...] = (128, 64), obstacles: dict | None = None,
                     extra_leaves: dict | None = None, identity_metric: tuple[str, ...] = (), seed: int = 0):
    """The drawer-sized policy (:func:`rmpcli.policy.build_policy`) without a run folder.

    Leaves: learned ``gripper``, ``finger_left``, ``finger_right`` (names in ``identity_metric``
    get M = I), ``joint_limits``, one ``collision`` leaf per obstacle (default: the drawer pole
    cylinder; ``obstacles`` name -> spec replaces it), ``damping``, plus ``extra_leaves`` (spec
    entries). The default object pose places each control point at the start of its curve at
    the Panda's ready pose (object frame rotated 30° about z).
    """
    from rmpcli.policy import build_policy, validate_tree_spec
    from rmpcli.robots.panda import PandaModel

    model = PandaModel.from_config({})
    obstacles = {"pole": POLE} if obstacles is None else obstacles
    names = ["gripper", "finger_left", "finger_right"]
    leaves: dict = {n: {"type": "learned", "subtask": n, "damping": 10.0} for n in names}
    leaves["joint_limits"] = {"type": "joint_limit", "active_distance": 0.2, "weight": 1.0, "gain": 1.0,
                              "damping": 10.0}
    for oname in obstacles:
        leaves[f"avoid_{oname}"] = {"type": "collision", "obstacle": oname, "active_distance": 0.1}
    leaves.update(extra_leaves or {})
    leaves["damping"] = {"type": "damping", "gain": 1.0, "weight": 0.01}
    spec = validate_tree_spec({"name": "synthetic", "leaves": leaves, "obstacles": obstacles},
                              control_points=model.point_names[: model.n_control_points], n_spheres=model.n_spheres,
                              subtasks=names)
    # object pose: rotation 30° about z; the gripper's subtask point at the ready pose = its start
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    with torch.no_grad():
        xt, _, _ = model.forward(torch.tensor([READY_Q], dtype=torch.float64))
    x = xt[0].numpy()  # (P, 3) m
    start = np.array([0.12, -0.08, 0.10])
    shift = np.array([0.0, 0.0, 0.05])
    t = x[0] - R @ (start + shift)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = R, t
    learned = {}
    for i, n in enumerate(names):
        start_i = R.T @ (x[i] - t) - shift  # each control point starts at its own curve's start
        learned[n] = synthetic_learned_parts(start_i, n_centers=n_centers, hidden=hidden, seed=seed + i,
                                             metric=n not in identity_metric, goal_shift=shift)
    return build_policy(spec, model, learned, pose)


def _states(model, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = model.lower.numpy().astype(np.float64), model.upper.numpy().astype(np.float64)
    return lo + (hi - lo) * rng.uniform(size=(n, 7)), rng.normal(0.0, 0.5, size=(n, 7))


def _latency(fn, args: list, n_calls: int, warmup: int) -> dict:
    """p50/p99/mean (ms) of ``fn(*args[i % len(args)])`` over ``n_calls`` calls."""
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
    ms = times * 1e3
    return {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)),
            "mean_ms": float(ms.mean()), "n_calls": int(n_calls)}


def _throughput(fn, q, qd, reps: int) -> dict:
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


def _agreement(tree, fast64, fast32, q: np.ndarray, qd: np.ndarray) -> dict:
    """max |Δq̈| (rad/s²) of the fast paths against the torch path on the states q, q̇ (S, 7).

    float64: over all states, and over those whose root metric is well-conditioned enough for
    the solve to be defined to 1e-6 (cond(M)·|q̈| < 1e9). float32: relative error
    |Δq̈|∞ / (1 + |q̈|∞) over the states with cond(M) < 1e4 (float32 resolves an ill-conditioned
    metric only to ~cond·6e-8).
    """
    with torch.no_grad():
        qt, qdt = torch.as_tensor(q), torch.as_tensor(qd)
        ref = tree.evaluate(qt, qdt).numpy()
        _, M = tree.root_rmp(qt, qdt)
    cond = np.linalg.cond(M.numpy())
    mag = np.abs(ref).max(1)
    e64 = np.abs(fast64.evaluate(q, qd) - ref).max(1)
    e32 = np.abs(fast32.evaluate(q, qd) - ref).max(1) / (1.0 + mag)
    well64, well32 = cond * mag < 1e9, cond < 1e4
    return {"n_states": int(len(q)), "max_abs_qdd": float(mag.max()), "max_cond": float(cond.max()),
            "fast_float64_max_abs": float(e64.max()),
            "fast_float64_max_abs_well_conditioned": float(e64[well64].max()) if well64.any() else None,
            "n_well_conditioned_float64": int(well64.sum()),
            "fast_float32_max_rel_well_conditioned": float(e32[well32].max()) if well32.any() else None,
            "n_well_conditioned_float32": int(well32.sum())}


def _blas_one_thread():
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # BLAS keeps its own thread count (see meta.blas_threads)
        return contextlib.nullcontext()
    return threadpool_limits(1)


def run_perf_bench(out_md: Path, policy_path: str | Path | None = None, *, n_calls: int = 2000,
                   batch: int = 1000, seed: int = 0) -> dict:
    """Time the torch and fast paths (see the module doc); writes ``out_md`` and its ``.json``.

    Returns the JSON dict: ``meta`` (machine, versions, threads, policy), ``latency_batch1``
    {torch, fast_float64, fast_float32: p50_ms, p99_ms, mean_ms, n_calls}, ``throughput``
    {same keys: batch, evals_per_s, median_call_ms, best_call_ms, reps} and ``agreement``
    (the fast paths against torch on the batch-1 states, see :func:`_agreement`).
    """
    from rmpcli.policy import load_policy
    from rmpcli.rmp.fast import FastPolicy

    out_md = Path(out_md)
    threads_before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        policy = load_policy(policy_path) if policy_path is not None else synthetic_policy(seed=seed)
        fast64 = FastPolicy.from_policy(policy, np.float64)
        fast32 = FastPolicy.from_policy(policy, np.float32)
        rng = np.random.default_rng(seed)
        q1, qd1 = _states(policy.model, 64, rng)
        qb, qdb = _states(policy.model, batch, rng)
        tq = [(torch.as_tensor(q1[i : i + 1]), torch.as_tensor(qd1[i : i + 1])) for i in range(len(q1))]
        nq = [(q1[i : i + 1].copy(), qd1[i : i + 1].copy()) for i in range(len(q1))]
        tree = policy.tree

        def torch_eval(q, qd):
            with torch.no_grad():
                return tree.evaluate(q, qd)

        with _blas_one_thread():
            agreement = _agreement(tree, fast64, fast32, q1, qd1)
            warm = min(200, n_calls)
            lat = {"torch": _latency(torch_eval, tq, n_calls, warm),
                   "fast_float64": _latency(fast64.evaluate, nq, n_calls, warm),
                   "fast_float32": _latency(fast32.evaluate, nq, n_calls, warm)}
            tqb, tqdb = torch.as_tensor(qb), torch.as_tensor(qdb)
            thr = {"torch": _throughput(torch_eval, tqb, tqdb, 5),
                   "fast_float64": _throughput(fast64.evaluate, qb, qdb, 20),
                   "fast_float32": _throughput(fast32.evaluate, qb.astype(np.float32), qdb.astype(np.float32), 20)}
            blas = _blas_threads()
    finally:
        torch.set_num_threads(threads_before)
    leaves = {n: type(policy.tree.leaf(n)).__name__ for n in policy.tree.leaf_names}
    meta = {"machine": platform.processor() or platform.machine(), "cpu": _cpu_model(), "platform": platform.platform(),
            "python": platform.python_version(), "numpy": np.__version__, "torch": torch.__version__,
            "torch_threads": 1, "blas_threads": blas, "policy": str(policy_path) if policy_path else "synthetic",
            "leaves": leaves, "seed": seed}
    result = {"meta": meta, "latency_batch1": lat, "throughput": thr, "agreement": agreement}
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.with_suffix(".json").write_text(json.dumps(result, indent=1))
    out_md.write_text(markdown(result))
    return result


def _cpu_model() -> str | None:
    """The CPU's model name from /proc/cpuinfo (Linux), else None."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def _blas_threads() -> int | None:
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return None
    info = [i.get("num_threads") for i in threadpool_info() if i.get("user_api") == "blas"]
    return int(max(info)) if info else None


def _fmt(v: float | None) -> str:
    return "—" if v is None else f"{v:.2e}"


def markdown(result: dict) -> str:
    m, lat, thr, ag = result["meta"], result["latency_batch1"], result["throughput"], result["agreement"]
    names = {"torch": "torch (`Policy.tree.evaluate`, float64)", "fast_float64": "numpy `FastPolicy`, float64",
             "fast_float32": "numpy `FastPolicy`, float32"}
    base = lat["torch"]["p50_ms"]
    lines = [
        "# Policy evaluation speed: torch path vs FastPolicy",
        "",
        f"Policy: {m['policy']} ({len(m['leaves'])} leaves: {', '.join(m['leaves'])}).",
        f"Machine: {m['machine']}, {m.get('cpu') or 'unknown CPU'} ({m['platform']}), Python {m['python']}, "
        f"numpy {m['numpy']}, torch {m['torch']}, {m['torch_threads']} torch thread, BLAS threads {m['blas_threads']}.",
        "States: q uniform within the joint limits, q̇ ~ N(0, 0.5) rad/s; latency over "
        f"{lat['torch']['n_calls']} calls after a warm-up (`time.perf_counter`, GC paused).",
        "",
        "| path | batch-1 p50 (ms) | batch-1 p99 (ms) | speed-up (p50) | "
        f"batch-{thr['torch']['batch']} evaluations/s |",
        "|---|---|---|---|---|",
    ]
    for k, label in names.items():
        lines.append(f"| {label} | {lat[k]['p50_ms']:.3f} | {lat[k]['p99_ms']:.3f} | {base / lat[k]['p50_ms']:.1f}× | "
                     f"{thr[k]['evals_per_s']:,.0f} |")
    lines += ["", f"Agreement with the torch path on the {ag['n_states']} latency states (max |q̈| "
              f"{ag['max_abs_qdd']:.3g} rad/s², max cond(M) {ag['max_cond']:.2g}): float64 max |Δq̈| "
              f"{ag['fast_float64_max_abs']:.2e} rad/s² ({_fmt(ag['fast_float64_max_abs_well_conditioned'])} on the "
              f"{ag['n_well_conditioned_float64']} states with cond(M)·|q̈| < 1e9, where the solve is defined to "
              f"1e-6); float32 max relative error {_fmt(ag['fast_float32_max_rel_well_conditioned'])} on the "
              f"{ag['n_well_conditioned_float32']} states with cond(M) < 1e4.", ""]
    return "\n".join(lines)


def pipeline_timings(run_dir: Path, n_batch: int = 1000, n_steps: int = 2000) -> dict:
    """The whole ``rmp run task=drawer_closing`` (full profile) timed stage by stage into
    ``run_dir``, the fit times per subtask from its artifacts, ``rmp simulate``'s wall time per
    simulated second, and a batched study: ``n_batch`` perturbed starts × ``n_steps`` steps of
    1 ms without PyBullet (fast path, learned leaves at 50 Hz)."""
    from rmpcli.config.compose import compose
    from rmpcli.io import read_artifact
    from rmpcli.policy import load_policy
    from rmpcli.rmp.fast import FastPolicy
    from rmpcli.sim.robot import rollout_robot
    from rmpcli.stages.common import stage_path
    from rmpcli.stages.pipeline import ORDER
    from rmpcli.stages.simulate import robot_starts

    cfg = compose(["task=drawer_closing", f"run_dir={run_dir}"])
    times = {}
    import importlib

    t_all = time.perf_counter()
    for stage in ORDER:
        t0 = time.perf_counter()
        importlib.import_module(f"rmpcli.stages.{stage}").run(cfg, force=True)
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
                              model.lower.numpy(), model.upper.numpy(), 0)
    poses = np.asarray(pol.data["object_poses"])[idx]
    fast = FastPolicy.from_policy(policy, np.float64)
    with _blas_one_thread():
        t0 = time.perf_counter()
        big = rollout_robot(policy, q0, poses, np.full(len(q0), n_steps * 1e-3), dt=1e-3, learned_every=20,
                            check_every=10, record_every=100, fast=fast)
        batch_s = time.perf_counter() - t0
    return {"stages_s": times, "total_s": total,
            "fit_potential_qp_s": {s: v["solve_time_s"] for s, v in pot.items()},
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
             + " (the stage also runs the stationary-point search of the certificate); fit-metric "
             + ", ".join(f"{s} {v:.2f} s" for s, v in p["fit_metric_s"].items())
             + " (1000 full-batch Adam updates on the 1200 demo points, paper: 15.76 s).", "",
             f"`rmp simulate`: {p['simulate_s_per_simulated_s']:.2f} s of wall time per simulated second "
             f"({p['n_rollouts']} rollouts in one batch at 1 kHz, PyBullet checks at 100 Hz, fast path; "
             f"{p['simulated_s']:.1f} s simulated).", "",
             f"Batched study without PyBullet: {p['batch']['starts']} perturbed starts × {p['batch']['steps']} steps "
             f"of 1 ms in {p['batch']['wall_s']:.1f} s (fast path, learned leaves at 50 Hz; stop reasons "
             f"{p['batch']['stop_reasons']}).", ""]
    return "\n".join(lines)
