"""How much a ±5 % change of the potential's σ moves a task's result.

    python benchmarks/sigma_sensitivity.py [--task franka_reach --demos data/franka/drawer_closing]
                                           [--sigmas 0.0095 0.00975 0.01 0.01025 0.0105] [--seeds 0 1 2]
                                           [--out docs/benchmarks/sigma_sensitivity.md]

Every cell is a real ``rmp run TASK [task.demos=DEMOS] potential.sigma=S seed=F`` (no report): successes /
rollouts and the mean DTW per point to the nearest demo (mm, the three control points). The table's last
column is the largest change of that DTW against σ's middle value on the same seed (%), the number the
issue bounds (20 %).
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_one(task: str, demos: str | None, sigma: float, seed: int, out: Path) -> dict:
    cmd = [sys.executable, "-m", "rmpcli", "run", f"task={task}", f"potential.sigma={sigma:g}", f"seed={seed}",
           "--no-report", "--force", "--run-dir", str(out), "-q", *([f"task.demos={demos}"] if demos else [])]
    t0 = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if res.returncode != 0:
        return {"error": (res.stderr.strip().splitlines() or ["?"])[-1], "wall_s": time.perf_counter() - t0}
    agg = json.loads((out / "07_evaluate/metrics.json").read_text())["aggregate"]
    return {"n_success": agg["n_success"], "n": agg["n_rollouts"], "dtw_mm": 1e3 * agg["mean_dtw_per_point"],
            "wall_s": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="franka_reach")
    ap.add_argument("--demos", default="data/franka/drawer_closing")
    ap.add_argument("--sigmas", type=float, nargs="+", default=[0.0095, 0.00975, 0.01, 0.01025, 0.0105])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--work", type=Path, default=ROOT / "outputs/bench/sigma")
    ap.add_argument("--out", type=Path, default=ROOT / "docs/benchmarks/sigma_sensitivity.md")
    a = ap.parse_args()
    demos = a.demos or None
    results = {seed: {s: run_one(a.task, demos, s, seed, a.work / f"seed{seed}_sigma{s:g}") for s in a.sigmas}
               for seed in a.seeds}
    mid = a.sigmas[len(a.sigmas) // 2]
    lines = [f"# σ within ±5 %: `{a.task}`" + (f" on `{demos}`" if demos else ""), "",
             f"Produced by `python benchmarks/sigma_sensitivity.py {' '.join(sys.argv[1:])}`. Cells: successes / "
             "rollouts, mean DTW per point to the nearest demo (mm). Last column: the largest change of the DTW "
             f"against σ = {mid:g} on the same seed (%).", f"Machine: {platform.machine()}, Python "
             f"{platform.python_version()}.", "",
             "| fit seed | " + " | ".join(f"σ = {s:g}" for s in a.sigmas) + " | largest DTW change (%) |",
             "|---" * (len(a.sigmas) + 2) + "|"]
    for seed, row in results.items():
        ref = row[mid].get("dtw_mm")
        cells = [f"{r['n_success']}/{r['n']}, {r['dtw_mm']:.1f}" if "error" not in r else f"error: {r['error']}"
                 for r in row.values()]
        change = max((abs(r["dtw_mm"] / ref - 1) * 100 for r in row.values() if "dtw_mm" in r), default=float("nan")) \
            if ref else float("nan")
        lines.append(f"| {seed} | " + " | ".join(cells) + f" | {change:.0f} |")
        print(lines[-1], flush=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text("\n".join(lines) + "\n")
    a.out.with_suffix(".json").write_text(json.dumps({str(k): {f"{s:g}": r for s, r in v.items()}
                                                      for k, v in results.items()}, indent=1))
    print(a.out)


if __name__ == "__main__":
    main()
