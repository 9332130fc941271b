"""The measured numbers the README and the docs pages keep are those of docs/benchmarks/*.json: a figure
that goes stale (a benchmark rerun, a changed sentence) fails here. Each is recomputed from the JSON the
benchmark wrote and looked for, as printed, in the page. Every other measurement lives in docs/benchmarks/
only, and the pages link to it: every docs/benchmarks/ file they name must exist."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
README = " ".join((ROOT / "README.md").read_text().split())  # line breaks as spaces
BENCH = ROOT / "docs" / "benchmarks"


def _page(name: str) -> str:
    """A docs page's text, line breaks as spaces (as README above)."""
    return " ".join((ROOT / "docs" / name).read_text().split())


def _span(values: list[float], fmt: str = ".1f", sep: str = "-") -> str:
    lo, hi = format(min(values), fmt), format(max(values), fmt)
    return lo if lo == hi else f"{lo}{sep}{hi}"


def _tree_fit_span(task: str, option: str) -> str:
    """DTW per point to the nearest demo, mean over the three control points, its span over seeds 0-2
    (benchmarks/tree_fit.py -> tree_fit.json: every leaf option of the README measured by one benchmark)."""
    rows = json.loads((BENCH / "tree_fit.json").read_text())
    per_seed = [np.mean([r[f"{p}_dtw_mean_mm"] for p in ("gripper", "finger_left", "finger_right")])
                for r in rows if r["task"] == task and r["option"] == option and r["seed"] in (0, 1, 2)]
    assert len(per_seed) == 3, (task, option)
    return _span(per_seed)


def test_the_leaf_options_dtw_figures():
    span = _tree_fit_span
    want = (f"{span('drawer_closing', 'warp_path')} mm on the drawer and {span('door_reaching', 'warp_path')} mm "
            f"on the door, against {span('drawer_closing', 'direction')} and {span('door_reaching', 'direction')} mm")
    assert want in README, want


def test_the_policy_speed_figures():
    """rmp bench perf and rmp bench loop (performance.json): idle latency over every input kind and
    state set, idle throughput, and the 1 kHz loop's missed deadlines (spin wait, full policy)."""
    perf = json.loads((BENCH / "performance.json").read_text())
    idle = {k: v for k, v in perf["perf"]["runs"].items() if k.startswith("idle")}
    lat = [x for run in idle.values() for x in run["latency_batch1"].values()]
    p50 = _span([x["p50_us"] for x in lat], ".0f")
    p99 = _span([x["p99_us"] for x in lat], ".0f")

    def rate(states: str) -> str:
        return _span([round(x["evals_per_s"], -2) for x in idle[f"idle, {states} states"]["throughput"].values()],
                     ",.0f")

    loop = next(v for v in perf["loop"]["variants"] if v["variant"] == "full" and v["wait"] == "spin")
    for want in (f"batch 1 p50 {p50} µs per call, p99 {p99} µs", f"a batch of 1000 states {rate('uniform')} "
                 f"evaluations/s at uniform states, {rate('rollouts')}/s at states along the rollouts",
                 f"missed {loop['missed']} of {loop['ticks']:,} deadlines"):
        assert want in README, want


def test_the_tree_fit_dtw_figures():
    """The fine-tune through the tree against its base runs, seeds 0-2, the same benchmark."""
    span = _tree_fit_span
    want = (f"{span('drawer_closing', 'warp_path_fit')} mm on the drawer and {span('door_reaching', 'warp_path_fit')}"
            f" mm on the door, against {span('drawer_closing', 'warp_path')} and {span('door_reaching', 'warp_path')}"
            " mm with the warp and the path loss alone")
    assert want in README, want


def test_the_deploy_page_figures():
    """rmp bench deploy (deploy.json) in docs/deploy.md: arrivals per task, every control point's final
    error, the tick's work and the next tick's policy together (p99), late ticks, tracking error p50."""
    tasks = json.loads((BENCH / "deploy.json").read_text())["tasks"]
    rows = [r for runs in tasks.values() for r in runs]
    arrived = {task: f"{sum(r.get('exit') == 0 for r in runs)}/{len(runs)}" for task, runs in tasks.items()}
    final = _span([mm for r in rows for mm in r["final_mm"].values()])
    total_p99 = _span([r["total_p99_us"] for r in rows], ".0f")
    tracking = _span([1e3 * r["tracking_p50_rad"] for r in rows])
    page = _page("deploy.md")
    for want in (f"drawer {arrived['drawer_closing']} and door {arrived['door_reaching']} arrived",
                 f"every control point {final} mm from its goal",
                 f"policy together p99 {total_p99} µs, inside the 1 ms tick ({sum(r['late_ticks'] for r in rows)} "
                 "late ticks)", f"p50 {tracking} mrad"):
        assert want in page, want


def test_the_benchmark_pages_the_docs_name_exist():
    """A docs page or a conf/ comment that links a measurement away names a docs/benchmarks/ file that exists."""
    texts = [p.read_text() for p in (ROOT / "docs").glob("*.md")]
    texts += [p.read_text() for p in (ROOT / "conf").rglob("*.yaml")]
    named = {m for text in texts for m in re.findall(r"docs/benchmarks/[\w.-]+\.(?:md|json)", text)}
    assert named
    assert not [n for n in sorted(named) if not (ROOT / n).is_file()]
