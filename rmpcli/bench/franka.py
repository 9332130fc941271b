"""``rmp bench franka``: the paper's experiments and ablations on the simulated Panda.

One run folder per task and variant (:func:`run_franka_bench`), a Markdown report and a JSON file beside it.
"""

from __future__ import annotations

import json
import platform
import shutil
import time
from pathlib import Path

from rmpcli.bench.markdown import write_keeping_notes
from rmpcli.config.compose import compose, quoted
from rmpcli.stages.common import STAGE_FILES
from rmpcli.stages.pipeline import run_all
from rmpcli.stages.runner import run_stage
from rmpcli.stages.table import ORDER

#: variant -> (overrides, first stage to recompute); the stages before it are copied from nominal
VARIANTS: dict[str, dict[str, tuple[list[str], str]]] = {
    "drawer_closing": {
        "nominal": ([], "preprocess"),
        "perturbed": (["scenario=perturbed"], "simulate"),
        "obstacle": (["scenario=drawer_obstacle"], "build_tree"),
        "gripper_only": (["tree=drawer_gripper"], "build_tree"),
        "identity_metric": (["metric=identity"], "fit_metric"),
        "path_loss": (["metric.loss=path"], "fit_metric"),
        "warp": (["metric.warp.type=residual"], "fit_metric"),
        "warp_path": (["metric.warp.type=residual", "metric.loss=path"], "fit_metric"),
        "tree_fit": (["fine_tune=tree"], "fit_metric"),
        "dynamics": (["scenario=dynamics"], "simulate"),
        "dynamics_perturbed": (["scenario=dynamics", "simulate.starts=perturbed"], "simulate"),
        "dynamics_push": (["scenario=push"], "simulate"),
    },
    "door_reaching": {
        "nominal": ([], "preprocess"),
        "perturbed": (["scenario=perturbed"], "simulate"),
        "moved": (["scenario=door_moved"], "simulate"),
        "gripper_only": (["tree=door_gripper"], "build_tree"),
        "identity_metric": (["metric=identity"], "fit_metric"),
        "path_loss": (["metric.loss=path"], "fit_metric"),
        "warp": (["metric.warp.type=residual"], "fit_metric"),
        "warp_path": (["metric.warp.type=residual", "metric.loss=path"], "fit_metric"),
        "tree_fit": (["fine_tune=tree"], "fit_metric"),
        "dynamics": (["scenario=dynamics"], "simulate"),
        "dynamics_moved": (["scenario=[door_moved,dynamics]"], "simulate"),
    },
}

#: a dynamics variant -> the kinematic variant whose hand paths it is compared with
KINEMATIC_TWIN = {"dynamics": "nominal", "dynamics_perturbed": "perturbed", "dynamics_push": "nominal",
                  "dynamics_moved": "moved"}


SEED_PREFIX = "seed_"


def _variant(task: str, variant: str) -> tuple[list[str], str]:
    """(overrides, first stage to recompute) of a variant, ``seed_<k>`` included.

    For each task (drawer_closing, door_reaching) and each variant, a run folder ``root/<task>/<variant>``:

    - ``nominal``: the full pipeline from the shipped demonstrations, rollouts from the 6 demo starts;
    - ``perturbed``: the same policy from 20 seeded starts (each joint ±0.1 rad), ``scenario=perturbed``;
    - ``obstacle`` (drawer): a bar across the demonstrated path + a collision RMP, ``scenario=drawer_obstacle``;
    - ``moved`` (door): the handle turns 10° and moves 5 cm at 30 % of the run, ``scenario=door_moved``;
    - ``gripper_only`` (ablation): one learned leaf on the gripper centre, ``tree=<task>_gripper``;
    - ``identity_metric`` (ablation): the three leaves with M = I (potential only), ``metric=identity``;
    - the leaf's options (docs/benchmarks/warp.md; the default is the paper's leaf): ``path_loss`` the metric
      fine-tuned through rollouts (rmpcli/learn/path.py, ``metric.loss=path``), ``warp`` each learned leaf
      under its residual warp (rmpcli/learn/warp.py, ``metric.warp.type=residual``), ``warp_path`` both;
    - ``tree_fit``: ``warp_path``'s leaves fine-tuned together through the tree (``fine_tune=tree``,
      rmpcli/learn/tree_fit.py);
    - ``seed_<k>`` (run-to-run variation): ``nominal`` refitted with ``seed=<k>`` (the potential's
      certificate search and the metric's initialisation and training follow the seed);
    - ``dynamics`` (``scenario=dynamics``), ``dynamics_perturbed`` (drawer, 20 perturbed starts), ``dynamics_push``
      (drawer, ``scenario=push``), ``dynamics_moved`` (door, ``scenario=[door_moved,dynamics]``): the same
      policies under physics (docs/control.md), each compared with its kinematic twin (:data:`KINEMATIC_TWIN`).
    """
    if variant.startswith(SEED_PREFIX):
        return [f"seed={int(variant[len(SEED_PREFIX):])}"], "fit_potential"
    return VARIANTS[task][variant]


