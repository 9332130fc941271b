"""Build the report of one run folder: ``<run>/report/index.html`` (every image embedded as a
PNG data URI, no network) and ``<run>/report/report.md`` (the same figures as PNG files beside it).
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from rmpcli.errors import ArtifactError
from rmpcli.io import write_text_atomic
from rmpcli.io.atomic import write_bytes_atomic, write_error
from rmpcli.report.deploy import deploy_section
from rmpcli.report.figures import (  # noqa: F401  (snapshot_camera: part of the report's API)
    Figures,
    demo_paths,
    dynamics_figure,
    field_figure,
    fine_tune_figure,
    load_stage,
    paths_figure,
    rollout_paths,
    snapshot_camera,
    snapshots_figure,
    time_figures,
)
from rmpcli.robots.panda import is_arm
from rmpcli.stages.common import STAGE_FILES, STAGE_KIND


def _table(rows: list[dict], cols: list[str] | None = None, limit: int = 60) -> str:
    if not rows:
        return "<p>(none)</p>"
    cols = cols or list(rows[0])
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = []
    for r in rows[:limit]:
        cells = []
        for c in cols:
            v = r.get(c)
            cells.append(f"<td>{html.escape(f'{v:.4g}' if isinstance(v, float) else str(v))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    more = f"<p>({len(rows) - limit} more rows in metrics.csv)</p>" if len(rows) > limit else ""
    return f"<table><tr>{head}</tr>{''.join(body)}</table>{more}"


def _md_table(rows: list[dict], cols: list[str] | None = None, limit: int = 30) -> list[str]:
    if not rows:
        return ["(none)"]
    cols = cols or list(rows[0])
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows[:limit]:
        out.append("| " + " | ".join(f"{r.get(c):.4g}" if isinstance(r.get(c), float) else str(r.get(c))
                                     for c in cols) + " |")
    return out


def _stale_lines(run: Path) -> list[str]:
    """One line per output of the run folder made from a file that changed since (e.g. metrics.json
    after `rmp simulate --force`): the report would otherwise mix old and new results silently."""
    from rmpcli.stages.staleness import changed_inputs

    out: list[str] = []
    memo: dict[Path, str] = {}
    for stage, parts in STAGE_FILES.items():
        path = run.joinpath(*parts)
        if not path.is_file():
            continue
        try:
            changed = changed_inputs(path, memo)
        except ArtifactError:
            continue
        if changed:
            out.append(f"{'/'.join(parts)} was made from {changed[0][0]}, which changed since; `rmp run` with this "
                       f"run's settings remakes what is stale (or `rmp {stage.replace('_', '-')} --force`)")
    return out


class _Stages(NamedTuple):
    """The run folder's artifacts the report draws (:func:`load_stage`; None: that stage has not run)."""

    demos: Any  # preprocess: demos.h5
    ro: Any  # simulate: rollouts.h5
    pot: Any | None  # fit_potential: potential.h5
    met: Any | None  # fit_metric: metric.h5
    policy: Any | None  # build_tree: policy.h5


def _interactive(run: Path, st: _Stages, robot: bool, unit: str) -> list[str]:
    """The interactive views' HTML: the 3-D robot view (with the deploy recording's rollout when one
    exists) or each 2-D point leaf's field view."""
    import yaml

    from rmpcli.report.field2d import point_view
    from rmpcli.report.interactive import figure_html, player_html

    demos, ro, pot, met, policy = st
    out: list[str] = []
    if robot:
        from rmpcli.report.scene3d import robot_view

        cfg = yaml.safe_load(str(ro.provenance.get("config_yaml", ""))) or {}
        fig, data, names = robot_view(ro, demos, policy, cfg)
        dep = load_stage(run, "deploy")
        if dep is not None and data["rollouts"]:  # the robot's own recording, as one more rollout to pick
            _, dep_data, dep_names = robot_view(dep, demos, policy, cfg, label="deployed (robot)")
            data["rollouts"] += dep_data["rollouts"]
            names += dep_names
        if data["rollouts"]:
            out += ["<h2>Motion (drag to turn, scroll to zoom, slider to scrub)</h2>",
                    figure_html(fig, "view3d", 620), player_html("view3d", data, names)]
        return out
    for k, s in enumerate(ro.attrs["subtasks"]):
        if pot is not None and demos.data["subtasks"][s]["x"].shape[1] == 2:
            fig = point_view(s, pot, met, demo_paths(demos, s, None), rollout_paths(ro, s), unit)
            out += [f"<h2>{html.escape(s)}: the learned field (zoom, pan, hover)</h2>", figure_html(fig, f"view2d_{k}")]
    return out


