"""``task=franka_reach`` on demonstrations it was not tuned on: before / after its derived choices.

    python benchmarks/own_task.py [--standin-seeds 0 1 2 3 4] [--noisy-seeds 0 1 2] [--real-seeds 0 1 2]
                                  [--out docs/benchmarks/own_task.md]

Rows:

- **stand-in S**: 10 synthetic 1 m reaches logged at ~250 Hz (``benchmarks/reach_standin.py --seed S``;
  generated, not recorded: see that file), fitted with seed 0;
- **noisy stand-in S**: the same with 0.5 mrad of white encoder noise and 1 mrad of tremor per joint
  (``--noise 5e-4 --tremor 1e-3``);
- **drawer / door, seed S**: the shipped real recordings (``data/franka/drawer_closing``,
  ``data/franka/chewie_door_reaching``) through ``task=franka_reach`` (virtual object frame, no scene),
  fitted with seed S.

Columns: the drawer task's choices (``tree=drawer select_nominal.nominal=per_subtask
simulate.horizon_factor=3``: a nominal per leaf, no velocity cap, 3x horizon) against ``franka_reach``'s
defaults (one shared nominal, ``conf/tree/reach.yaml`` with the joint velocity cap, 5x horizon). Each cell:
successes / rollouts, the stop reasons, mean DTW per point to the nearest demo (mm, mean of the three
control points). Every run is a real ``rmp run`` (subprocess), into ``outputs/bench/own/``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = {
    "drawer's choices": ["tree=drawer", "select_nominal.nominal=per_subtask", "simulate.horizon_factor=3"],
    "franka_reach defaults": [],
}


def run_one(demos: Path, seed: int, variant: str, out: Path) -> dict:
    t0 = time.perf_counter()
    cmd = ["rmp", "run", "task=franka_reach", f"task.demos={demos}", f"seed={seed}", *VARIANTS[variant],
           "--no-report", "--force", "--run-dir", str(out), "-q"]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        return {"error": res.stderr.strip().splitlines()[-1] if res.stderr.strip() else f"exit {res.returncode}",
                "wall_s": wall}
    m = json.loads((out / "07_evaluate/metrics.json").read_text())
    agg = m["aggregate"]
    reasons = dict(agg["stop_reasons"])
    dtw = [v["dtw_per_point"] for v in m["per_subtask"].values()]
    return {"n_success": agg["n_success"], "n": agg["n_rollouts"], "reasons": reasons,
            "dtw_mm": 1e3 * sum(dtw) / len(dtw), "wall_s": wall}


def cell(r: dict) -> str:
    if "error" in r:
        return f"refused: {r['error']}"
    why = ", ".join(f"{k} {v}" for k, v in sorted(r["reasons"].items(), key=lambda kv: -kv[1]))
    return f"{r['n_success']}/{r['n']} ({why}), {r['dtw_mm']:.1f} mm"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--standin-seeds", type=int, nargs="*", default=[0, 1, 2, 3, 4])
    ap.add_argument("--noisy-seeds", type=int, nargs="*", default=[0, 1, 2])
    ap.add_argument("--real-seeds", type=int, nargs="*", default=[0, 1, 2])
    ap.add_argument("--out", type=Path, default=ROOT / "docs/benchmarks/own_task.md")
    a = ap.parse_args()
    base = ROOT / "outputs/bench/own"
    cases = []
    for s in a.standin_seeds:
        demos = base / f"standin_{s}/demos"
        subprocess.run([sys.executable, str(ROOT / "benchmarks/reach_standin.py"), str(demos), "--seed", str(s)],
                       check=True, capture_output=True)
        cases.append((f"stand-in {s} (synthetic, 10 demos)", demos, 0, f"standin_{s}"))
    for s in a.noisy_seeds:
        demos = base / f"noisy_{s}/demos"
        subprocess.run([sys.executable, str(ROOT / "benchmarks/reach_standin.py"), str(demos), "--seed", str(s),
                        "--noise", "5e-4", "--tremor", "1e-3"], check=True, capture_output=True)
        cases.append((f"noisy stand-in {s} (synthetic, 10 demos)", demos, 0, f"noisy_{s}"))
    for name, folder in (("drawer", "drawer_closing"), ("door", "chewie_door_reaching")):
        for s in a.real_seeds:
            cases.append((f"{name} (real, 6 demos), seed {s}", ROOT / "data/franka" / folder, s, f"{name}_{s}"))
    rows, raw = [], {}
    for label, demos, seed, key in cases:
        got = {}
        for v in VARIANTS:
            got[v] = run_one(demos, seed, v, base / key / ("before" if v.startswith("drawer") else "after"))
            print(f"{label} | {v}: {cell(got[v])} ({got[v]['wall_s']:.0f} s)", flush=True)
        raw[key] = got
        rows.append(f"| {label} | " + " | ".join(cell(got[v]) for v in VARIANTS) + " |")
    cmd = "python benchmarks/own_task.py " + " ".join(sys.argv[1:])
    text = "\n".join([
        "# `task=franka_reach` on demonstrations it was not tuned on",
        "",
        f"Produced by `{cmd.strip()}` (see its docstring). Each cell: successes / rollouts (stop reasons),",
        "mean DTW per point to the nearest demonstration over the three hand points. 'drawer's choices' =",
        "`" + " ".join(VARIANTS["drawer's choices"]) + "`; 'franka_reach defaults' = no override.",
        "",
        "| demonstrations | " + " | ".join(VARIANTS) + " |",
        "|---|" + "---|" * len(VARIANTS),
        *rows,
        "",
    ])
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(text)
    a.out.with_suffix(".json").write_text(json.dumps(raw, indent=1) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