def _run_variant(task: str, variant: str, root: Path, overrides: list[str]) -> tuple[dict, float]:
    """Run one variant in ``root/<task>/<variant>``; (its metrics, wall time in s).

    Stages a variant shares with ``nominal`` (preprocess, select-nominal, fits, the compiled policy) are copied
    from it rather than recomputed: they are deterministic for the same config and seed (the reproducibility
    test checks it)."""
    extra, first = _variant(task, variant)
    run_dir = root / task / variant
    cfg = compose([f"task={task}", f"run_dir={quoted(run_dir)}", *extra, *overrides])
    t0 = time.perf_counter()
    if first == "preprocess":
        metrics = run_all(cfg, force=True, quiet=True)
    else:
        base = root / task / "nominal"
        for stage in ORDER[: ORDER.index(first)]:
            sub, name = STAGE_FILES[stage]
            (run_dir / sub).mkdir(parents=True, exist_ok=True)
            shutil.copy2(base / sub / name, run_dir / sub / name)
        for stage in ORDER[ORDER.index(first):]:
            t_stage = time.perf_counter()
            run_stage(stage, cfg, force=True)
            if stage == "simulate":
                metrics_sim_s = time.perf_counter() - t_stage
        sub, name = STAGE_FILES["evaluate"]
        metrics = json.loads((run_dir / sub / name).read_text())
        if first == "simulate":
            metrics["simulate_wall_s"] = metrics_sim_s
    return metrics, time.perf_counter() - t0


def dynamics_extras(root: Path, task: str, variant: str, metrics: dict) -> dict:
    """For a dynamics variant: simulated time (s, over every rollout), simulate's wall time per
    simulated second, and the DTW per point (m, 250 arc-length points) between each rollout's
    gripper path and the same start's path in the kinematic twin (:data:`KINEMATIC_TWIN`)."""
    import numpy as np

    from rmpcli.eval.curves import compare_paths
    from rmpcli.io import read_artifact

    sub, name = STAGE_FILES["simulate"]
    ro = read_artifact(root / task / variant / sub / name, "rollouts")
    sim_s = float(np.asarray(ro.data["stop_time"]).sum())
    out: dict = {"simulated_s": sim_s}
    if "simulate_wall_s" in metrics:
        out["wall_per_simulated_s"] = metrics["simulate_wall_s"] / max(sim_s, 1e-9)
    twin = root / task / KINEMATIC_TWIN.get(variant, "") / sub / name
    if KINEMATIC_TWIN.get(variant) and twin.is_file():
        kin = read_artifact(twin, "rollouts")
        a, b = np.asarray(ro.data["subtasks"]["gripper"]["x"]), np.asarray(kin.data["subtasks"]["gripper"]["x"])
        d = []
        for r in range(min(len(a), len(b))):
            pa, pb = a[r][np.isfinite(a[r]).all(1)], b[r][np.isfinite(b[r]).all(1)]
            if len(pa) > 1 and len(pb) > 1:
                d.append(compare_paths(pa, pb, n=250)["dtw"] / 250)
        out["dtw_vs_kinematic_per_point"] = float(np.mean(d)) if d else None
        out["dtw_vs_kinematic_max"] = float(np.max(d)) if d else None
    return out


