"""The report's deployment section: the robot's recording beside the simulated rollout and the demonstrations,
its tracking and tick timing, its outcome (:func:`deploy_section`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.report.figures import Figures, _plt, demo_paths, load_stage, rollout_paths


def deploy_rows(run: Path, ro: Any) -> list[dict]:
    """One row per control point: the final distance (mm), the deployment's stop and timing."""
    d, a = ro.data, ro.attrs
    work = np.asarray(d["deploy"]["work"][0])
    work = work[np.isfinite(work)] * 1e6
    metrics = run / "08_deploy" / "metrics.json"
    dtw = {}
    if metrics.is_file():
        m = json.loads(metrics.read_text())
        dtw = {r["subtask"]: r["dtw_per_point"] for r in m.get("rollouts", [])}
    rows = []
    for s in a["subtasks"]:
        x = np.asarray(d["subtasks"][s]["x"][0])
        x = x[np.isfinite(x).all(1)]
        rows.append({"control point": s, "stop": str(d["stop_reason"][0]), "t (s)": round(float(d["t"][-1]), 3),
                     "final distance (mm)": round(float(np.linalg.norm(x[-1])) * 1e3, 2) if len(x) else None,
                     "DTW per point to the nearest demo (mm)": round(dtw[s] * 1e3, 2) if s in dtw else
                     "rmp evaluate evaluate.source=deploy",
                     "work p50 / p99 (µs)": f"{np.percentile(work, 50):.0f} / {np.percentile(work, 99):.0f}"
                     if work.size else None,
                     "late ticks": int(np.sum(np.asarray(d["deploy"]["period"][0]) > 0.0015)),
                     "tracking p99 (mrad)": round(float(d["dynamics"]["tracking_p99"][0]) * 1e3, 2)})
    return rows


def deploy_figures(figs: Figures, run: Path, demos: Any, sim: Any, ro: Any) -> None:
    """The robot's paths (every control point, object frame, mm) beside the simulation's rollout
    from the same demo start and the demos; the tracking error; the ticks' period and work."""
    plt = _plt()
    a, d = ro.attrs, ro.data
    subs = list(a["subtasks"])
    shifts = {s: np.asarray(a["goal_shift"][s]) for s in subs}
    demo = int(d["demo_index"][0])
    sim_r = None
    if sim is not None and demo >= 0:
        hits = np.flatnonzero(np.asarray(sim.data["demo_index"]) == demo)
        sim_r = int(hits[0]) if hits.size else None
    fig, axes = plt.subplots(2, len(subs), figsize=(3.8 * len(subs), 6.4), layout="constrained", squeeze=False)
    for c, s in enumerate(subs):
        robot = rollout_paths(ro, s)[0]  # object frame about the goal, as the demos below
        for row, (i, j) in enumerate(((0, 1), (0, 2))):
            ax = axes[row, c]
            for k, p in enumerate(demo_paths(demos, s, shifts[s])):
                ax.plot(p[:, i] * 1e3, p[:, j] * 1e3, color="0.7", lw=1, label="demos" if k == 0 else None)
            if sim_r is not None:
                p = rollout_paths(sim, s)[sim_r]
                ax.plot(p[:, i] * 1e3, p[:, j] * 1e3, color="tab:blue", lw=1.2, label="simulated")
            ax.plot(robot[:, i] * 1e3, robot[:, j] * 1e3, color="tab:red", lw=1.2, ls="--", label="robot")
            ax.plot(0.0, 0.0, "k*", ms=9, label="goal")
            ax.set_xlabel(f"{'xyz'[i]} (mm, object frame, goal at 0)")
            ax.set_ylabel(f"{'xyz'[j]} (mm)")
            ax.set_title(s if row == 0 else f"{s} (x-z)", fontsize=9)
            ax.set_aspect("equal", adjustable="datalim")
    axes[0, 0].legend(fontsize=7)
    figs.add(fig, f"deployment: the robot's paths beside the simulated rollout and the demos (demo start {demo})",
             "deploy_paths.png")
    t = np.asarray(d["t"])
    fig, axes = plt.subplots(1, 3, figsize=(11.5, 3.0), layout="constrained")
    axes[0].semilogy(t, np.maximum(np.asarray(d["dynamics"]["tracking_error"][0]), 1e-9), lw=1)
    axes[0].set_title("tracking error max_j |q − q_ref|", fontsize=9)
    axes[0].set_xlabel("t (s)")
    axes[0].set_ylabel("rad")
    period = np.asarray(d["deploy"]["period"][0]) * 1e3
    axes[1].plot(t, period, lw=0.8)
    axes[1].set_title("tick period (1 ms on time)", fontsize=9)
    axes[1].set_xlabel("t (s)")
    axes[1].set_ylabel("ms")
    work = np.asarray(d["deploy"]["work"][0]) * 1e6
    work = work[np.isfinite(work) & (work > 0)]
    if work.size:
        axes[2].hist(work, bins=np.geomspace(work.min(), work.max() * 1.01, 60), log=True)
        axes[2].axvline(np.percentile(work, 99), color="k", ls=":", lw=1, label="p99")
        axes[2].legend(fontsize=7)
    axes[2].set_xscale("log")
    axes[2].set_title("work per tick: state read to torque written", fontsize=9)
    axes[2].set_xlabel("µs")
    figs.add(fig, "deployment: tracking and tick timing", "deploy_timing.png")


def deploy_section(figs: Figures, run: Path, demos: Any, sim: Any) -> list[dict]:
    """The deployment's figures (added to ``figs``) and table rows; [] when the run has none.

    The robot's recording (``08_deploy/rollouts.h5``, ``rmp deploy``) beside the simulated rollout from the
    same start and the demonstrations; its tracking error and its tick timing; its outcome in one table
    (``08_deploy/metrics.json`` when ``rmp evaluate evaluate.source=deploy`` has run)."""
    ro = load_stage(run, "deploy")
    if ro is None:
        return []
    deploy_figures(figs, run, demos, sim, ro)
    return deploy_rows(run, ro)
