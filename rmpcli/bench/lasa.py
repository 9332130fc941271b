"""``rmp bench lasa``: every single-pattern LASA shape through the real pipeline, with the GMR and DMP
baselines under the same protocol.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.bench.markdown import write_keeping_notes
from rmpcli.config.compose import compose, quoted
from rmpcli.demos.loaders import LASA_SHAPES, load_lasa
from rmpcli.eval.curves import compare_paths
from rmpcli.stages.pipeline import run_all


def _baseline_rows(shape: str, tol: float, n: int) -> dict:
    """The GMR and DMP baselines on one shape, under rmp's protocol: both paths resampled to ``n`` (250)
    points by arc length; DTW = accumulated Euclidean cost; convergence = within ``tol`` (1 mm) of the goal
    after 5x the demo's duration. Fitted once, whatever the seeds: GMR with its own seed 0, the DMP
    deterministically."""
    from functools import partial

    from rmpcli.bench.baselines import dmp_rollouts, gmr_policy, gmr_rollouts, velocity_rmse

    # ridge on the DMP weight fit: the library default (0) gives |w| ~ 1e6 on LASA (mm) and the
    # rollout overshoots the goal by tens of mm after the execution time; 1e-4 was the best
    # DTW on Sshape of {0, 1e-8, 1e-6, 1e-4, 1e-2, 1} (1054, 803, 300, 274, 302, 2972 mm)
    dmp = partial(dmp_rollouts, regularization_coefficient=1e-4)

    demos = load_lasa(shape)
    pos = [d.x for d in demos]
    ts = [d.t for d in demos]
    out = {}
    for name, fn in (("gmr", gmr_rollouts), ("dmp", dmp)):
        t0 = time.perf_counter()
        paths = fn(pos, ts)
        dt = time.perf_counter() - t0
        cmps = [compare_paths(p, d, n=n) for p, d in zip(paths, pos, strict=True)]
        # over the demo's duration T: the first fifth of each 5T rollout (S = round(5 × steps over T))
        over_t = [compare_paths(p[: (len(p) - 1) // 5 + 1], d, n=n)["dtw"] for p, d in zip(paths, pos, strict=True)]
        finals = [float(np.linalg.norm(p[-1])) for p in paths]
        out[name] = {
            "dtw": float(np.mean([c["dtw"] for c in cmps])),
            "dtw_T": float(np.mean(over_t)),
            "frechet": float(np.mean([c["frechet"] for c in cmps])),
            "swept_area": float(np.mean([c["swept_area"] for c in cmps])),
            "n_converged": int(sum(f < tol for f in finals)),
            "n_rollouts": len(paths),
            "max_final": float(max(finals)),
            "time_s": dt,
        }
    # a velocity field exists for GMR only (the DMP is driven by time, not by the state)
    out["gmr"]["vel_rmse"] = velocity_rmse(gmr_policy(pos, ts), pos, ts)
    return out


def _rmp_extra(cfg: Any, n: int) -> dict:
    """rmp's DTW over each demo's duration T (the rollout cut at T, against the demo) and its
    velocity error on the demo states: the leaf's quasi-steady velocity (k/γ)(−M⁻¹∇Φ) — the
    first-order motion of system (1) once the damping has settled, at the speed the rollouts use —
    against the demo's ẋ (mm/s). Read from the run's artifacts."""
    from rmpcli.bench.baselines import velocity_rmse
    from rmpcli.engine.point import LearnedLeaf
    from rmpcli.io import read_artifact
    from rmpcli.io.ragged import split
    from rmpcli.learn.stored import load_metric, load_potential
    from rmpcli.stages.table import stage_path

    demos = read_artifact(stage_path(cfg, "preprocess"), "demos")
    ro = read_artifact(stage_path(cfg, "simulate"), "rollouts")
    sub = demos.data["subtasks"]["x"]
    raw = split(sub["raw_x"], sub["raw_offsets"])
    raw_t = split(sub["raw_t"], sub["raw_offsets"])
    t, x = np.asarray(ro.data["t"]), np.asarray(ro.data["subtasks"]["x"]["x"])
    dur = np.asarray(demos.data["duration"])[np.asarray(ro.data["demo_index"])]
    over_t = [compare_paths(x[r][(t <= dur[r]) & np.isfinite(x[r]).all(1)], raw[k], n=n)["dtw"]
              for r, k in enumerate(np.asarray(ro.data["demo_index"]))]
    leaf = LearnedLeaf(load_potential(read_artifact(stage_path(cfg, "fit_potential"), "potential"), "x"),
                       load_metric(read_artifact(stage_path(cfg, "fit_metric"), "metric"), "x"),
                       gain=float(ro.attrs["gain"]["x"]), damping=float(ro.attrs["damping"]))

    def policy(p: np.ndarray) -> np.ndarray:
        field = -np.linalg.solve(leaf.metric_matrix(p), leaf.potential.grad(p)[..., None])[..., 0]
        return leaf.gain / leaf.damping * field

    return {"dtw_T": float(np.mean(over_t)), "vel_rmse": velocity_rmse(policy, raw, raw_t)}


def _rmp_row(shape: str, run_dir: str, overrides: list[str]) -> tuple[dict, Any]:
    cfg = compose([f"task.shape={shape}", f"run_dir={quoted(run_dir)}", *overrides])
    t0 = time.perf_counter()
    metrics = run_all(cfg, force=True, quiet=True)
    wall = time.perf_counter() - t0
    pot = json.loads(json.dumps(_attrs(cfg, "fit_potential")))
    met = _attrs(cfg, "fit_metric")
    agg = metrics["aggregate"]
    return {
        "dtw": agg["mean_dtw"], "frechet": agg["mean_frechet"], "swept_area": agg["mean_swept_area"],
        "n_converged": agg["n_arrived"], "n_rollouts": agg["n_rollouts"],
        "max_final": agg["max_final_distance"], "wall_s": wall,
        "fit_potential_s": pot["fit"]["x"]["solve_time_s"],
        # the direction fit, plus the path fine-tune with metric.loss=path
        "fit_metric_s": met["fit"]["x"]["train_time_s"] + met["fit"]["x"].get("path", {}).get("train_time_s", 0.0)
        + met["fit"]["x"].get("convergence", {}).get("discarded_train_time_s", 0.0),  # and any refit's discarded fit
        "metric_attempt": met["fit"]["x"].get("convergence", {}).get("attempt"),
        **_rmp_extra(cfg, int(cfg.evaluate.n_resample)),
    }, cfg


def _shape_job(shape: str, baselines: bool, overrides: list[str], extra: list[int]) -> tuple[str, dict]:
    """Every run of one shape (rmp, the baselines, rmp with each extra seed): one worker's job."""
    rmp, cfg = _rmp_row(shape, f"outputs/bench/lasa/{shape}", overrides)
    row: dict = {"rmp": rmp}
    if baselines:
        row.update(_baseline_rows(shape, float(cfg.evaluate.converge_tolerance), int(cfg.evaluate.n_resample)))
    for k in extra:
        row.setdefault("rmp_seeds", {})[str(k)], _ = _rmp_row(
            shape, f"outputs/bench/lasa_seeds/{shape}/seed_{k}", [*overrides, f"seed={k}"])
    return shape, row


