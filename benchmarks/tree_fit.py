"""The fine-tune through the tree (``build_tree.fit``, issue 34) on both Franka tasks, over seeds.

    python benchmarks/tree_fit.py [--tasks drawer_closing door_reaching] [--seeds 0 1 2] [--updates 40]
                                  [--scenarios] [--out docs/benchmarks/tree_fit.md]

Per task and seed, real ``rmp run`` s (subprocess) into ``outputs/bench/tree_fit/<task>/<option>/seed_<k>``:

- ``direction``: the paper's leaf (the default); ``direction_fit``: the same fits, then ``build_tree.fit``;
- ``warp_path``: the best leaf option before the fine-tune (``metric.warp.type=residual metric.loss=path``);
  ``warp_path_fit``: the same fits, then ``build_tree.fit`` with its warps trained too (``build_tree.fit.warp``):
  what ``fine_tune=tree`` runs.

A ``_fit`` run copies its base run's first four stages (the per-leaf fits are the same) and remakes build-tree,
simulate and evaluate. With ``--scenarios`` each ``warp_path_fit`` run is also simulated from 20 perturbed starts
and in the task's scenario (drawer: ``scenario=drawer_obstacle``; door: ``scenario=door_moved``) and, seed 0,
under physics (``scenario=dynamics``). Per run: success, DTW per point to the nearest demo (mean and worst
rollout, mm, per control point), the largest final error, and for ``_fit`` runs the fine-tune's record (kept,
time per update, DTW from the demo starts before and after it, as build-tree measured it).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
POINTS = ("gripper", "finger_left", "finger_right")
BASES = {"direction": [], "warp_path": ["metric.warp.type=residual", "metric.loss=path"]}
SCENARIO = {"drawer_closing": "drawer_obstacle", "door_reaching": "door_moved"}


def _rmp(*args: str) -> float:
    """``rmp`` of this checkout (``python -m rmpcli`` from ROOT: a worktree benchmarks its own code)."""
    t0 = time.perf_counter()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-m", "rmpcli", *args, "-q"], capture_output=True, text=True, cwd=ROOT,
                         env=env)
    if res.returncode != 0:
        raise SystemExit(f"rmp {' '.join(args)} failed: {res.stderr.strip()[-600:]}")
    return time.perf_counter() - t0


def _copy(src: Path, dst: Path, subs: tuple[str, ...]) -> None:
    for sub in subs:
        if (dst / sub).exists():
            shutil.rmtree(dst / sub)
        shutil.copytree(src / sub, dst / sub)


def run_seed(task: str, seed: int, root: Path, updates: int, scenarios: bool) -> list[dict]:
    rows = []
    for base, extra in BASES.items():
        out = root / task / base / f"seed_{seed}"
        args = [f"task={task}", f"seed={seed}", *extra, "--no-report"]
        wall = _rmp("run", *args, "--run-dir", str(out), "--force")
        rows.append(collect(task, base, seed, out, wall))
        fit = root / task / f"{base}_fit" / f"seed_{seed}"
        _copy(out, fit, ("01_preprocess", "02_select_nominal", "03_fit_potential", "04_fit_metric"))
        fargs = [*args, "build_tree.fit.enabled=true", f"build_tree.fit.updates={updates}",
                 *(["build_tree.fit.warp=true"] if extra else [])]
        wall = _rmp("run", *fargs, "--run-dir", str(fit))
        rows.append(collect(task, f"{base}_fit", seed, fit, wall))
        if not scenarios or not extra:  # the scenarios for the warp_path fine-tune, the candidate default
            continue
        for name, over in (("perturbed", "scenario=perturbed"), ("scenario", f"scenario={SCENARIO[task]}"),
                           *((("dynamics", "scenario=dynamics"),) if seed == 0 else ())):
            twin = fit.parent / f"seed_{seed}_{name}"
            _copy(fit, twin, ("01_preprocess", "02_select_nominal", "03_fit_potential", "04_fit_metric",
                              "05_build_tree"))
            wall = _rmp("run", *fargs, over, "--run-dir", str(twin))
            rows.append(collect(task, f"{base}_fit:{name}", seed, twin, wall))
    return rows


def collect(task: str, option: str, seed: int, out: Path, wall: float) -> dict:
    met = json.loads((out / "07_evaluate/metrics.json").read_text())
    df = pd.read_csv(out / "07_evaluate/metrics.csv")
    agg = met["aggregate"]
    row = {"task": task, "option": option, "seed": seed, "n_success": agg["n_success"], "n": agg["n_rollouts"],
           "wall_s": wall}
    for p in POINTS:
        d = df[df.subtask == p]
        row[f"{p}_dtw_mean_mm"] = 1e3 * float(d.dtw_per_point.mean())
        row[f"{p}_dtw_worst_mm"] = 1e3 * float(d.dtw_per_point.max())
        row[f"{p}_final_max_mm"] = 1e3 * float(d.final_distance.max())
    closed = agg.get("n_closed")
    if closed is not None:
        row["closed"] = f"{closed}/{agg['n_rollouts']}"
    if "fit" in option.split(":")[0]:
        from rmpcli.io import read_artifact

        rec = read_artifact(out / "05_build_tree/policy.h5", "policy").attrs.get("fine_tune") or {}
        row.update({"kept": rec.get("kept"), "why": rec.get("why", ""), "s_per_update": rec.get("time_per_update_s"),
                    "train_s": rec.get("train_time_s"), "warp_scale": rec.get("warp_scale"),
                    "dtw_before_mm": 1e3 * rec["before"]["dtw_per_point"] if rec.get("before") else None,
                    "dtw_after_mm": 1e3 * rec["after"]["dtw_per_point"] if rec.get("after") else None})
    return row


def _f(v, fmt: str = ".1f") -> str:
    return "—" if v is None or (isinstance(v, float) and pd.isna(v)) else format(v, fmt)


def report(rows: list[dict], updates: int) -> str:
    df = pd.DataFrame(rows)
    lines = ["# Fine-tune through the tree (`build_tree.fit`), over seeds", "",
             f"Produced by `python benchmarks/tree_fit.py --scenarios --updates {updates}` (see its docstring).",
             "DTW per point to the nearest demo (mm, 250 arc-length points) per control point gripper / finger_left /",
             "finger_right: mean over the 6 demo-start rollouts, and the worst rollout; 'final max': the largest final",
             "distance of any control point (mm). 'kept': the fine-tune passed its certificates and every rollout from",
             "the demo starts arrived (else the per-leaf fits are used and the row equals its base). Wall: the whole",
             "`rmp run` (s), two runs side by side on the 2-core machine.", ""]
    for task, dt in df.groupby("task", sort=False):
        lines += [f"## {task}", "", "| option | seed | success | DTW mean g / fl / fr | DTW worst g / fl / fr | "
                  "final max | kept | s / update | build-tree's DTW before → after | wall (s) |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for _, r in dt.iterrows():
            mean = " / ".join(f"{r[f'{p}_dtw_mean_mm']:.1f}" for p in POINTS)
            worst = " / ".join(f"{r[f'{p}_dtw_worst_mm']:.1f}" for p in POINTS)
            fin = max(r[f"{p}_final_max_mm"] for p in POINTS)
            ba = ("—" if pd.isna(r.get("dtw_before_mm", float("nan"))) or r.get("dtw_before_mm") is None else
                  f"{r['dtw_before_mm']:.1f} → {_f(r.get('dtw_after_mm'))}")
            succ = f"{r.n_success}/{r.n}" + (f", closed {r['closed']}" if isinstance(r.get("closed"), str) else "")
            kept = r.get("kept")
            kept = "—" if kept is None or (isinstance(kept, float) and pd.isna(kept)) else ("yes" if kept else "no")
            lines.append(f"| {r.option} | {r.seed} | {succ} | {mean} | {worst} | {fin:.1f} | {kept} | "
                         f"{_f(r.get('s_per_update'), '.2f')} | {ba} | {_f(r.wall_s, '.0f')} |")
        lines += ["", "Over the seeds (the three control points' mean DTW, mean over seeds (min–max); the worst "
                  "rollout of any point, max over seeds):", "", "| option | mean DTW per point | worst rollout |",
                  "|---|---|---|"]
        for opt, do in dt[~dt.option.str.contains(":")].groupby("option", sort=False):
            m = do[[f"{p}_dtw_mean_mm" for p in POINTS]].mean(axis=1)
            w = do[[f"{p}_dtw_worst_mm" for p in POINTS]].max(axis=1)
            lines.append(f"| {opt} | {m.mean():.1f} ({m.min():.1f}–{m.max():.1f}) | {w.max():.1f} |")
        lines.append("")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=["drawer_closing", "door_reaching"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--updates", type=int, default=50)
    ap.add_argument("--scenarios", action="store_true", help="perturbed starts, the task's scenario, dynamics")
    ap.add_argument("--root", type=Path, default=ROOT / "outputs/bench/tree_fit")
    ap.add_argument("--out", type=Path, default=ROOT / "docs/benchmarks/tree_fit.md")
    ap.add_argument("--report-only", action="store_true", help="rebuild the report from the JSON beside --out")
    ap.add_argument("--merge", nargs="*", type=Path, default=[], help="with --report-only: JSON files to join")
    a = ap.parse_args()
    if a.report_only:
        rows = [r for f in (a.merge or [a.out.with_suffix(".json")]) for r in json.loads(f.read_text())]
        a.out.with_suffix(".json").write_text(json.dumps(rows, indent=1, default=float))
    else:
        rows = []
        for task in a.tasks:
            for seed in a.seeds:
                rows += run_seed(task, seed, a.root, a.updates, a.scenarios)
                for r in rows[-(2 * len(BASES)):]:
                    print(task, seed, r["option"], r["n_success"], "/", r["n"], " / ".join(
                        f"{r[f'{p}_dtw_mean_mm']:.1f}" for p in POINTS), "mm", f"{r['wall_s']:.0f} s", flush=True)
        a.out.with_suffix(".json").write_text(json.dumps(rows, indent=1, default=float))
    a.out.write_text(report(rows, a.updates))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
