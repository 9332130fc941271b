"""The report's tables in plain words (:mod:`rmpcli.eval.words`): every cell's number carries its unit (robot
lengths in mm, joint angles in mrad, fractions in %); :func:`html_table` and :func:`md_table` render the rows.
"""

from __future__ import annotations

import html

from rmpcli.eval.words import WORDS, display, shown, value_text

Cell = tuple[str, str | None]

#: per control point: (metrics.json per_subtask key, column, quantity)
POINT_COLUMNS = (("dtw_per_point", "DTW per point to the demo, mean", "length"),
                 ("dtw_aligned_per_point", "DTW per point, demo moved to end at the goal", "length"),
                 ("frechet", "Fréchet distance, mean", "length"),
                 ("mean_final_distance", "distance to the goal at the stop, mean", "length"),
                 ("max_final_distance", "… worst", "length"))
#: per rollout (robot runs): (metrics.json per_rollout key, column, quantity)
ROLLOUT_COLUMNS = (("stop_reason", "stopped", "text"), ("stop_time", "at", "s"),
                   ("time_to_arrive", "arrived after", "s"), ("max_final_distance", "worst point from its goal",
                                                              "length"),
                   ("min_joint_margin", "closest to a joint limit", "rad"),
                   ("min_clearance", "closest to an obstacle", "length"),
                   ("orientation_error_deg", "fingertip-axis error", "deg"),
                   ("drawer_opening_final", "drawer opening at the end", "length"),
                   ("tracking_p99", "joint tracking error p99", "rad"),
                   ("peak_force_drawer_front", "peak force on the drawer", "N"))


def aggregate_rows(metrics: dict, robot: bool) -> list[dict[str, Cell]]:
    unit = str(metrics.get("units") or "")
    agg = metrics["aggregate"]
    n = agg.get("n_rollouts")
    rows = []
    order = list(WORDS)
    for k, v in sorted(agg.items(), key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order)):
        if k == "n_rollouts" or v is None or not shown(k, robot):  # None: nothing to report (no obstacle)
            continue
        got = display(k, v, unit)
        if got is None:
            continue
        label, text = got
        if k.startswith("n_") and n is not None and not isinstance(v, dict):
            text = f"{text} of {n}"
        rows.append({"measure": (label, None), "value": (text, f"aggregate.{k}")})
    return rows


def point_rows(metrics: dict) -> list[dict[str, Cell]]:
    unit = str(metrics.get("units") or "")
    rows = []
    for s, v in (metrics.get("per_subtask") or {}).items():
        row: dict[str, Cell] = {"control point": (s, None),
                                "arrived": (f"{v.get('n_arrived', v.get('n_converged'))} of {v['n']}", None)}
        for key, col, q in POINT_COLUMNS:
            if key in v:
                row[col] = (value_text(v[key], q, unit), f"per_subtask.{s}.{key}")
        rows.append(row)
    return rows


def rollout_rows(metrics: dict, limit: int = 40) -> list[dict[str, Cell]]:
    unit = str(metrics.get("units") or "")
    rows = []
    present = [c for c in ROLLOUT_COLUMNS if any(r.get(c[0]) is not None for r in metrics.get("per_rollout") or [])]
    for i, r in enumerate((metrics.get("per_rollout") or [])[:limit]):
        row: dict[str, Cell] = {"rollout": (str(r["rollout"]), None), "from demo": (str(r["demo"]), None),
                                "succeeded": ("yes" if r.get("success") else "no", None)}
        for key, col, q in present:
            row[col] = (value_text(r.get(key), q, unit), f"per_rollout.{i}.{key}")
        rows.append(row)
    return rows


def events_table(metrics: dict, limit: int = 40) -> list[dict[str, Cell]]:
    unit = str(metrics.get("units") or "")
    rows = []
    for i, e in enumerate((metrics.get("events") or [])[:limit]):
        rows.append({"rollout": (str(e["rollout"]), None), "at": (value_text(e["time"], "s", unit),
                                                                  f"events.{i}.time"),
                     "event": (e["kind"].replace("_", " "), None), "what": (e["what"], None),
                     "effect": (e["effect"], None),
                     "size": (value_text(e["value"], "length", unit), f"events.{i}.value")})
    return rows


def html_table(rows: list[dict[str, Cell]], more: str = "") -> str:
    """Rows (dicts {column: (text, key or None)}) as an HTML table; each cell made from ``metrics.json``
    names the value it shows (``data-key``), so a test can check one against the other."""
    if not rows:
        return "<p>(none)</p>"
    cols = list(dict.fromkeys(c for r in rows for c in r))
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = []
    for r in rows:
        cells = []
        for c in cols:
            text, key = r.get(c, ("", None))
            attr = f" data-key='{html.escape(key)}'" if key else ""
            cells.append(f"<td{attr}>{html.escape(text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<div class='wide'><table><tr>{head}</tr>{''.join(body)}</table></div>{more}"


def md_table(rows: list[dict[str, Cell]]) -> list[str]:
    if not rows:
        return ["(none)"]
    cols = list(dict.fromkeys(c for r in rows for c in r))
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(r.get(c, ("", None))[0] for c in cols) + " |" for r in rows]
    return out
