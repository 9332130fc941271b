"""``task=franka_reach`` on demos that end in two grasps: the stand-ins of ``reach_standin.py --turn``.

    python benchmarks/grasps.py [--turns 85 180] [--scales 1.0 0.4] [--standin-seed 0] [--fit-seeds 0 1 2]
                                [--code PATH] [--out docs/benchmarks/grasps.md]

Each set: 10 generated reaches (``benchmarks/reach_standin.py --seed S --scale X --turn DEG``: half of
them end with the hand turned DEG/2 one way about its approach axis, half DEG/2 the other way), run with
``rmp run task=franka_reach task.demos=SET seed=F`` and no other override, for every fit seed F.
``--code PATH`` runs the same with the rmpcli of another checkout (``PYTHONPATH=PATH``, e.g. a worktree of
an older commit; the first fit seed only) for a before / after table. Cells: successes / rollouts, the
worst final error of a finger (mm), the mean DTW per point to the nearest demo (mm, the three control
points), the grasp groups and swapped demos preprocess found.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_one(demos: Path, seed: int, out: Path, code: Path | None) -> dict:
    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = str(code)
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "rmpcli", "run", "task=franka_reach", f"task.demos={demos}", f"seed={seed}",
           "--no-report", "--force", "--run-dir", str(out), "-q"]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=code or ROOT, env=env)
    wall = time.perf_counter() - t0
    if res.returncode != 0:
        return {"error": (res.stderr.strip().splitlines() or ["?"])[-1], "wall_s": wall}
    m = json.loads((out / "07_evaluate/metrics.json").read_text())
    agg, per = m["aggregate"], m["per_subtask"]
    row = {"n_success": agg["n_success"], "n": agg["n_rollouts"], "reasons": agg["stop_reasons"],
           "finger_max_final_mm": 1e3 * max(per[s]["max_final_distance"] for s in ("finger_left", "finger_right")),
           "dtw_per_point_mm": 1e3 * sum(per[s]["dtw_per_point"] for s in per) / len(per), "wall_s": wall}
    try:
        from rmpcli.io import read_artifact

        demos_art = read_artifact(out / "01_preprocess/demos.h5", "demos")
        g = demos_art.data.get("grasp", {})
        row["groups"] = [int(v) for v in g.get("group", [])]
        row["swapped"] = [int(i) for i, v in enumerate(g.get("swapped", [])) if v]
    except Exception:  # an older checkout's demos.h5 (no grasp groups)
        pass
    return row


def markdown(results: dict, meta: dict) -> str:
    lines = ["# Demos that end in two grasps (`task=franka_reach`, no other override)", "",
             f"Produced by `{meta['command']}`. Each set: 10 generated ~{{1, 0.4}} m reaches "
             "(`benchmarks/reach_standin.py --seed S --scale X --turn DEG`, generated, not recorded): half end with "
             "the hand turned DEG/2 one way about its approach axis, half DEG/2 the other way. Cells: successes / "
             "rollouts (every point within 1 cm of its goal at the stop), the worst final error of a finger (mm), "
             "mean DTW per point to the nearest demo (mm), then the groups preprocess found (demo → group) and the "
             "demos whose finger labels it swapped.", f"Machine: {meta['machine']}.", "",
             "| set | code | fit seed | success | worst finger final error (mm) | DTW per point (mm) | grasp groups | "
             "swapped | wall (s) |", "|---|---|---|---|---|---|---|---|---|"]
    for key, rows in results.items():
        for r in rows:
            if "error" in r:
                lines.append(f"| {key} | {r['code']} | {r['seed']} | error: {r['error']} | | | | | {r['wall_s']:.0f} |")
                continue
            lines.append(f"| {key} | {r['code']} | {r['seed']} | {r['n_success']}/{r['n']} | "
                         f"{r['finger_max_final_mm']:.2f} | {r['dtw_per_point_mm']:.1f} | "
                         f"{''.join(map(str, r.get('groups', []))) or '—'} | "
                         f"{', '.join(map(str, r.get('swapped', []))) or '—'} | {r['wall_s']:.0f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--turns", type=float, nargs="+", default=[85.0, 180.0])
    ap.add_argument("--scales", type=float, nargs="+", default=[1.0, 0.4])
    ap.add_argument("--standin-seed", type=int, default=0)
    ap.add_argument("--fit-seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--code", type=Path, default=None, help="also run another checkout's rmpcli (before / after)")
    ap.add_argument("--work", type=Path, default=ROOT / "outputs/bench/grasps")
    ap.add_argument("--out", type=Path, default=ROOT / "docs/benchmarks/grasps.md")
    a = ap.parse_args()
    import platform

    import torch

    results: dict = {}
    for turn in a.turns:
        for scale in a.scales:
            key = f"turn {turn:g}°, {scale:g} m scale, stand-in seed {a.standin_seed}"
            demos = a.work / f"demos_turn{turn:g}_scale{scale:g}"
            subprocess.run([sys.executable, str(ROOT / "benchmarks/reach_standin.py"), str(demos), "--seed",
                            str(a.standin_seed), "--scale", str(scale), "--turn", str(turn)], check=True,
                           capture_output=True)
            rows = []
            for label, code in (("before", a.code), ("this", None)):
                if label == "before" and code is None:
                    continue
                for seed in a.fit_seeds if label == "this" else a.fit_seeds[:1]:
                    r = run_one(demos, seed, a.work / f"run_{label}_turn{turn:g}_scale{scale:g}_seed{seed}", code)
                    rows.append({**r, "code": label if code is None else f"before ({code.name})", "seed": seed})
                    print(key, rows[-1], flush=True)
            results[key] = rows
    meta = {"command": "python benchmarks/grasps.py " + " ".join(sys.argv[1:]),
            "machine": f"{platform.machine()}, Python {platform.python_version()}, torch {torch.__version__}"}
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(markdown(results, meta))
    a.out.with_suffix(".json").write_text(json.dumps({"meta": meta, "results": results}, indent=1))
    print(a.out)


if __name__ == "__main__":
    main()
