"""Interactive comparison charts (plotly) shared by ``rmp report --sweep``, ``rmp bench franka``
and ``rmp report RUN_A RUN_B`` (:func:`comparison_chart`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rmpcli.eval.words import current, unit_and_scale, word

#: the metrics offered, headline first
CHART_METRICS = ("mean_dtw_per_point", "max_final_distance", "success_rate", "n_arrived", "mean_frechet",
                 "mean_time_to_arrive", "min_joint_margin", "min_clearance", "max_push_deviation", "mean_dtw")


def comparison_chart(rows: list[dict], title: str = "") -> Any | None:
    """``rows``: {group, job, seed, units, aggregate}; None when no metric has a value.

    Per group (a variant, a run), every job as a point (hover: its job and seed), the mean as a bar with the
    sample standard deviation over the group's jobs; a menu picks the metric. Values are shown in the units
    of :mod:`rmpcli.eval.words`."""
    import plotly.graph_objects as go

    groups = list(dict.fromkeys(str(r["group"]) for r in rows))
    fig = go.Figure()
    buttons, n_traces = [], 0
    for key in CHART_METRICS:
        w = word(key)
        vals = {g: [(current(r["aggregate"]).get(key), r) for r in rows if str(r["group"]) == g] for g in groups}
        if w is None or not any(v is not None for g in groups for v, _ in vals[g]):
            continue
        unit, scale = unit_and_scale(w.quantity, str(rows[0].get("units") or ""))
        first = n_traces == 0
        means, stds = [], []
        for g in groups:
            xs = [float(v) * scale for v, _ in vals[g] if v is not None]
            means.append(float(np.mean(xs)) if xs else None)
            stds.append(float(np.std(xs, ddof=1)) if len(xs) > 1 else 0.0)
        fig.add_trace(go.Bar(x=groups, y=means, error_y={"type": "data", "array": stds, "visible": True},
                             name="mean ± std", marker_color="rgba(31,119,180,0.35)", visible=first))
        px, py, text = [], [], []
        for g in groups:
            for v, r in vals[g]:
                if v is not None:
                    px.append(g)
                    py.append(float(v) * scale)
                    text.append(f"{r.get('job', '')} seed {r.get('seed', '')}")
        fig.add_trace(go.Scatter(x=px, y=py, mode="markers", name="each job", text=text, visible=first,
                                 hovertemplate="%{text}: %{y:.3g} " + unit + "<extra></extra>",
                                 marker={"color": "rgb(230,85,13)", "size": 8}))
        label = f"{w.label} ({unit})" if unit else w.label
        buttons.append((key, label, n_traces))
        n_traces += 2
    if not buttons:
        return None
    menu = []
    for _key, label, start in buttons:
        visible = [start <= i < start + 2 for i in range(n_traces)]
        menu.append({"label": label, "method": "update", "args": [{"visible": visible}, {"yaxis.title.text": label}]})
    fig.update_layout(updatemenus=[{"buttons": menu, "x": 0.0, "xanchor": "left", "y": 1.18, "yanchor": "top"}],
                      yaxis_title=buttons[0][1], margin={"l": 60, "r": 10, "t": 70, "b": 90}, barmode="overlay",
                      title={"text": title, "x": 0.99, "xanchor": "right", "font": {"size": 13}},
                      xaxis={"tickangle": -20})
    return fig


def bench_page(results: dict, title: str, seed_prefix: str = "seed_") -> str:
    """An HTML page (plotly embedded) with one comparison chart per task of ``rmp bench franka``'s
    results {task: {variant: {aggregate, ...}}}; ``nominal`` and its extra seeds (``seed_<k>``)
    form one group, "nominal (seeds)", so their spread shows."""
    import html

    from rmpcli.report.interactive import figure_html, plotly_bundle

    parts = []
    for k, (task, variants) in enumerate(results.items()):
        rows = []
        for v, res in variants.items():
            seeded = v == "nominal" or v.startswith(seed_prefix)
            rows.append({"group": "nominal (seeds)" if seeded else v, "job": v, "units": "m",
                         "seed": v[len(seed_prefix):] if v.startswith(seed_prefix) else "0",
                         "aggregate": res.get("aggregate") or {}})
        fig = comparison_chart(rows, f"{task}: each run and mean ± std per variant")
        if fig is not None:
            parts.append(f"<h2>{html.escape(task)}</h2>{figure_html(fig, f'bench_{k}', 480)}")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>body{{font-family:sans-serif;max-width:1250px;margin:2em auto}}</style>{plotly_bundle()}"
            f"</head><body><h1>{html.escape(title)}</h1>{''.join(parts)}</body></html>")
