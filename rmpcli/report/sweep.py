"""``rmp report --sweep SWEEP_DIR``: one comparison table over the jobs of a Hydra multirun.

Reads every job folder's ``.hydra/overrides.yaml`` and ``07_evaluate/metrics.json``. A job's
*variant* is its overrides without ``seed=...``; the table gives, per variant, the number of
jobs and mean ± std (over seeds) of the aggregate metrics. Writes ``<sweep>/sweep.csv`` (one
row per job), ``sweep_summary.csv`` (one row per variant), ``sweep.md`` and ``sweep.html``
(with a plot of the mean DTW per point per variant, image embedded).
"""

from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path
from typing import Any

from rmpcli.errors import ArtifactError
from rmpcli.io import write_text_atomic
from rmpcli.io.atomic import write_bytes_atomic

METRICS = ("success_rate", "n_arrived", "mean_dtw", "mean_dtw_per_point", "mean_frechet", "max_final_distance",
           "mean_final_distance", "min_joint_margin", "min_clearance", "mean_orientation_error_deg")
#: each metric's unit; "length" is the task's length unit (metrics.json's ``units``)
UNITS = {"success_rate": "fraction", "n_arrived": "count", "mean_dtw": "length", "mean_dtw_per_point": "length",
         "mean_frechet": "length", "max_final_distance": "length", "mean_final_distance": "length",
         "min_joint_margin": "rad", "min_clearance": "m", "mean_orientation_error_deg": "deg"}


def _label(metric: str, length_unit: str) -> str:
    unit = UNITS.get(metric, "")
    return f"{metric} ({length_unit if unit == 'length' else unit})" if unit else metric


def collect(sweep: Path) -> Any:
    """One row per finished job: job, variant, seed, overrides, the aggregate metrics."""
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
    """Write the sweep table files; returns sweep.html."""
    import matplotlib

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
    head = ["variant", "jobs"] + [_label(c, length_unit) for c in metric_cols]
    md = ["# Sweep comparison", "",
          f"Sweep folder: `{sweep}`; mean ± sample std (n − 1) over the jobs (seeds) of each variant.",
          "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, r in summ.iterrows():
        cells = [str(r["variant"]), str(int(r["n_jobs"]))]
        cells += [f"{r[c + '_mean']:.4g} ± {r[c + '_std']:.2g}" for c in metric_cols]
        md.append("| " + " | ".join(cells) + " |")
    key = "mean_dtw_per_point" if "mean_dtw_per_point_mean" in summ.columns else metric_cols[0]
    fig, ax = plt.subplots(figsize=(max(4, 1.2 * len(summ)), 3.2))
    ax.bar(range(len(summ)), summ[f"{key}_mean"], yerr=summ[f"{key}_std"], capsize=4, color="C0")
    ax.set_xticks(range(len(summ)))
    ax.set_xticklabels(summ["variant"], rotation=20, ha="right", fontsize=7)
    ax.set_ylabel(_label(key, length_unit))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    write_bytes_atomic(sweep / "sweep.png", buf.getvalue(), force=True)
    md += ["", f"![{key} per variant](sweep.png)", "", "Per job: `sweep.csv`; per variant: `sweep_summary.csv`.", ""]
    write_text_atomic(sweep / "sweep.md", "\n".join(md), force=True)
    uri = "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(c.strip())}</td>" for c in line.strip("|").split("|")) + "</tr>"
                   for line in md[4:6 + len(summ)] if not line.startswith("|---"))
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>rmp sweep</title><style>body{{font-family:"
            f"sans-serif;margin:2em}}td{{border:1px solid #ccc;padding:2px 6px;font-size:12px}}</style></head><body>"
            f"<h1>Sweep comparison</h1><p>{html.escape(str(sweep))}: mean ± sample std (n − 1) over seeds.</p>"
            f"<table>{rows}</table>"
            f"<img alt='{html.escape(key)} per variant' src='{uri}'></body></html>")
    out = sweep / "sweep.html"
    write_text_atomic(out, page, force=True)
    return out