def run_lasa_bench(out_md: Path, shapes: list[str] | None, baselines: bool, overrides: list[str],
                   seeds: list[int] | None = None, jobs: int | None = None) -> dict:
    """Every shape's runs; shapes in ``jobs`` worker processes at once (default: one per core), each
    single-threaded (the results do not depend on the number of workers).

    For each shape: rmp's stages (preprocess -> ... -> evaluate) in a run folder under
    ``outputs/bench/lasa/<shape>`` and, with ``baselines``, the GMR and DMP baselines in the same run
    (:func:`_baseline_rows`). With ``seeds``, rmp is refitted on every shape with each extra seed (run
    folders under ``outputs/bench/lasa_seeds/<shape>/seed_<k>``) and a seed-variation table says on how
    many seeds each shape meets the bar. Writes a per-shape Markdown table + means to ``out_md`` and a
    JSON file beside it."""
    import os

    import torch
    from joblib import Parallel, delayed

    from rmpcli.progress import progress_bar

    sel = shapes or list(LASA_SHAPES)
    extra = [k for k in (seeds or []) if k != 0]
    n_jobs = max(1, int(jobs or os.cpu_count() or 1))
    results: dict = {}
    with progress_bar("LASA shapes", len(sel)) as advance:
        runs = Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
            delayed(_shape_job)(shape, baselines, overrides, extra) for shape in sel)
        for i, (shape, row) in enumerate(runs):
            results[shape] = row
            advance(i + 1)
    results = {s: results[s] for s in sel}
    meta = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
            "torch": torch.__version__, "threads": torch.get_num_threads(), "overrides": overrides,
            "worker_processes": n_jobs}
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.with_suffix(".json").write_text(json.dumps({"meta": meta, "shapes": results}, indent=1))
    write_keeping_notes(out_md, _markdown(results, baselines, meta))
    print(out_md.read_text())
    return results