def run_franka_bench(out_md: Path, tasks: list[str] | None, variants: list[str] | None, overrides: list[str],
                     root: Path = Path("outputs/bench/franka"), report_only: bool = False,
                     seeds: list[int] | None = None) -> dict:
    """Run the variants (or, with ``report_only``, re-read their metrics.json) and write the report.

    Writes a Markdown report to ``out_md`` and a JSON file beside it.
    ``seeds``: extra seeds for ``nominal`` (variants ``seed_<k>``; ``seed=0`` is ``nominal`` itself)."""
    import torch

    from rmpcli.errors import ConfigError
    from rmpcli.progress import progress_bar

    tasks = tasks or list(VARIANTS)
    bad = [t for t in tasks if t not in VARIANTS]
    if bad:
        raise ConfigError(f"--tasks: unknown task {bad[0]!r}; available: {', '.join(VARIANTS)}")
    jobs = []
    for t in tasks:
        sel = variants or list(VARIANTS[t])
        unknown = [v for v in sel if v not in VARIANTS[t] and not any(v in VARIANTS[u] for u in tasks)]
        if unknown:
            valid = sorted({v for u in tasks for v in VARIANTS[u]})
            raise ConfigError(f"--variants: unknown variant {unknown[0]!r}; available: {', '.join(valid)}")
        sel = [v for v in sel if v in VARIANTS[t]] + [f"{SEED_PREFIX}{k}" for k in (seeds or []) if k != 0]
        if sel and sel[0] != "nominal" and not (root / t / "nominal" / STAGE_FILES["build_tree"][0]).is_dir():
            sel = ["nominal", *sel]  # the others copy its stages
        jobs += [(t, v) for v in sel]
    results: dict = {t: {} for t in tasks}
    old_json = out_md.with_suffix(".json")
    old_all = json.loads(old_json.read_text()) if report_only and old_json.is_file() else {}
    old = old_all.get("tasks", {})
    with progress_bar("franka variants", len(jobs)) as advance:
        for i, (t, v) in enumerate(jobs):
            if report_only:
                mpath = root / t / v / STAGE_FILES["evaluate"][0] / STAGE_FILES["evaluate"][1]
                if not mpath.is_file():
                    raise ConfigError(f"--report-only: {mpath} does not exist; run rmp bench franka first")
                metrics, wall = json.loads(mpath.read_text()), old.get(t, {}).get(v, {}).get("wall_s", float("nan"))
            else:
                metrics, wall = _run_variant(t, v, root, overrides)
            results[t][v] = {"aggregate": metrics["aggregate"], "per_subtask": metrics["per_subtask"],
                             "wall_s": wall, "overrides": _variant(t, v)[0]}
            if v in KINEMATIC_TWIN:
                prev = old.get(t, {}).get(v, {}).get("dynamics", {})
                results[t][v]["dynamics"] = {**prev, **dynamics_extras(root, t, v, metrics)} if report_only \
                    else dynamics_extras(root, t, v, metrics)
            advance(i + 1)
    meta = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
            "torch": torch.__version__, "threads": torch.get_num_threads(), "overrides": overrides}
    if report_only:  # the runs' machine, not this process's
        meta = {**meta, **{k: v for k, v in old_all.get("meta", {}).items() if k in ("machine", "threads")}}
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.with_suffix(".json").write_text(json.dumps({"meta": meta, "tasks": results}, indent=1))
    write_keeping_notes(out_md, markdown(results, meta))
    print(out_md.read_text())
    from rmpcli.report.charts import bench_page

    page = root / "franka.html"  # the interactive charts beside the runs (the bundle is too big for docs/)
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_text(bench_page(results, "rmp bench franka: every variant, seed and spread"))
    print(f"interactive charts: {page}")
    return results


def _mm(v: float | None, fmt: str = ".1f") -> str:
    return "—" if v is None else f"{v * 1e3:{fmt}}"


