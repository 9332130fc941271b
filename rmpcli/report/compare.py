"""``rmp report RUN_A RUN_B``: two runs of one task side by side in ``compare_<B>.html`` (:func:`build_compare`)."""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.errors import ArtifactError
from rmpcli.eval.words import WORDS, current, display, shown, unit_and_scale, word
from rmpcli.io import write_text_atomic
from rmpcli.io.atomic import write_error
from rmpcli.robots.panda import is_arm
from rmpcli.stages.common import STAGE_FILES

_COLOURS = ("rgb(31,119,180)", "rgb(230,85,13)")


def _metrics(run: Path) -> dict:
    path = run.joinpath(*STAGE_FILES["evaluate"])
    if not path.is_file():
        raise ArtifactError(f"{path} does not exist: `rmp report RUN_A RUN_B` compares two evaluated runs "
                            f"(rmp run ... --run-dir {run})")
    m = json.loads(path.read_text())
    m["aggregate"] = current(m["aggregate"])
    return m


def _difference(key: str, a: Any, b: Any, unit: str) -> str:
    w = word(key)
    if w is None or not isinstance(a, (int, float)) or not isinstance(b, (int, float)) or isinstance(a, bool):
        return ""
    u, scale = unit_and_scale(w.quantity, unit)
    d = (float(b) - float(a)) * scale
    return f"{d:+.3g} {u}".strip() if w.quantity != "count" else f"{int(round(d)):+d}"


def result_rows(ma: dict, mb: dict, robot: bool) -> list[list[str]]:
    unit = str(ma.get("units") or "")
    order = list(WORDS)
    keys = [k for k in dict.fromkeys([*ma["aggregate"], *mb["aggregate"]]) if shown(k, robot)]
    keys.sort(key=lambda k: order.index(k) if k in order else len(order))
    rows = []
    for k in keys:
        a, b = ma["aggregate"].get(k), mb["aggregate"].get(k)
        if a is None and b is None:
            continue
        da, db = display(k, a, unit), display(k, b, unit)
        label = (da or db or (k, ""))[0]
        rows.append([label, da[1] if da else "—", db[1] if db else "—", _difference(k, a, b, unit)])
    return rows


def _paths_figure(runs: list[Path], names: list[str], robot: bool, unit: str) -> Any:
    import plotly.graph_objects as go

    from rmpcli.report.figures import demo_paths, load_stage, rollout_paths

    fig = go.Figure()
    demos = load_stage(runs[0], "preprocess")
    ro0 = load_stage(runs[0], "simulate")
    if demos is None or ro0 is None:
        raise ArtifactError(f"{runs[0]}: demos.h5 or rollouts.h5 is missing; rerun the run's stages")
    subs = list(ro0.attrs["subtasks"])
    dim = demos.data["subtasks"][subs[0]]["x"].shape[1]
    scatter = go.Scatter3d if dim == 3 else go.Scatter

    def line(p: Any, **kw: Any) -> Any:
        xyz = {"x": p[:, 0], "y": p[:, 1]} | ({"z": p[:, 2]} if dim == 3 else {})
        return scatter(mode="lines", **xyz, **kw)

    for s in subs:
        shift = ro0.attrs["goal_shift"][s] if robot else None
        for i, p in enumerate(demo_paths(demos, s, None if shift is None else np.asarray(shift))):
            fig.add_trace(line(p, name="demonstrations", legendgroup="demos", showlegend=i == 0 and s == subs[0],
                               line={"color": "rgb(160,160,160)", "width": 2}))
    for c, (run, name) in enumerate(zip(runs, names, strict=True)):
        ro = load_stage(run, "simulate")
        if ro is None:
            raise ArtifactError(f"{run}: rollouts.h5 is missing; rerun the run's stages")
        for s in subs:
            if s not in ro.data["subtasks"]:
                continue
            for i, p in enumerate(rollout_paths(ro, s)):
                fig.add_trace(line(p, name=name, legendgroup=name, showlegend=i == 0 and s == subs[0],
                                   line={"color": _COLOURS[c], "width": 4}))
    length = "m" if robot else unit
    axes = {"xaxis_title": f"x ({length})", "yaxis_title": f"y ({length})"}
    if dim == 3:
        fig.update_layout(scene={**axes, "zaxis_title": f"z ({length})", "aspectmode": "data"})
    else:
        fig.update_layout(**axes, yaxis_scaleanchor="x")
    fig.update_layout(margin={"l": 0, "r": 0, "t": 10, "b": 0}, legend={"font": {"size": 11}})
    return fig


def build_compare(run_a: Path, run_b: Path, out_dir: Path | None = None) -> Path:
    """Write the comparison page; returns its path. ArtifactError (one line) for a run that is not
    evaluated or two runs of different tasks.

    The page, ``compare_<B>.html`` in RUN_A's report folder (or ``out_dir``): the two runs' results in
    plain words with units and the difference, per control point, and their paths beside the demonstrations
    in one view to turn (robot: 3-D, in the object frame with the goal at the origin, m; point tasks: 2-D in
    the task's unit)."""
    from rmpcli.report.figures import load_stage
    from rmpcli.report.interactive import figure_html, plotly_bundle

    ma, mb = _metrics(run_a), _metrics(run_b)
    if ma["task"] != mb["task"]:
        raise ArtifactError(f"{run_a} is a {ma['task']} run and {run_b} a {mb['task']} run: rmp report RUN_A "
                            "RUN_B compares two runs of one task")
    ro = load_stage(run_a, "simulate")
    robot = ro is not None and is_arm(ro.attrs.get("robot"))
    names = [f"A: {run_a.name}" + (f" ({ma['variant']})" if ma.get("variant") else ""),
             f"B: {run_b.name}" + (f" ({mb['variant']})" if mb.get("variant") else "")]
    unit = str(ma.get("units") or "")
    rows = result_rows(ma, mb, robot)
    head = "".join(f"<th>{html.escape(h)}</th>" for h in ("measure", names[0], names[1], "B − A"))
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows)
    fig = _paths_figure([run_a, run_b], names, robot, unit)
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>rmp compare: {html.escape(ma['task'])}"
            "</title><style>body{font-family:sans-serif;max-width:1250px;margin:2em auto}table{border-collapse:"
            "collapse;font-size:12px}td,th{border:1px solid #ccc;padding:2px 6px;text-align:left}</style>"
            f"{plotly_bundle()}</head><body><h1>rmp compare: {html.escape(ma['task'])}</h1>"
            f"<p>A = <code>{html.escape(str(run_a))}</code>, B = <code>{html.escape(str(run_b))}</code>.</p>"
            f"<h2>Results</h2><div style='overflow-x:auto'><table><tr>{head}</tr>{body}</table></div>"
            "<h2>Paths beside the demonstrations (object frame, goal at the origin)</h2>"
            f"{figure_html(fig, 'compare_paths', 620)}</body></html>")
    out_dir = Path(out_dir) if out_dir is not None else run_a / "report"
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise write_error(out_dir / "compare.html", exc) from None
    out = out_dir / f"compare_{run_b.name}.html"
    write_text_atomic(out, page, force=True)
    return out
