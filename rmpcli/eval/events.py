"""The events of a robot run and what each did: pushes on the hand (``rollouts.h5`` ``pushes``),
a moved object frame and an added obstacle (``events``), one row per event per rollout (:func:`events_of`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

AFTER_PUSH_S = 1.0  # s: the window after a push's end in which its peak deviation is taken


def events_of(ro: Any, forward: Any = None, hand_index: int | None = None) -> list[dict]:
    """The events of rollouts ``ro``; ``forward(q (B, 7)) -> (B, P, 3)`` m base-frame points and
    ``hand_index`` the gripper point's index (needed for pushes; None leaves their value out).

    One row per event per rollout: ``rollout``, ``time`` s, ``kind`` (push, move_object, add_obstacle),
    ``what`` in words, ``effect`` in words and ``value`` (m) its size:

    - push: the hand's peak distance from where the commanded (integrated) joint state puts it,
      from the push until 1 s after it ends (``‖p(q) − p(q_des)‖``, the gripper point);
    - move_object: the distance the gripper's goal moved (m), world frame;
    - add_obstacle: the closest approach to that obstacle after it appeared (m).
    """
    d = ro.data
    t = np.asarray(d["t"])
    rows: list[dict] = []
    pushes = d.get("pushes") or {}
    for i in range(len(np.asarray(pushes.get("rollout", [])))):
        r, t0, dur = int(pushes["rollout"][i]), float(pushes["start"][i]), float(pushes["duration"][i])
        force = np.asarray(pushes["force"][i])
        value: float | None = None
        if forward is not None and hand_index is not None and "dynamics" in d:
            win = (t >= t0) & (t <= t0 + dur + AFTER_PUSH_S)
            q, q_des = np.asarray(d["q"][r])[win], np.asarray(d["dynamics"]["q_des"][r])[win]
            ok = np.isfinite(q).all(1) & np.isfinite(q_des).all(1)
            if ok.any():
                hand = forward(q[ok])[:, hand_index]
                want = forward(q_des[ok])[:, hand_index]
                value = float(np.linalg.norm(hand - want, axis=1).max())
        rows.append({"rollout": r, "time": t0, "kind": "push",
                     "what": f"{np.linalg.norm(force):.0f} N on the hand for {dur:.2f} s",
                     "effect": "hand's peak distance from its commanded path", "value": value})
    ev = d.get("events") or {}
    names = list(ro.attrs.get("obstacles") or [])
    clearance = np.asarray(d["clearance"]) if "clearance" in d else None
    shift = np.asarray((ro.attrs.get("goal_shift") or {}).get("gripper", np.zeros(3)))
    for i in range(len(np.asarray(ev.get("rollout", [])))):
        r, te, kind, what = int(ev["rollout"][i]), float(ev["time"][i]), str(ev["kind"][i]), str(ev["what"][i])
        value = None
        if kind == "move_object":
            p0 = np.asarray(d["object_pose_start"][r]) @ np.append(shift, 1.0)
            p1 = np.asarray(d["object_pose_end"][r]) @ np.append(shift, 1.0)
            value, effect = float(np.linalg.norm(p1[:3] - p0[:3])), "the gripper's goal moved by"
        else:
            effect = "closest approach to it afterwards"
            if clearance is not None and what in names:
                c = clearance[r, t >= te, names.index(what)]
                value = float(np.nanmin(c)) if np.isfinite(c).any() else None
        rows.append({"rollout": r, "time": te, "kind": kind, "what": what, "effect": effect, "value": value})
    return sorted(rows, key=lambda row: (row["rollout"], row["time"]))


def event_lines(rows: list[dict], scale: float = 1e3, unit: str = "mm") -> list[str]:
    """One line per kind of event: what, when, over how many rollouts, and the range of its effect."""
    out = []
    for kind in dict.fromkeys(r["kind"] for r in rows):
        sel = [r for r in rows if r["kind"] == kind]
        vals = [r["value"] * scale for r in sel if r["value"] is not None]
        times = [r["time"] for r in sel]
        span = (f"{min(vals):.1f}" if f"{min(vals):.1f}" == f"{max(vals):.1f}" else
                f"{min(vals):.1f}–{max(vals):.1f}") if vals else "—"
        lo, hi = f"{min(times):.2f}", f"{max(times):.2f}"
        when = lo if lo == hi else f"{lo}–{hi}"
        out.append(f"{kind.replace('_', ' ')} ({sel[0]['what']}) at t = {when} s in {len(sel)} rollout"
                   f"{'' if len(sel) == 1 else 's'}: {sel[0]['effect']} {span} {unit}")
    return out