def _provenance(run: Path) -> tuple[list[dict], list[tuple[str, str]]]:
    rows, cfgs = [], []
    for stage, kind in STAGE_KIND.items():
        art = load_stage(run, stage)
        if art is None:
            continue
        p = art.provenance
        rows.append({"stage": stage, "artifact": "/".join(STAGE_FILES[stage]), "kind": kind,
                     "rmpcli": p.get("package_version"), "git commit": p.get("git_commit"),
                     "created (UTC)": p.get("created_utc"), "seed": p.get("seed"),
                     "inputs (sha256)": "; ".join(f"{Path(k).name}: {str(v)[:12]}" for k, v in
                                                  (p.get("inputs") or {}).items())})
        cfgs.append((stage, str(p.get("config_yaml", ""))))
    return rows, cfgs


_CSS = ("body{font-family:sans-serif;max-width:1250px;margin:2em auto;color:#222}"
        "table{border-collapse:collapse;font-size:12px;margin:0.5em 0}td,th{border:1px solid #ccc;"
        "padding:2px 6px;text-align:left;vertical-align:top}td{white-space:nowrap}th{max-width:11em}"
        "img{max-width:100%;border:1px solid #eee}"
        ".wide{max-width:100%;overflow-x:auto}.player{margin:0.3em 0 1em 0;font-size:13px}"
        "pre{background:#f6f6f6;padding:0.5em;font-size:11px;overflow:auto;max-height:300px}")


def _figures(run: Path, st: _Stages, robot: bool, unit: str, snapshots: bool) -> Figures:
    """The report's static figures (PNG): paths, 2-D fields, time series, fine-tune, snapshots, dynamics."""
    demos, ro, pot, met, policy = st
    figs = Figures()
    subs = list(ro.attrs["subtasks"])
    shifts = {s: np.asarray(ro.attrs["goal_shift"][s]) for s in subs} if robot else {s: None for s in subs}
    triangles = None
    if robot and all(p in subs for p in ("gripper", "finger_left", "finger_right")):
        pts = {p: rollout_paths(ro, p)[0] + shifts[p] - shifts["gripper"] for p in ("gripper", "finger_left",
                                                                                     "finger_right")}
        n = min(len(v) for v in pts.values())
        triangles = [np.stack([pts[p][k] for p in ("gripper", "finger_left", "finger_right")])
                     for k in np.linspace(0, n - 1, 5).astype(int)]
    for s in subs:
        paths_figure(figs, s, demo_paths(demos, s, shifts[s]), rollout_paths(ro, s), unit,
                     triangles if s == "gripper" else None)
    for s in subs:
        if pot is not None and demos.data["subtasks"][s]["x"].shape[1] == 2:
            field_figure(figs, s, pot, met, demo_paths(demos, s, None), unit)
    time_figures(figs, ro, policy)
    fine_tune_figure(figs, policy)
    if robot and snapshots:
        snapshots_figure(figs, run, ro, policy, ro.provenance.get("config_yaml", ""))
    if robot and ro.attrs.get("mode") == "dynamics":
        dynamics_figure(figs, ro)
    return figs