def markdown(results: dict, meta: dict) -> str:
    lines = [
        "# Franka experiments in PyBullet (drawer closing, door reaching)",
        "",
        "Produced by `rmp bench franka` from the shipped real demonstrations (6 per task). Kinematic",
        "whole-robot rollouts at 1 kHz in a PyBullet scene, learned leaves at 50 Hz, hand-designed",
        "leaves at 1 kHz, contacts and clearances queried at 100 Hz. Success = every control point",
        "within 1 cm of its goal at the stop, no collision, no joint-limit or velocity violation.",
        "Final errors and DTW in mm (DTW = accumulated cost over 250 arc-length points / 250: the mean",
        "distance per point to the *nearest* demonstration); the wrist error is the angle between the",
        "final and the demonstrated fingertip axis.",
        f"Machine: {meta['machine']}, Python {meta['python']}, torch {meta['torch']}, {meta['threads']} thread(s).",
        "",
    ]
    for task, variants in results.items():
        lines += [f"## {task}", "",
                  "| variant | overrides | success | final error mean per point g / fl / fr (mm) | "
                  "DTW per point g / fl / fr (mm) | same, demos aligned to the goal (mm) | "
                  "wrist error mean / max (deg) | min clearance (mm) | min joint margin (rad) | stop reasons | "
                  "wall (s) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for v, r in variants.items():
            if v.startswith(SEED_PREFIX):
                continue
            a, ps = r["aggregate"], r["per_subtask"]
            pts = [p for p in ("gripper", "finger_left", "finger_right") if p in ps]
            fin = " / ".join(_mm(ps[p]["mean_final_distance"], ".2f") for p in pts)
            dtw = " / ".join(_mm(ps[p]["dtw_per_point"]) for p in pts)
            aligned = " / ".join(_mm(ps[p].get("dtw_aligned_per_point")) for p in pts)
            wr = ("—" if a.get("mean_orientation_error_deg") is None
                  else f"{a['mean_orientation_error_deg']:.2f} / {a['max_orientation_error_deg']:.2f}")
            stops = ", ".join(f"{k} {n}" for k, n in a.get("stop_reasons", {}).items())
            lines.append(f"| {v} | `{' '.join(r['overrides']) or '—'}` | {a['n_success']}/{a['n_rollouts']} | {fin} | "
                         f"{dtw} | {aligned} | {wr} | {_mm(a.get('min_clearance'))} | {a['min_joint_margin']:.3f} | "
                         f"{stops} | {r['wall_s']:.0f} |")
        lines += ["", *_seed_table(variants), *_dynamics_table(variants)]
    lines += _targets(results) + NOTES
    return "\n".join(lines) + "\n"


def _dynamics_table(variants: dict) -> list[str]:
    dyn = {v: r for v, r in variants.items() if v in KINEMATIC_TWIN}
    if not dyn:
        return []
    lines = ["With physics (`simulate.mode=dynamics`, docs/control.md): the torque-controlled Panda at 1 kHz "
             "(computed torque + joint PD tracking the policy, identified masses, gravity, torques clipped to the "
             "datasheet limits), articulated objects on their joints (the drawer's prismatic joint).", "",
             "| variant | success | drawer closed (≤ 5 mm), worst final opening | peak contact force (N) | "
             "ticks with a clipped torque, worst rollout | tracking error p50 / worst p99 (rad) | hand path vs "
             "kinematic: DTW per point mean / max (mm) | wall per simulated s | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for v, r in dyn.items():
        a, x = r["aggregate"], r.get("dynamics", {})
        closed = "—" if "n_drawer_closed" not in a else \
            f"{a['n_drawer_closed']}/{a['n_rollouts']}, {max(a['max_drawer_opening_final'], 0.0) * 1e3:.1f} mm"
        forces = ", ".join(f"{k[len('max_peak_force_'):]} {val:.0f}" for k, val in a.items()
                           if k.startswith("max_peak_force_"))
        per_s = x.get("wall_per_simulated_s")
        lines.append(f"| {v} | {a['n_success']}/{a['n_rollouts']} | {closed} | {forces or '—'} | "
                     f"{a.get('max_clipped_fraction', 0) * 100:.2f} % | {a.get('tracking_p50', float('nan')):.1e} / "
                     f"{a.get('max_tracking_p99', float('nan')):.1e} | {_mm(x.get('dtw_vs_kinematic_per_point'))} / "
                     f"{_mm(x.get('dtw_vs_kinematic_max'))} | {'—' if per_s is None else f'{per_s:.2f} s'} | "
                     f"{r['wall_s']:.0f} |")
    return [*lines, ""]


def _seed_runs(variants: dict) -> dict[int, dict]:
    """seed -> result of the demo-start runs (``nominal`` is seed 0 unless overridden)."""
    runs = {0: variants["nominal"]} if "nominal" in variants else {}
    runs.update({int(v[len(SEED_PREFIX):]): r for v, r in variants.items() if v.startswith(SEED_PREFIX)})
    return dict(sorted(runs.items()))


def _seed_table(variants: dict) -> list[str]:
    runs = _seed_runs(variants)
    if len(runs) < 2:
        return []
    lines = ["Run-to-run variation: the demo-start runs refitted with other seeds (`seed=k`).", "",
             "| seed | success | DTW per point g / fl / fr (mm) | same, demos aligned to the goal (mm) | "
             "worst point (mm) | wrist error mean (deg) |", "|---|---|---|---|---|---|"]
    worst = []
    for k, r in runs.items():
        a, ps = r["aggregate"], r["per_subtask"]
        pts = [p for p in ("gripper", "finger_left", "finger_right") if p in ps]
        worst.append(max(ps[p]["dtw_per_point"] for p in pts))
        wr = a.get("mean_orientation_error_deg")
        lines.append(f"| {k} | {a['n_success']}/{a['n_rollouts']} | "
                     f"{' / '.join(_mm(ps[p]['dtw_per_point']) for p in pts)} | "
                     f"{' / '.join(_mm(ps[p].get('dtw_aligned_per_point')) for p in pts)} | {_mm(worst[-1])} | "
                     f"{'—' if wr is None else f'{wr:.2f}'} |")
    mean = sum(worst) / len(worst)
    std = (sum((w - mean) ** 2 for w in worst) / (len(worst) - 1)) ** 0.5
    lines += ["", f"Worst point over {len(runs)} seeds: mean {mean * 1e3:.1f} ± {std * 1e3:.1f} mm (std), "
              f"range {min(worst) * 1e3:.1f}–{max(worst) * 1e3:.1f} mm.", ""]
    return lines


def _targets(results: dict) -> list[str]:
    """The issue's bar, checked on these numbers (a row per target that could be evaluated)."""
    rows = []

    def add(task: str, what: str, value: str, ok: bool) -> None:
        rows.append(f"| {task} | {what} | {value} | {'met' if ok else '**not met**'} |")

    for task, vs in results.items():
        if "nominal" in vs:
            a, ps = vs["nominal"]["aggregate"], vs["nominal"]["per_subtask"]
            add(task, "demo starts: success 6/6", f"{a['n_success']}/{a['n_rollouts']}",
                a["n_success"] == a["n_rollouts"])
            worst = max(p["mean_final_distance"] for p in ps.values())
            add(task, "mean final error of every control point < 5 mm", f"worst point {worst * 1e3:.2f} mm",
                worst < 5e-3)
            runs = _seed_runs(vs)
            dtws = [max(p["dtw_per_point"] for p in r["per_subtask"].values()) for r in runs.values()]
            over = (f" (seed 0); over {len(runs)} seeds {min(dtws) * 1e2:.2f}–{max(dtws) * 1e2:.2f} cm"
                    if len(runs) > 1 else "")
            dtw = max(p["dtw_per_point"] for p in ps.values())
            add(task, "mean DTW per point of every control point < 1 cm", f"worst point {dtw * 1e2:.2f} cm{over}",
                max(dtws) < 0.01)
            if len(runs) > 1:
                n_ok = sum(r["aggregate"]["n_success"] == r["aggregate"]["n_rollouts"] for r in runs.values())
                add(task, "demo starts: success 6/6 with every seed", f"{n_ok}/{len(runs)} seeds", n_ok == len(runs))
        if "perturbed" in vs:
            a = vs["perturbed"]["aggregate"]
            add(task, "perturbed starts (±0.1 rad): success >= 95 %", f"{a['n_success']}/{a['n_rollouts']}",
                a["success_rate"] >= 0.95)
        if "obstacle" in vs:
            a = vs["obstacle"]["aggregate"]
            clear = "—" if a.get("min_clearance") is None else f"{a['min_clearance'] * 1e3:.1f} mm"
            add(task, "obstacle: 6/6 success, no contact", f"{a['n_success']}/{a['n_rollouts']}, "
                f"{a['n_collisions']} collisions, min clearance {clear}",
                a["n_success"] == a["n_rollouts"] and a["n_collisions"] == 0 and (a.get("min_clearance") or 0) > 0)
        if "moved" in vs:
            a = vs["moved"]["aggregate"]
            add(task, "handle moved 5 cm / 10° at 30 %: success 6/6", f"{a['n_success']}/{a['n_rollouts']}",
                a["n_success"] == a["n_rollouts"])
        if "dynamics" in vs:
            a = vs["dynamics"]["aggregate"]
            if "n_drawer_closed" in a:
                add(task, "dynamics, demo starts: drawer closed (≤ 5 mm) 6/6", f"{a['n_drawer_closed']}/"
                    f"{a['n_rollouts']}", a["n_drawer_closed"] == a["n_rollouts"])
            else:
                add(task, "dynamics, demo starts: 6/6 reach the handle (every point < 1 cm)",
                    f"{a['n_success']}/{a['n_rollouts']}", a["n_success"] == a["n_rollouts"])
            add(task, "dynamics: no torque clipped for more than 1 % of the ticks",
                f"worst rollout {a['max_clipped_fraction'] * 100:.2f} %", a["max_clipped_fraction"] <= 0.01)
        if "dynamics_perturbed" in vs:
            a = vs["dynamics_perturbed"]["aggregate"]
            add(task, "dynamics, 20 perturbed starts: >= 19/20 drawer closed", f"{a['n_drawer_closed']}/"
                f"{a['n_rollouts']}", a["n_drawer_closed"] >= 19 and a["n_rollouts"] == 20)
        if "dynamics_push" in vs:
            a = vs["dynamics_push"]["aggregate"]
            add(task, "dynamics + a 20 N push at 30 %: drawer closed 6/6", f"{a['n_drawer_closed']}/"
                f"{a['n_rollouts']}", a["n_drawer_closed"] == a["n_rollouts"])
        if "dynamics_moved" in vs:
            a = vs["dynamics_moved"]["aggregate"]
            add(task, "dynamics, handle moved at 30 %: 6/6 reach it", f"{a['n_success']}/{a['n_rollouts']}",
                a["n_success"] == a["n_rollouts"])
        viol = sum(v["aggregate"]["n_limit_violations"] for v in vs.values())
        add(task, "no joint-limit violation in any rollout", f"{viol} violations", viol == 0)
    return ["## Targets", "", "| task | target | measured | verdict |", "|---|---|---|---|", *rows, ""]


NOTES = [
    "## Notes",
    "",
    "- Object frames: the drawer's is virtual (identity rotation at the mean demonstrated end point",
    "  of the gripper centre, as the authors did); the door's is each demonstration's measured handle",
    "  pose. The scene geometry is in `conf/task/*.yaml` (`task.scene`) with the measurements that",
    "  placed it; the obstacle in `conf/tree/drawer_obstacle.yaml`.",
    "- A learned leaf's goal is the demos' mean end point in the object frame (each demo is shifted to",
    "  end at the origin for fitting). The demonstrated end points themselves spread by 2.4–3.0 cm",
    "  (drawer) and 3.3–3.7 cm (door) around that mean (`end_spread_m` in demos.h5), so a reproduction",
    "  from demo i that ends at the mean goal is up to that far from demo i's own end: part of the DTW",
    "  above is this spread, not tracking error. The 'aligned' column measures the shape alone: DTW",
    "  to the nearest demonstration translated so that it ends at the leaf's goal.",
    "- The gripper-only ablation learns the same gripper leaf; its fingertip rows measure what the",
    "  missing fingertip leaves would have held (the wrist's orientation).",
    "- Dynamics (docs/control.md): the policy runs on the controller's desired state and the",
    "  simulated arm tracks it by computed torque with the same model, so in free motion the",
    "  tracking error is numerical (1e-17-1e-11 rad): the p99 comes from contact (the drawer",
    "  front) and the pushes. The drawer starts open by the demonstrated final push (195 mm); its",
    "  opening cannot go below 0 (closed: the joint's limit). The wall time per simulated second",
    "  is the simulate stage's over the rollouts' simulated time (one PyBullet world per rollout,",
    "  a Python loop at 1 kHz).",
    "",
]
