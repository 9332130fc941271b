"""``rmp run``: every stage that is not up to date, in order, into one run folder; then a summary.
The run's log (every message, DEBUG level) goes to ``<run_dir>/rmp.log``.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

from rmpcli.errors import OutputExistsError
from rmpcli.eval.events import event_lines
from rmpcli.io import ensure_outputs_free, write_text_atomic
from rmpcli.io.atomic import write_error
from rmpcli.robots.panda import is_arm
from rmpcli.stages.common import STAGE_FILES, log, stage_path
from rmpcli.stages.preflight import preflight
from rmpcli.stages.runner import run_stage
from rmpcli.stages.staleness import recorded_task_section, rerun_reason
from rmpcli.stages.table import ORDER, stages_for


class _RunLog(logging.FileHandler):
    """``rmp.log``: a write that fails (a full disk) stops the file's log quietly, once; the stage's
    own write then fails with its one line (logging's default prints a traceback per message)."""

    def handleError(self, record: logging.LogRecord) -> None:  # noqa: N802  (logging's name)
        self.close()
        self.emit = lambda record: None  # type: ignore[method-assign]


def run_all(cfg: Any, force: bool = False, quiet: bool = False, why: str | None = None) -> dict:
    """Run every stale stage of ``cfg``'s run folder, write ``summary.md`` and print it (unless
    ``quiet``); ``why``: how the task was chosen, for the run's first log line."""
    order = tuple(s.name for s in stages_for(str(cfg.robot.name)))
    outs = [stage_path(cfg, s) for s in order]
    outs.append(stage_path(cfg, "evaluate").with_name("metrics.csv"))
    ensure_outputs_free(outs, True)  # refuse before any work: an output path that is a folder
    preflight(cfg)  # and every config rule across sections (multirun jobs and API callers too)
    _refuse_another_run(cfg, force)
    times: dict[str, float] = {}
    kept: list[str] = []
    run_dir = Path(cfg.run_dir)
    new_dirs = [p for p in (run_dir, *run_dir.parents) if not p.exists()]
    run_dir.mkdir(parents=True, exist_ok=True)
    log_path = run_dir / "rmp.log"
    had_log = log_path.exists()
    try:
        handler: logging.Handler = _RunLog(log_path, mode="a" if had_log and not force else "w", encoding="utf-8")
    except OSError as exc:  # a read-only or full run folder: refused before any work
        raise write_error(log_path, exc) from None
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    handler.setLevel(logging.DEBUG)
    level = log.level
    log.addHandler(handler)
    log.setLevel(logging.DEBUG)  # the file gets everything; the terminal keeps -q/-v (its handler's level)
    try:
        log.info("rmp run: task %s (%s) -> %s", cfg.task.name, why or "as configured", cfg.run_dir)
        for stage in order:
            name = stage.replace("_", "-")
            if not force:
                why = rerun_reason(cfg, stage)
                if why is None:
                    kept.append(stage)
                    log.info("%s: up to date (kept %s)", name, "/".join(STAGE_FILES[stage]))
                    continue
                if why != "no output yet":
                    log.info("%s: runs again: %s", name, why)
            t0 = time.perf_counter()
            run_stage(stage, cfg, force=True)
            times[stage] = time.perf_counter() - t0
            log.info("%s: %.2f s", name, times[stage])
    except BaseException as exc:
        if not times and not had_log:  # refused before any stage wrote: leave nothing behind, not even the log
            _close(handler, level)
            log_path.unlink(missing_ok=True)
            for d in new_dirs:  # innermost first; only folders this run created and left empty
                if d.is_dir() and not any(d.iterdir()):
                    d.rmdir()
        else:  # the file gets the line that ended the run, as the terminal shows it (a bug: its traceback)
            _log_end(handler, exc)
        raise
    finally:
        _close(handler, level)
    metrics = json.loads(stage_path(cfg, "evaluate").read_text())
    summary = _summary(cfg, metrics, times, kept)
    write_text_atomic(stage_path(cfg, "evaluate").parent / "summary.md", summary, force=True)
    if not quiet:
        from rich.console import Console
        from rich.markdown import Markdown

        Console(stderr=False).print(Markdown(summary))
    return metrics


def _refuse_another_run(cfg: Any, force: bool) -> None:
    """OutputExistsError where the run folder holds a run of another task or of other demonstrations
    (``task.demos``): a run replaces another only with --force."""
    if force:
        return
    then = recorded_task_section(stage_path(cfg, "preprocess"))
    other = then.get("name")
    if other is not None and other != cfg.task.name:
        raise OutputExistsError(f"{cfg.run_dir} holds a run of task {other!r}, not {cfg.task.name!r}; use "
                                "--run-dir for another folder, or --force to overwrite it")
    old, new = then.get("demos"), getattr(cfg.task, "demos", None)
    if old and new and Path(str(old)).resolve() != Path(str(new)).resolve():
        raise OutputExistsError(f"{cfg.run_dir} holds a run of {cfg.task.name} on other demonstrations ({old}), not "
                                f"{new}; use --run-dir for another folder (e.g. --run-dir {cfg.run_dir}_"
                                f"{Path(str(new)).name}), or --force to replace it")


def _log_end(handler: logging.Handler, exc: BaseException) -> None:
    """Write the error that ended a run to the run's log file only (the terminal prints it once, in
    the CLI)."""
    from rmpcli.errors import RmpError

    if isinstance(exc, KeyboardInterrupt):
        msg, info = "interrupted (Ctrl-C)", None
    elif isinstance(exc, RmpError):
        msg, info = f"error: {exc}", None
    else:
        msg, info = f"error: {type(exc).__name__}: {exc}", (type(exc), exc, exc.__traceback__)
    handler.handle(log.makeRecord(log.name, logging.ERROR, __file__, 0, msg, (), info))


def _close(handler: logging.Handler, level: int) -> None:
    log.removeHandler(handler)
    log.setLevel(level)
    handler.close()


def _robot_lines(cfg: Any, metrics: dict) -> list[str]:
    agg = metrics["aggregate"]
    mm = 1e3

    def opt(v: Any, fmt: str, scale: float = 1.0, unit: str = ""):
        return "—" if v is None else f"{v * scale:{fmt}}{unit}"

    lines = [
        "PyBullet scene, kinematic whole-robot rollouts of the compiled RMPflow policy "
        "(learned leaves at the learned rate, hand-designed leaves at the integration rate).",
        "",
        "| control point | final error mean / max (mm) | DTW to nearest demo per point (mm) | Fréchet (mm) |",
        "|---|---|---|---|",
    ]
    for s, v in metrics["per_subtask"].items():
        lines.append(f"| {s} | {v['mean_final_distance'] * mm:.2f} / {v['max_final_distance'] * mm:.2f} | "
                     f"{v['dtw_per_point'] * mm:.1f} | {v['frechet'] * mm:.1f} |")
    reasons = ", ".join(f"{k} {v}" for k, v in agg.get("stop_reasons", {}).items())
    clearance = ("— (no obstacle bodies)" if agg.get("min_clearance") is None
                 else opt(agg.get("min_clearance"), ".1f", mm, " mm"))
    lines += [
        "",
        "| outcome | value |",
        "|---|---|",
        f"| succeeded (arrived: every point < {metrics['converge_tolerance'] * mm:g} mm at the stop, settled or "
        f"timed out; no collision, no limit) | {agg['n_success']}/{agg['n_rollouts']} |",
        f"| why each rollout stopped (settled: at rest within {cfg.simulate.stop_tolerance * mm:g} mm; "
        f"timeout: at the horizon) | {reasons} |",
        f"| mean time to arrive | {opt(agg.get('mean_time_to_arrive'), '.2f', unit=' s')} |",
        f"| min clearance to obstacles | {clearance} |",
        f"| collisions | {agg['n_collisions']} |",
        f"| closest approach to a joint limit | {agg['min_joint_margin'] * 1e3:.0f} mrad "
        f"({agg['n_limit_violations']} violations) |",
        f"| fingertip-axis (wrist) error at the stop, mean / max | "
        f"{opt(agg.get('mean_orientation_error_deg'), '.2f')} / "
        f"{opt(agg.get('max_orientation_error_deg'), '.2f')} deg |",
    ]
    if "tracking_p50" in agg:  # a dynamics run
        lines[0] = ("PyBullet physics: the torque-controlled Panda (computed torque + joint PD at the integration "
                    "rate, torques clipped to the datasheet limits) tracking the compiled RMPflow policy.")
        for key in [k for k in agg if k.startswith("n_") and k.endswith("_closed")]:
            name = key[2:-7]
            lines.append(f"| {name} closed at the end (opening ≤ tolerance), worst final opening | {agg[key]}/"
                         f"{agg['n_rollouts']}, {max(agg[f'max_{name}_opening_final'], 0.0) * mm:.1f} mm |")
        lines.append(f"| joint tracking error max_j abs(q − q_desired): median / 99th percentile of the worst "
                     f"rollout | {agg['tracking_p50'] * 1e3:.2f} / {agg['max_tracking_p99'] * 1e3:.2f} mrad |")
        lines.append(f"| control ticks with a clipped torque (worst rollout) | "
                     f"{agg['max_clipped_fraction'] * 100:.2f} % |")
        for key in [k for k in agg if k.startswith("max_peak_force_")]:
            lines.append(f"| peak contact force on {key[len('max_peak_force_'):]} | {agg[key]:.1f} N |")
    lines.append("")
    events = event_lines(metrics.get("events") or [])
    if events:
        lines += ["| event | what it did |", "|---|---|", *[f"| {e.split(': ', 1)[0]} | {e.split(': ', 1)[1]} |"
                                                        for e in events], ""]
    return lines


def _derived_lines(cfg: Any) -> list[str]:
    """What this run derived from its demonstrations (the settings left at ``auto``, and the horizon,
    always: a multiple of each demo's duration), read back from the artifacts that store them."""
    import numpy as np

    from rmpcli.io import read_artifact

    rows = []
    demos = read_artifact(stage_path(cfg, "preprocess"), "demos")
    u = str(demos.attrs["units"])
    if cfg.preprocess.static_threshold == "auto":
        th = np.asarray(demos.data["static_threshold"])
        rows.append(("static threshold at the start / end (`preprocess.static_threshold=auto`), range over the demos",
                     f"{_span(th[:, 0])} / {_span(th[:, 1], 'rad' if is_arm(cfg.robot.name) else u)}"))
    for line in (demos.attrs.get("grasp") or {}).get("summary") or []:  # demos that end in other grasps
        rows.append(("the demos' grasps (`task.grasp`, `preprocess.grasp_tolerance`)", line))
    fits = read_artifact(stage_path(cfg, "fit_potential"), "potential").attrs["fit"]
    if cfg.potential.sigma == "auto":
        rows.append((f"σ of each potential (`potential.sigma=auto`: {cfg.potential.sigma_per_length:g} × its demos' "
                     "mean path length)", ", ".join(f"{k} {f['sigma']:.3g}" + (" (widened)" if not np.isclose(
                         f["sigma"], f["sigma_rule"]["per_length"] * f["sigma_rule"]["mean_path_length"],
                         rtol=1e-9) else "") for k, f in fits.items()) + f" {u}"))
    if cfg.potential.eta == "auto":
        rows.append(("η of each potential (`potential.eta=auto`: 1/σ before any widening)",
                     ", ".join(f"{k} {f['eta']:.3g}" for k, f in fits.items()) + f" per {u}"))
    if is_arm(cfg.robot.name):
        pol = read_artifact(stage_path(cfg, "build_tree"), "policy").attrs
        auto = [n for n, m in pol["learned"].items() if pol["spec"]["leaves"][n].get("speed") == "auto"]
        if auto:
            rows.append(("terminal speed of each learned leaf (`speed: auto`: mean path length / duration)",
                         ", ".join(f"{n} {pol['learned'][n]['gain'] / pol['learned'][n]['damping']:.3g}"
                                   for n in auto) + f" {u}/s"))
    horizon = np.asarray(read_artifact(stage_path(cfg, "simulate"), "rollouts").data["horizon"])
    rows.append((f"horizon (`simulate.horizon_factor={cfg.simulate.horizon_factor:g}` × each demo's duration)",
                 _span(horizon, "s")))
    return ["| derived from the demonstrations | value |", "|---|---|",
            *[f"| {k} | {v} |" for k, v in rows], ""]


def _span(values: Any, unit: str = "") -> str:
    """'a-b unit' over ``values``, or one number where the range rounds to one."""
    lo, hi = f"{min(values):.3g}", f"{max(values):.3g}"
    return (lo if lo == hi else f"{lo}-{hi}") + (f" {unit}" if unit else "")


def _small(v: float, tol: float, unit: str) -> str:
    """A distance that should be tiny, with no float noise: below tol/1000 it reads "< tol/1000"."""
    floor = tol * 1e-3
    return f"< {floor:g} {unit}" if v < floor else f"{v:.3g} {unit}"


def _summary(cfg: Any, metrics: dict, times: dict, kept: list[str] | None = None) -> str:
    agg = metrics["aggregate"]
    u = metrics.get("units") or ""
    variant = f" — variant {cfg.variant}" if cfg.variant else ""
    head = [f"# rmp run: {metrics['task']}{variant} ({cfg.profile_name} profile)", "",
            f"Run folder: `{cfg.run_dir}`", ""]
    if is_arm(cfg.robot.name):
        lines = head + _robot_lines(cfg, metrics)
    else:
        lines = head + [
            "Per subtask: " + ", ".join(
                f"{s}: {v['n_arrived']}/{v['n']} arrived, DTW/pt {v['dtw_per_point']:.3g} {u}"
                for s, v in metrics.get("per_subtask", {}).items()),
            "",
            "| metric | value |",
            "|---|---|",
            f"| rollouts arrived (< {metrics['converge_tolerance']:g} {u} from the goal at the stop) | "
            f"{agg['n_arrived']}/{agg['n_rollouts']} |",
            f"| mean DTW ({metrics['n_resample']} pts, accumulated) | {agg['mean_dtw']:.4g} {u} |",
            f"| mean DTW per point | {agg['mean_dtw_per_point']:.3g} {u} |",
            f"| mean discrete Fréchet | {agg['mean_frechet']:.4g} {u} |",
            f"| mean swept area | {agg['mean_swept_area']:.4g} {u}² |",
            "| max final distance to goal | "
            f"{_small(agg['max_final_distance'], metrics['converge_tolerance'], u)} |",
            "",
        ]
    lines += _derived_lines(cfg)
    lines += ["| stage | output | time (s) |", "|---|---|---|"]
    kept = kept or []
    lines += [f"| {s.replace('_', '-')} | `{'/'.join(STAGE_FILES[s])}` | "
              f"{'up to date (kept)' if s in kept else f'{times[s]:.2f}'} |" for s in ORDER if s in times or s in kept]
    return "\n".join(lines) + "\n"
