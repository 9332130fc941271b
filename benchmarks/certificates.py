"""Stability certificates of every LASA shape's learned leaf (full profile), as a table.

    python benchmarks/certificates.py [--out docs/benchmarks/certificates.md]

Runs preprocess -> select-nominal -> fit-potential -> fit-metric for each of the 26 shapes into
outputs/bench/certificates/<shape> and tabulates every check of the potential's and the metric's
certificate (value, limit, verdict). The robot tasks' leaves are checked by `rmp build-tree`,
which refuses an uncertified leaf.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from rmpcli.config.compose import compose
from rmpcli.demos.loaders import LASA_SHAPES
from rmpcli.io import read_artifact
from rmpcli.stages.runner import run_stage


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("docs/benchmarks/certificates.md"))
    args = ap.parse_args()
    rows, res = [], {}
    for shape in LASA_SHAPES:
        run = Path("outputs/bench/certificates") / shape
        cfg = compose([f"task.shape={shape}", f"run_dir={run}"])
        t0 = time.perf_counter()
        for stage in ("preprocess", "select_nominal", "fit_potential", "fit_metric"):
            run_stage(stage, cfg, force=True)
        pc = read_artifact(run / "03_fit_potential/potential.h5", "potential").attrs["certificate"]["x"]
        mc = read_artifact(run / "04_fit_metric/metric.h5", "metric").attrs["certificate"]["x"]
        cert = {**pc, **{f"metric_{k}": v for k, v in mc.items()}}
        res[shape] = cert
        ok = all(v["passed"] for v in cert.values())
        rows.append(f"| {shape} | {pc['grad_goal_norm']['value']:.1e} | {pc['spurious_minima']['value']:.0f} | "
                    f"{mc['min_eigenvalue']['value']:.2e} | {mc['energy_rate']['value']:.1e} | "
                    f"{'pass' if ok else 'FAIL: ' + ', '.join(k for k, v in cert.items() if not v['passed'])} | "
                    f"{time.perf_counter() - t0:.1f} |")
        print(rows[-1], flush=True)
    n_ok = sum(all(v["passed"] for v in c.values()) for c in res.values())
    md = ["# Stability certificates, LASA (26 shapes, full profile)", "",
          "Produced by `python benchmarks/certificates.py`. Checks (rmpcli/stages/fit_potential.py, fit_metric.py,",
          "rmpcli/learn/certificate.py): ‖∇Φ(goal)‖ (limit 1e-8), stationary points found away from the goal by",
          "a sampled gradient-flow search (limit 0), the smallest eigenvalue of M over a dense sample of the",
          "demos' box and a 10× larger one (limit > 0), and the largest dE/dt of system (1) along rollouts",
          "from 32 sampled starts relative to the dissipation (limit 1e-6; ≤ 0 means the energy never rises);",
          "also the monotone-bias residuals and the tilt norm (not shown, all pass).", "",
          "| shape | ‖∇Φ(goal)‖ | spurious stationary points | min eig M | max dE/dt (rel.) | verdict | time (s) |",
          "|---|---|---|---|---|---|---|", *rows, "", f"Shapes whose every check passes: {n_ok}/{len(res)}.", ""]
    args.out.write_text("\n".join(md))
    args.out.with_suffix(".json").write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