def build_report(run: Path, out_dir: Path | None = None, snapshots: bool = True) -> Path:
    """Write ``<run>/report/index.html`` and ``report.md``; returns the HTML path.

    Figures: :mod:`rmpcli.report.figures` (paths, 2-D fields, energy and margins over time, PyBullet snapshots,
    dynamics). Tables: aggregate metrics, per control point, per rollout; provenance of every artifact; a line
    for each output made from a file that changed since (stale).
    Raises ArtifactError (one line) when the run folder has no evaluated run."""
    from rmpcli.report.interactive import plotly_bundle
    from rmpcli.report.tables import aggregate_rows, events_table, html_table, md_table, point_rows, rollout_rows

    run = Path(run)
    metrics_path = run.joinpath(*STAGE_FILES["evaluate"])
    if not metrics_path.is_file():
        raise ArtifactError(f"{metrics_path} does not exist: `rmp report` needs a run folder with every stage done "
                            f"(rmp run ... --run-dir {run})")
    metrics = json.loads(metrics_path.read_text())
    demos, ro = load_stage(run, "preprocess"), load_stage(run, "simulate")
    if demos is None or ro is None:
        raise ArtifactError(f"{run}: demos.h5 or rollouts.h5 is missing; rerun the run's stages")
    pot, met, policy = load_stage(run, "fit_potential"), load_stage(run, "fit_metric"), load_stage(run, "build_tree")
    unit = str(demos.attrs.get("units", ""))
    robot = is_arm(ro.attrs.get("robot"))
    stages = _Stages(demos, ro, pot, met, policy)
    figs = _figures(run, stages, robot, unit, snapshots)
    deployed = deploy_section(figs, run, demos, ro) if robot else []  # rmp deploy's recording, if any
    views = _interactive(run, stages, robot, unit)

    out_dir = Path(out_dir) if out_dir is not None else run / "report"
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error(out_dir / "index.html", exc) from None
    agg, per_point = aggregate_rows(metrics, robot), point_rows(metrics)
    per_roll, events = rollout_rows(metrics) if robot else [], events_table(metrics)
    prov_rows, prov_cfg = _provenance(run)
    name = str(metrics["task"]) + (f" — variant {metrics['variant']}" if metrics.get("variant") else "")
    stale = _stale_lines(run)
    grasp = [str(t) for t in (demos.attrs.get("grasp") or {}).get("summary") or []]  # demos in other grasps
    more = (f"<p>({len(metrics['per_rollout']) - 40} more rollouts in metrics.csv)</p>"
            if len(metrics.get("per_rollout") or []) > 40 else "")
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>rmp report: {html.escape(name)}"
             f"</title><style>{_CSS}</style>{plotly_bundle() if views else ''}</head><body>",
             f"<h1>rmp report: {html.escape(name)}</h1>",
             f"<p>Run folder: <code>{html.escape(str(run))}</code>. Lengths in "
             f"{'mm' if unit == 'm' else html.escape(unit)}{', joint angles in mrad' if robot else ''}.</p>",
             *[f"<p style='color:#a00'><b>Stale:</b> {html.escape(t)}</p>" for t in stale],
             "<h2>Results</h2>", html_table(agg),
             *(["<h2>Events</h2>", html_table(events)] if events else []),
             *views,
             "<h3>Per control point</h3>", html_table(per_point),
             *(["<h3>Per rollout</h3>", html_table(per_roll, more)] if per_roll else []),
             *(["<h2>Demonstrations</h2>", *[f"<p>{html.escape(t)}</p>" for t in grasp]] if grasp else []),
             *(["<h2>Deployment (rmp deploy, 08_deploy/rollouts.h5)</h2>", _table(deployed)] if deployed else []),
             "<h2>Figures</h2>"]
    md = [f"# rmp report: {name}", "", f"Run folder: `{run}`.", "", *[f"**Stale:** {t}\n" for t in stale],
          "## Results", "", *md_table(agg), "", *(["## Events", "", *md_table(events), ""] if events else []),
          "### Per control point", "", *md_table(per_point), "",
          *(["## Demonstrations", "", *[f"{t}\n" for t in grasp]] if grasp else []),
          *(["## Deployment (rmp deploy)", "", *_md_table(deployed), ""] if deployed else []), "## Figures", ""]
    for title, png, fname in figs.items:
        uri = "data:image/png;base64," + base64.b64encode(png).decode()
        parts.append(f"<h3>{html.escape(title)}</h3><img alt='{html.escape(title)}' src='{uri}'>")
        write_bytes_atomic(out_dir / fname, png, force=True)
        md += [f"### {title}", "", f"![{title}]({fname})", ""]
    parts += ["<h2>Provenance</h2>", _table(prov_rows)]
    parts += [f"<details><summary>{html.escape(st)}: resolved config</summary><pre>{html.escape(y)}</pre></details>"
              for st, y in prov_cfg]
    # a viewer-side check (used by the headless-Chromium test): count images that failed to decode
    parts.append("<script>window.addEventListener('load',function(){var n=0;for(var i=0;i<document.images.length;"
                 "i++){var im=document.images[i];if(!(im.complete&&im.naturalWidth>0))n++;}"
                 "document.body.setAttribute('data-broken-images',String(n));});</script>")
    parts.append("</body></html>")
    md += ["## Provenance", "", *_md_table(prov_rows), ""]
    index = out_dir / "index.html"
    write_text_atomic(index, "\n".join(parts), force=True)
    write_text_atomic(out_dir / "report.md", "\n".join(md), force=True)
    return index
