"""``task=franka_reach`` on demonstrations it was not tuned on: before / after its derived choices.

    python benchmarks/own_task.py [--standin-seeds 0 1 2 3 4] [--noisy-seeds 0 1 2] [--real-seeds 0 1 2]
                                  [--short-seeds] [--short-scale 0.4]
                                  [--fit-seeds 0] [--variants "drawer's choices" "franka_reach defaults"]
                                  [--jobs 1] [--out outputs/bench/own/own_task.md]

Rows:

- **stand-in S**: 10 synthetic 1 m reaches logged at ~250 Hz (``benchmarks/reach_standin.py --seed S``;
  generated, not recorded: see that file), fitted with every ``--fit-seeds`` seed (default 0);
- **noisy stand-in S**: the same with 0.5 mrad of white encoder noise and 1 mrad of tremor per joint
  (``--noise 5e-4 --tremor 1e-3``); each stand-in set fitted with every ``--fit-seeds`` seed;
- **short stand-in S**: the stand-in shrunk about its goal (``--scale``, default 0.4: ~0.4 m reaches in the
  same 2.5-4.5 s), fitted with every ``--fit-seeds`` seed (``--short-seeds``, none by default);
- **drawer / door, seed S**: the shipped real recordings (``data/franka/drawer_closing``,
  ``data/franka/chewie_door_reaching``) through ``task=franka_reach`` (virtual object frame, no scene),
  fitted with seed S.

Columns (``--variants``, any of): the drawer task's choices (``tree=drawer select_nominal.nominal=per_subtask
simulate.horizon_factor=3 potential.sigma=0.01 metric.max_angle_deg=180``: a nominal per leaf, no velocity cap,
3x horizon, σ = 1 cm, every point fitted); the drawer's fixed
σ = 1 cm (``potential.sigma=0.01``) in place of ``franka_reach``'s σ from the path length; η = 1/σ
(``potential.eta=auto``) in place of the drawer's 100 /m; every training point fitted
(``metric.max_angle_deg=180``) in place of ``franka_reach``'s 90°; ``franka_reach``'s
defaults (one shared nominal, ``conf/tree/reach.yaml`` with the joint velocity cap, 5x horizon, σ auto,
points ≥ 90° from −∇Φ left out of the metric fit). Each cell:
successes / rollouts, the stop reasons, mean DTW per point to the nearest demo (mm, mean of the three
control points). Every run is a real ``rmp run`` (subprocess), into ``outputs/bench/own/``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: column -> (the run folder's name under each case, the overrides)
VARIANTS = {
    "drawer's choices": ("before", ["tree=drawer", "select_nominal.nominal=per_subtask", "simulate.horizon_factor=3",
                                    "potential.sigma=0.01", "metric.max_angle_deg=180"]),
    "fixed σ = 1 cm": ("fixed_sigma", ["potential.sigma=0.01"]),
    "η = 1/σ": ("eta_auto", ["potential.eta=auto"]),
    "every point fitted (180°)": ("angle_180", ["metric.max_angle_deg=180"]),
    "franka_reach defaults": ("after", []),
}


def run_one(demos: Path, seed: int, variant: str, out: Path) -> dict:
    t0 = time.perf_counter()
    cmd = ["rmp", "run", "task=franka_reach", f"task.demos={demos}", f"seed={seed}", *VARIANTS[variant][1],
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
    from rmpcli.io import read_artifact

    fit = read_artifact(out / "03_fit_potential/potential.h5", "potential").attrs["fit"]
    return {"n_success": agg["n_success"], "n": agg["n_rollouts"], "reasons": reasons,
            "dtw_mm": 1e3 * sum(dtw) / len(dtw), "sigma_m": {s: f["sigma"] for s, f in fit.items()}, "wall_s": wall}


def cell(r: dict) -> str:
    if "error" in r:
        return f"refused: {r['error']}"
    why = ", ".join(f"{k} {v}" for k, v in sorted(r["reasons"].items(), key=lambda kv: -kv[1]))
    lo, hi = (f"{100 * v:.2f}" for v in (min(r["sigma_m"].values()), max(r["sigma_m"].values())))
    sig_txt = lo if lo == hi else f"{lo}-{hi}"
    return f"{r['n_success']}/{r['n']} ({why}), {r['dtw_mm']:.1f} mm, σ {sig_txt} cm"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--standin-seeds", type=int, nargs="*", default=[0, 1, 2, 3, 4])
    ap.add_argument("--noisy-seeds", type=int, nargs="*", default=[0, 1, 2])
    ap.add_argument("--real-seeds", type=int, nargs="*", default=[0, 1, 2])
    ap.add_argument("--short-seeds", type=int, nargs="*", default=[], help="stand-in sets shrunk to --short-scale")
    ap.add_argument("--short-scale", type=float, default=0.4, help="reach_standin.py --scale of the short sets")
    ap.add_argument("--fit-seeds", type=int, nargs="*", default=[0], help="seeds each stand-in set is fitted with")
    ap.add_argument("--variants", nargs="+", default=["drawer's choices", "franka_reach defaults"],
                    choices=list(VARIANTS))
    ap.add_argument("--jobs", type=int, default=1, help="runs at once (each is one process on one thread)")
    ap.add_argument("--out", type=Path, default=ROOT / "outputs/bench/own/own_task.md",
                    help="the report (the tables in docs/benchmarks/own_task*.md were written with --out there)")
    a = ap.parse_args()
    base = ROOT / "outputs/bench/own"
    cases = []
    for s in a.standin_seeds:
        demos = base / f"standin_{s}/demos"
        subprocess.run([sys.executable, str(ROOT / "benchmarks/reach_standin.py"), str(demos), "--seed", str(s)],
                       check=True, capture_output=True)
        for f in a.fit_seeds:
            cases.append((f"stand-in {s} (synthetic, 10 demos), fit seed {f}", demos, f, f"standin_{s}_fit{f}"))
    for s in a.noisy_seeds:
        demos = base / f"noisy_{s}/demos"
        subprocess.run([sys.executable, str(ROOT / "benchmarks/reach_standin.py"), str(demos), "--seed", str(s),
                        "--noise", "5e-4", "--tremor", "1e-3"], check=True, capture_output=True)
        for f in a.fit_seeds:
            cases.append((f"noisy stand-in {s} (synthetic, 10 demos), fit seed {f}", demos, f, f"noisy_{s}_fit{f}"))
    for s in a.short_seeds:
        demos = base / f"short_{s}/demos"
        subprocess.run([sys.executable, str(ROOT / "benchmarks/reach_standin.py"), str(demos), "--seed", str(s),
                        "--scale", str(a.short_scale)], check=True, capture_output=True)
        for f in a.fit_seeds:
            cases.append((f"short stand-in {s} (synthetic, 10 demos, x{a.short_scale:g}), fit seed {f}", demos, f,
                          f"short_{s}_fit{f}"))
    for name, folder in (("drawer", "drawer_closing"), ("door", "chewie_door_reaching")):
        for s in a.real_seeds:
            cases.append((f"{name} (real, 6 demos), seed {s}", ROOT / "data/franka" / folder, s, f"{name}_{s}"))
    variants = list(dict.fromkeys(a.variants))
    def job(case: tuple, v: str) -> dict:
        label, demos, seed, key = case
        r = run_one(demos, seed, v, base / key / VARIANTS[v][0])
        print(f"{label} | {v}: {cell(r)} ({r['wall_s']:.0f} s)", flush=True)
        return r

    with ThreadPoolExecutor(max(1, a.jobs)) as pool:
        futures = {(c[3], v): pool.submit(job, c, v) for c in cases for v in variants}
        results = {k: f.result() for k, f in futures.items()}
    rows, raw = [], {}
    for label, _, _, key in cases:
        got = {v: results[(key, v)] for v in variants}
        raw[key] = got
        rows.append(f"| {label} | " + " | ".join(cell(got[v]) for v in variants) + " |")
    cmd = "python benchmarks/own_task.py " + shlex.join(sys.argv[1:])
    text = "\n".join([
        "# `task=franka_reach` on demonstrations it was not tuned on",
        "",
        f"Produced by `{cmd.strip()}` (see its docstring). Each cell: successes / rollouts (stop reasons),",
        "mean DTW per point to the nearest demonstration over the three hand points. Overrides per column: "
        + "; ".join(f"{v}: `{' '.join(VARIANTS[v][1]) or 'none'}`" for v in variants) + ".",
        "",
        "| demonstrations | " + " | ".join(variants) + " |",
        "|---|" + "---|" * len(variants),
        *rows,
        "",
    ])
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(text)
    a.out.with_suffix(".json").write_text(json.dumps(raw, indent=1) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