def _attrs(cfg: Any, stage: str) -> dict:
    from rmpcli.io import read_artifact
    from rmpcli.stages.common import stage_path

    kind = {"fit_potential": "potential", "fit_metric": "metric"}[stage]
    return read_artifact(stage_path(cfg, stage), kind).attrs


def _markdown(res: dict, baselines: bool, meta: dict) -> str:
    cols = ["rmp"] + (["gmr", "dmp"] if baselines else [])
    head = ["shape"] + [f"{c} DTW (mm)" for c in cols] + (["gmr DTW over T (mm)"] if baselines else [])
    head += [f"{c} Fréchet (mm)" for c in cols]
    head += [f"{c} conv." for c in cols] + ["rmp max final (mm)", "fit-potential (s)", "fit-metric (s)", "verdict"]
    lines = [
        "# LASA handwriting benchmark",
        "",
        "Produced by `rmp bench lasa` (all 26 single-pattern shapes, 7 demos each; Multi_Models excluded).",
        "Protocol: each reproduction starts at its demo's start and runs for 5x the demo's duration; both",
        "paths are resampled to 250 points evenly spaced in arc length; DTW is the classic accumulated",
        "Euclidean cost (mm), Fréchet the discrete Fréchet distance (mm); 'conv.' counts reproductions",
        "ending within 1 mm of the goal. Baselines run in the same process: GMR on [x, ẋ] (8 components,",
        "RK4 on E[ẋ|x]) and a DMP (50 weights/dim, weight ridge 1e-4) fitted to the index-wise mean",
        "demonstration, rolled out from each demo's start.",
        f"Machine: {meta['machine']}, Python {meta['python']}, torch {meta['torch']}, {meta['threads']} thread(s) "
        f"per process, {meta.get('worker_processes', 1)} worker process(es).",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for shape, r in res.items():
        verdict = "ok"
        if r["rmp"]["n_converged"] < r["rmp"]["n_rollouts"]:
            verdict = "not all converged"
        elif baselines and not _meets(r["rmp"], r, baselines):
            verdict = "DTW above a baseline"
        cells = [shape] + [f"{r[c]['dtw']:.0f}" for c in cols]
        cells += [f"{_bar(r, 'gmr'):.0f}"] if baselines else []
        cells += [f"{r[c]['frechet']:.2f}" for c in cols]
        cells += [f"{r[c]['n_converged']}/{r[c]['n_rollouts']}" for c in cols]
        cells += [f"{r['rmp']['max_final']:.2g}", f"{r['rmp']['fit_potential_s']:.3f}",
                  f"{r['rmp']['fit_metric_s']:.2f}", verdict]
        lines.append("| " + " | ".join(cells) + " |")
    mean = {c: {k: float(np.mean([r[c][k] for r in res.values()])) for k in ("dtw", "frechet")} for c in cols}
    conv = {c: sum(r[c]["n_converged"] == r[c]["n_rollouts"] for r in res.values()) for c in cols}
    lines += ["", "| method | mean DTW (mm) | mean Fréchet (mm) | shapes with every reproduction converged |",
              "|---|---|---|---|"]
    lines += [f"| {c} | {mean[c]['dtw']:.1f} | {mean[c]['frechet']:.2f} | {conv[c]}/{len(res)} |" for c in cols]
    lines += _community_table(res, cols)
    ok = sum(_meets(r["rmp"], r, baselines) for r in res.values())
    lines += ["", f"Shapes meeting the bar (all converge, DTW below GMR's over T and the DMP's): {ok}/{len(res)}."]
    lines += _seed_table(res, baselines)
    return "\n".join(lines) + "\n"


def _community_table(res: dict, cols: list[str]) -> list[str]:
    """The community's metrics, means over the shapes: DTW over 5T and over T, per point, the swept
    error area and the velocity error on the demo states ('—' where a method has none)."""
    def mean(c: str, k: str, scale: float = 1.0) -> str:
        vals = [r[c][k] for r in res.values() if k in r[c]]
        return f"{np.mean(vals) * scale:.4g}" if len(vals) == len(res) else "—"

    lines = ["", "The community's metrics (means over the shapes). DTW over 5T is the table above; over T the "
             "rollout is cut at its demo's duration, which compares the shape drawn in the demo's own time: "
             "over 5T an unstable baseline's divergence after T dominates (GMR), over T it does not. Per point: "
             "DTW / 250. Swept area: the area between the two resampled paths (mm²). Velocity RMSE: "
             "√mean ‖v(x) − ẋ‖² over every demo sample, v the method's velocity field at the demo states (GMR: "
             "E[ẋ|x]; rmp: the leaf's quasi-steady velocity (k/γ)(−M⁻¹∇Φ)); the DMP has no field over states.",
             "",
             "| method | DTW over 5T (mm) | DTW over T (mm) | per point over 5T / T (mm) | swept area (mm²) | "
             "velocity RMSE on the demo states (mm/s) |", "|---|---|---|---|---|---|"]
    for c in cols:
        lines.append(f"| {c} | {mean(c, 'dtw')} | {mean(c, 'dtw_T')} | {mean(c, 'dtw', 1 / 250)} / "
                     f"{mean(c, 'dtw_T', 1 / 250)} | {mean(c, 'swept_area')} | {mean(c, 'vel_rmse')} |")
    return lines


def _bar(r: dict, c: str) -> float:
    """A baseline's DTW the bar compares with: GMR's over the demo's duration T (over 5T its divergence
    after T would make the bar easy), the DMP's over 5T like rmp's."""
    return r[c].get("dtw_T", r[c]["dtw"]) if c == "gmr" else r[c]["dtw"]


def _meets(rmp: dict, r: dict, baselines: bool) -> bool:
    return rmp["n_converged"] == rmp["n_rollouts"] and (
        not baselines or all(rmp["dtw"] < _bar(r, c) for c in ("gmr", "dmp")))


def _seed_table(res: dict, baselines: bool) -> list[str]:
    """Per shape: rmp's DTW and convergence for every seed, and on how many seeds it meets the bar."""
    if not any("rmp_seeds" in r for r in res.values()):
        return []
    seeds = ["0", *next(r for r in res.values() if "rmp_seeds" in r)["rmp_seeds"]]
    lines = ["", "## Seed variation", "",
             f"rmp refitted with seeds {', '.join(seeds)} (`seed=k`; seed 0 is the table above); the baselines "
             "are those above.", "",
             "| shape | " + " | ".join(f"DTW seed {k} (mm)" for k in seeds) + " | conv. per seed | bar met |",
             "|" + "---|" * (len(seeds) + 3)]
    every = 0
    for shape, r in res.items():
        runs = [r["rmp"], *(r.get("rmp_seeds", {}).get(k) for k in seeds[1:])]
        if any(x is None for x in runs):
            continue
        met = sum(_meets(x, r, baselines) for x in runs)
        every += met == len(runs)
        lines.append(f"| {shape} | " + " | ".join(f"{x['dtw']:.0f}" for x in runs) + " | "
                     + " ".join(f"{x['n_converged']}/{x['n_rollouts']}" for x in runs) + f" | {met}/{len(runs)} |")
    per_seed = [sum(_meets(r["rmp"] if k == "0" else r["rmp_seeds"][k], r, baselines) for r in res.values()
                    if "rmp_seeds" in r) for k in seeds]
    lines += ["", f"Shapes meeting the bar on every seed: {every}/{len(res)}; per seed: "
              + ", ".join(f"seed {k} {n}/{len(res)}" for k, n in zip(seeds, per_seed, strict=True)) + "."]
    return lines
