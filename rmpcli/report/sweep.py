"""``rmp report --sweep SWEEP_DIR``: one comparison table over the jobs of a Hydra multirun."""

from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path
from typing import Any

from rmpcli.errors import ArtifactError
from rmpcli.eval.words import current, unit_and_scale, word
from rmpcli.io import write_text_atomic
from rmpcli.io.atomic import write_bytes_atomic

METRICS = ("success_rate", "n_arrived", "mean_dtw", "mean_dtw_per_point", "mean_frechet", "max_final_distance",
           "mean_final_distance", "min_joint_margin", "min_clearance", "mean_orientation_error_deg")


def _label(metric: str, length_unit: str) -> tuple[str, float]:
    """The column's plain name with its unit (:mod:`rmpcli.eval.words`) and the factor to that unit."""
    w = word(metric)
    if w is None:
        return metric, 1.0
    unit, scale = unit_and_scale(w.quantity, length_unit)
    return (f"{w.label} ({unit})" if unit else w.label), scale


def collect(sweep: Path) -> Any:
    """One row per finished job: job, variant, seed, overrides, the aggregate metrics.

    Reads every job folder's ``.hydra/overrides.yaml`` and ``07_evaluate/metrics.json``. A job's
    *variant* is its overrides without ``seed=...``."""
    import pandas as pd
    import yaml

    rows = []
    for ov_file in sorted(sweep.glob("*/.hydra/overrides.yaml"), key=lambda p: (len(p.parts[-3]), p.parts[-3])):
        job = ov_file.parent.parent
        metrics_file = job / "07_evaluate" / "metrics.json"
        if not metrics_file.is_file():
            continue
        overrides = [str(o) for o in (yaml.safe_load(ov_file.read_text()) or [])]
        seed = next((o.split("=", 1)[1] for o in overrides if o.startswith("seed=")), "0")
        variant = " ".join(o for o in overrides if not o.startswith("seed=")) or "(defaults)"
        metrics = json.loads(metrics_file.read_text())
        agg = metrics["aggregate"]
        agg = current(agg)  # a job written before the metric names of rmpcli.eval.words
        rows.append({"job": job.name, "variant": variant, "seed": seed, "units": metrics.get("units"),
                     **{k: agg.get(k) for k in METRICS if k in agg}})
    if not rows:
        raise ArtifactError(f"{sweep}: no finished jobs (folders with .hydra/overrides.yaml and "
                            "07_evaluate/metrics.json); run `rmp run -m ... --sweep-dir` first")
    return pd.DataFrame(rows)


def summarise(df: Any) -> Any:
    cols = [c for c in METRICS if c in df.columns and df[c].notna().any()]
    g = df.groupby("variant", sort=False)
    out = g.size().rename("n_jobs").to_frame()
    for c in cols:
        out[f"{c}_mean"] = g[c].mean()
        out[f"{c}_std"] = g[c].std(ddof=1)  # the sample standard deviation (NaN for a single job)
    return out.reset_index()


def build_sweep_report(sweep: Path) -> Path:
    """Write the sweep table files; returns sweep.html.

    The table gives, per variant, the number of jobs and mean ± std (over seeds) of the aggregate metrics.
    Writes ``<sweep>/sweep.csv`` (one row per job), ``sweep_summary.csv`` (one row per variant), ``sweep.md``
    and ``sweep.html`` (with a plot of the mean DTW per point per variant, image embedded)."""
    import matplotlib

    from rmpcli.report.charts import comparison_chart
    from rmpcli.report.interactive import figure_html, plotly_bundle

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sweep = Path(sweep)
    if not sweep.is_dir():
        raise ArtifactError(f"{sweep}: no such sweep folder")
    df = collect(sweep)
    summ = summarise(df)
    write_text_atomic(sweep / "sweep.csv", df.to_csv(index=False), force=True)
    write_text_atomic(sweep / "sweep_summary.csv", summ.to_csv(index=False), force=True)
    metric_cols = [c[:-5] for c in summ.columns if c.endswith("_mean")]
    units = {u for u in df["units"] if u}
    length_unit = units.pop() if len(units) == 1 else "task unit"
    labels = {c: _label(c, length_unit) for c in metric_cols}
    head = ["variant", "jobs"] + [labels[c][0] for c in metric_cols]
    md = ["# Sweep comparison", "",
          f"Sweep folder: `{sweep}`; mean ± sample std (n − 1) over the jobs (seeds) of each variant.",
          "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, r in summ.iterrows():
        cells = [str(r["variant"]), str(int(r["n_jobs"]))]
        cells += [f"{r[c + '_mean'] * labels[c][1]:.4g} ± {r[c + '_std'] * labels[c][1]:.2g}" for c in metric_cols]
        md.append("| " + " | ".join(cells) + " |")
    key = "mean_dtw_per_point" if "mean_dtw_per_point_mean" in summ.columns else metric_cols[0]
    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(summ)), 3.2))
    ax.bar(range(len(summ)), summ[f"{key}_mean"] * labels[key][1], yerr=summ[f"{key}_std"] * labels[key][1],
           capsize=4, color="C0")
    ax.set_xticks(range(len(summ)))
    ax.set_xticklabels(summ["variant"], rotation=20, ha="right", fontsize=7)
    ax.set_ylabel(labels[key][0], fontsize=8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    write_bytes_atomic(sweep / "sweep.png", buf.getvalue(), force=True)
    md += ["", f"![{key} per variant](sweep.png)", "", "Per job: `sweep.csv`; per variant: `sweep_summary.csv`.", ""]
    write_text_atomic(sweep / "sweep.md", "\n".join(md), force=True)
    uri = "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(c.strip())}</td>" for c in line.strip("|").split("|")) + "</tr>"
                   for line in md[4:6 + len(summ)] if not line.startswith("|---"))
    chart = comparison_chart([{"group": r["variant"], "job": r["job"], "seed": r["seed"], "units": r["units"],
                               "aggregate": {k: r[k] for k in METRICS if k in r and r[k] == r[k]}}
                              for r in df.to_dict("records")], "per variant: each job (seed) and mean ± std")
    interactive = (f"<h2>Per variant and seed (pick the metric)</h2>{figure_html(chart, 'sweep_chart', 480)}"
                   if chart is not None else "")
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>rmp sweep</title><style>body{{font-family:"
            f"sans-serif;margin:2em}}td{{border:1px solid #ccc;padding:2px 6px;font-size:12px}}</style>"
            f"{plotly_bundle() if chart is not None else ''}</head><body>"
            f"<h1>Sweep comparison</h1><p>{html.escape(str(sweep))}: mean ± sample std (n − 1) over seeds.</p>"
            f"<div style='overflow-x:auto'><table>{rows}</table></div>{interactive}"
            f"<img alt='{html.escape(key)} per variant' src='{uri}'></body></html>")
    out = sweep / "sweep.html"
    write_text_atomic(out, page, force=True)
    return out
