"""The learned leaf's options side by side on both Franka tasks, over seeds (issue 16's "compare 1, 2 and both").

    python benchmarks/leaf_options.py [--tasks drawer_closing door_reaching] [--seeds 0 1 2]
                                      [--options direction path warp warp_path] [--out docs/benchmarks/leaf_options.md]

Options (each a real ``rmp run``, subprocess, into ``outputs/bench/options/<task>/<option>/seed_<k>``):

- ``direction``: the paper's direction loss (eq. 8), no warp;
- ``path``: ``metric.loss=path`` (rmpcli/learn/path.py);
- ``warp``: ``metric.warp.type=residual`` (rmpcli/learn/warp.py);
- ``warp_path``: both.

``--report-only`` rebuilds the report from existing run folders.

Each option's run starts from the same seed's preprocess, select-nominal and fit-potential (copied
from the ``direction`` run: the options differ from fit-metric on). Per run: successes, converged
rollouts, every control point's worst final error (mm), the mean and worst rollout's DTW per point
to the nearest demo (mm, 250 arc-length points) per control point, the perturbed-start success
(``scenario=perturbed``, 20 starts) and fit-metric's time per subtask (s, one thread).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
OPTIONS = {
    "direction": [],
    "path": ["metric.loss=path"],
    "warp": ["metric.warp.type=residual"],
    "warp_path": ["metric.warp.type=residual", "metric.loss=path"],
}
POINTS = ("gripper", "finger_left", "finger_right")


def _rmp(*args: str) -> None:
    res = subprocess.run(["rmp", *args, "-q"], capture_output=True, text=True, cwd=ROOT)
    if res.returncode != 0:
        raise SystemExit(f"rmp {' '.join(args)} failed: {res.stderr.strip()[-400:]}")


def run_one(task: str, option: str, seed: int, root: Path, perturbed: bool, main_run: bool = True) -> dict:
    out = root / task / option / f"seed_{seed}"
    base = root / task / "direction" / f"seed_{seed}"
    args = [f"task={task}", f"seed={seed}", *OPTIONS[option], "--no-report"]
    wall = float("nan")
    if main_run:
        if option != "direction":
            for sub in ("01_preprocess", "02_select_nominal", "03_fit_potential"):
                if (out / sub).exists():
                    shutil.rmtree(out / sub)
                shutil.copytree(base / sub, out / sub)
        t0 = time.perf_counter()
        _rmp("run", *args, "--run-dir", str(out), *(["--force"] if option == "direction" else []))
        wall = time.perf_counter() - t0
    if perturbed:
        pert = out.parent / f"seed_{seed}_perturbed"
        if pert.exists():
            shutil.rmtree(pert)
        pert.mkdir(parents=True)
        for sub in ("01_preprocess", "02_select_nominal", "03_fit_potential", "04_fit_metric", "05_build_tree"):
            shutil.copytree(out / sub, pert / sub)
        _rmp("run", *args, "scenario=perturbed", "--run-dir", str(pert))
    return {**collect(task, option, seed, root), "wall_s": wall}


def collect(task: str, option: str, seed: int, root: Path) -> dict:
    """The row of one run folder (and its perturbed twin, if there)."""
    out = root / task / option / f"seed_{seed}"
    met = json.loads((out / "07_evaluate/metrics.json").read_text())
    df = pd.read_csv(out / "07_evaluate/metrics.csv")
    agg = met["aggregate"]
    row = {"task": task, "option": option, "seed": seed, "n_success": agg["n_success"], "n": agg["n_rollouts"],
           "n_converged": agg["n_arrived"], "fit_metric_s_per_subtask": _fit_metric_seconds(out)}
    for p in POINTS:
        d = df[df.subtask == p]
        row[f"{p}_dtw_mean_mm"] = 1e3 * float(d.dtw_per_point.mean())
        row[f"{p}_dtw_worst_mm"] = 1e3 * float(d.dtw_per_point.max())
        row[f"{p}_final_max_mm"] = 1e3 * float(d.final_distance.max())
    pert = out.parent / f"seed_{seed}_perturbed" / "07_evaluate/metrics.json"
    if pert.is_file():
        pa = json.loads(pert.read_text())["aggregate"]
        row["perturbed_success"] = f"{pa['n_success']}/{pa['n_rollouts']}"
    return row


def _fit_metric_seconds(run: Path) -> float | None:
    """fit-metric's wall time (s) per subtask: the stage's last 'fit-metric: X s' line in rmp.log."""
    import re

    times = re.findall(r"INFO fit-metric: ([0-9.]+) s", (run / "rmp.log").read_text())
    return float(times[-1]) / len(POINTS) if times else None


def report(rows: list[dict]) -> str:
    df = pd.DataFrame(rows)
    lines = ["# The learned leaf's options on the Franka tasks, over seeds", "",
             "Produced by `python benchmarks/leaf_options.py --perturbed` (see its docstring). DTW per point to",
             "the nearest demo (mm, 250 arc-length points), per control point gripper / finger_left /",
             "finger_right: mean over the 6 demo-start rollouts, and the worst rollout. 'final max': the",
             "largest final distance of any control point (mm).", ""]
    for task, dt in df.groupby("task", sort=False):
        lines += [f"## {task}", "",
                  "| option | seed | success (converged) | DTW mean g / fl / fr | DTW worst g / fl / fr | final max | "
                  "perturbed | fit-metric s/subtask |", "|---|---|---|---|---|---|---|---|"]
        for _, r in dt.iterrows():
            mean = " / ".join(f"{r[f'{p}_dtw_mean_mm']:.1f}" for p in POINTS)
            worst = " / ".join(f"{r[f'{p}_dtw_worst_mm']:.1f}" for p in POINTS)
            fin = max(r[f"{p}_final_max_mm"] for p in POINTS)
            fit = "—" if pd.isna(r.get("fit_metric_s_per_subtask")) else f"{r['fit_metric_s_per_subtask']:.1f}"
            lines.append(f"| {r.option} | {r.seed} | {r.n_success}/{r.n} ({r.n_converged}) | {mean} | {worst} | "
                         f"{fin:.1f} | {r.get('perturbed_success', '—')} | {fit} |")
        lines += ["", "Over the seeds (mean of the three control points' mean DTW; worst rollout of any point):", "",
                  "| option | mean DTW per point, mean over seeds (min–max) | worst rollout, max over seeds |",
                  "|---|---|---|"]
        for opt, do in dt.groupby("option", sort=False):
            m = do[[f"{p}_dtw_mean_mm" for p in POINTS]].mean(axis=1)
            w = do[[f"{p}_dtw_worst_mm" for p in POINTS]].max(axis=1)
            lines.append(f"| {opt} | {m.mean():.1f} ({m.min():.1f}–{m.max():.1f}) | {w.max():.1f} |")
        lines.append("")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=["drawer_closing", "door_reaching"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--options", nargs="+", default=list(OPTIONS), choices=list(OPTIONS))
    ap.add_argument("--perturbed", action="store_true", help="also 20 perturbed starts per run")
    ap.add_argument("--root", type=Path, default=ROOT / "outputs/bench/options")
    ap.add_argument("--out", type=Path, default=ROOT / "docs/benchmarks/leaf_options.md")
    ap.add_argument("--report-only", action="store_true", help="rebuild the report from the run folders")
    ap.add_argument("--perturbed-only", action="store_true", help="only the perturbed twins of existing runs")
    a = ap.parse_args()
    options = ["direction", *[o for o in a.options if o != "direction"]]  # the others copy its first stages
    rows = []
    for task in a.tasks:
        for seed in a.seeds:
            for opt in options:
                if a.report_only:
                    rows.append({**collect(task, opt, seed, a.root), "wall_s": float("nan")})
                    continue
                rows.append(run_one(task, opt, seed, a.root, a.perturbed or a.perturbed_only, not a.perturbed_only))
                r = rows[-1]
                print(f"{task} {opt} seed {seed}: {r['n_success']}/{r['n']}, DTW "
                      + " / ".join(f"{r[f'{p}_dtw_mean_mm']:.1f}" for p in POINTS) + f" mm, {r['wall_s']:.0f} s"
                      + f", perturbed {r.get('perturbed_success', '-')}",
                      flush=True)
    a.out.write_text(report(rows))
    a.out.with_suffix(".json").write_text(json.dumps(rows, indent=1, default=float))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
