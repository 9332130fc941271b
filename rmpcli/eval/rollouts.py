"""Rollouts against demonstrations: the per rollout × subtask rows and per-rollout outcomes of
``rmp evaluate`` (:mod:`rmpcli.stages.evaluate` documents the metrics) and their summaries."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from rmpcli.eval.curves import compare_paths
from rmpcli.io.ragged import split


def evaluate_rollouts(demos: Any, ro: Any, cfg: Any) -> list[dict]:
    tol = float(cfg.evaluate.converge_tolerance)
    t = np.asarray(ro.data["t"])
    rows = []
    for r, (di, hz) in enumerate(zip(ro.data["demo_index"], ro.data["horizon"], strict=True)):
        for s in list(ro.attrs["subtasks"]):
            sub_d = demos.data["subtasks"][s]
            demo_path = split(sub_d["raw_x"], sub_d["raw_offsets"])[int(di)]
            if "goal_shift" in ro.attrs:  # robot rollouts: the leaf's goal is the mean end point
                demo_path = demo_path + sub_d["shift"][int(di)] - np.asarray(ro.attrs["goal_shift"][s])
            k_end = int(np.searchsorted(t, hz - 1e-9))
            k_end = min(k_end, len(t) - 1)
            path = ro.data["subtasks"][s]["x"][r, : k_end + 1]
            finite = np.isfinite(path).all(1)
            path = path[finite]
            cmp = compare_paths(path, demo_path, n=int(cfg.evaluate.n_resample))
            dist = np.linalg.norm(path, axis=1)
            final = float(dist[-1])
            outside = np.flatnonzero(dist >= tol)
            t_conv = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < len(dist) else (
                0.0 if not outside.size else None)
            rows.append({
                "rollout": r, "demo": int(di), "subtask": s, "dtw": cmp["dtw"],
                "dtw_per_point": cmp["dtw"] / int(cfg.evaluate.n_resample), "frechet": cmp["frechet"],
                "swept_area": cmp["swept_area"], "final_distance": final, "arrived": bool(final < tol),
                "time_to_arrive": t_conv, "horizon": float(hz), "stop_reason": str(ro.data["stop_reason"][r]),
            })
    return rows


def evaluate_robot(demos: Any, ro: Any, cfg: Any) -> tuple[list[dict], list[dict]]:
    """Robot rollouts: (per rollout × control point rows, per rollout rows).

    Per control point (m): ``final_distance`` to its goal at the stop, ``dtw`` / ``dtw_per_point``
    to the *nearest* demonstration (``dtw_own``: to the demo the start came from), Fréchet to the
    nearest; ``dtw_aligned_per_point``: per point to the nearest demo translated to end at the
    goal (the shape alone, without the demos' end-point spread). Per rollout: ``success`` (every
    control point within ``evaluate.success_tolerance`` at the stop, no collision, no joint-limit
    or velocity violation, not diverged),
    ``time_to_arrive`` (s, first time after which every point stays within the tolerance),
    ``min_clearance`` (m, over the obstacles), ``min_joint_margin`` (rad), ``orientation_error_deg``
    (angle between the final and the demonstrated fingertip axis, when both fingertips are
    recorded), ``target_contact_s`` (s touching a target body: intended contact, not a collision),
    ``contact_bodies``, ``stop_reason``.
    """
    n = int(cfg.evaluate.n_resample)
    tol = float(cfg.evaluate.success_tolerance)
    t = np.asarray(ro.data["t"])
    subs = list(ro.attrs["subtasks"])
    shifts = {s: np.asarray(ro.attrs["goal_shift"][s]) for s in subs}
    demo_paths = {s: _DemoPaths.of(demos, s, shifts[s]) for s in subs}
    contacts = _Contacts.of(ro, cfg)
    clearance = np.asarray(ro.data["clearance"]) if "clearance" in ro.data else None
    rows, per_rollout = [], []
    for r, di in enumerate(np.asarray(ro.data["demo_index"])):
        finals: dict[str, np.ndarray] = {}
        dist_t = []
        for s in subs:
            x = np.asarray(ro.data["subtasks"][s]["x"][r])
            keep = np.isfinite(x).all(1)
            finals[s] = x[keep][-1]
            dist_t.append(np.where(keep, np.linalg.norm(np.where(keep[:, None], x, 0.0), axis=1), np.nan))
            rows.append(_point_row(ro, r, int(di), s, x[keep], demo_paths[s], n, tol))
        why = str(ro.data["stop_reason"][r])
        margin = float(np.asarray(ro.data["joint_margin"])[r])
        within = all(np.linalg.norm(v) < tol for v in finals.values())
        clear = None
        if clearance is not None and clearance.shape[-1] and np.isfinite(clearance[r]).any():
            clear = float(np.nanmin(clearance[r]))
        names, on_target = contacts.of_rollout(r)
        dyn_row = _dynamics_row(ro, r)
        closed = all(dyn_row.get(f"{a}_closed", True) for a in (ro.data.get("objects") or {}))
        per_rollout.append({
            "rollout": r, "demo": int(di),
            "success": bool(within and why in ("settled", "timeout") and margin >= 0 and closed),
            "stop_reason": why, "stop_time": float(ro.data["stop_time"][r]),
            "time_to_arrive": _time_to_arrive(dist_t, t, tol),
            "max_final_distance": float(max(np.linalg.norm(v) for v in finals.values())),
            "min_clearance": clear, "min_joint_margin": margin,
            "max_speed_ratio": float(np.asarray(ro.data["max_speed_ratio"])[r]),
            "orientation_error_deg": _orientation_error(finals, shifts),
            # s: how long the hand touched a target (the drawer front: intended), from the contact checks
            "target_contact_s": len(on_target) / contacts.check_hz,
            "contact_bodies": sorted(set(names)),
            **dyn_row,
        })
    return rows, per_rollout


class _DemoPaths(NamedTuple):
    """One control point's demonstrated paths, (T_k, 3) m each, object frame."""

    about_goal: list[np.ndarray]  # about the leaf's goal (the mean end point), as the rollouts are
    aligned: list[np.ndarray]  # each translated to end at the goal: the shape alone, without the end points' spread

    @classmethod
    def of(cls, demos: Any, s: str, shift: np.ndarray) -> _DemoPaths:
        """Control point ``s``'s paths of a ``demos`` artifact; ``shift`` (3,) m its leaf's goal shift."""
        sub_d = demos.data["subtasks"][s]
        paths = split(sub_d["raw_x"], sub_d["raw_offsets"])
        return cls([p + sub_d["shift"][i] - shift for i, p in enumerate(paths)], paths)


def _point_row(ro: Any, r: int, di: int, s: str, path: np.ndarray, demo_paths: _DemoPaths, n: int,
               tol: float) -> dict:
    """Rollout ``r`` (started from demo ``di``; -1: none)'s row for control point ``s``: ``path`` (S, 3) m its
    finite samples, about the goal; ``n`` points the paths are resampled to; ``tol`` m."""
    cmps = [compare_paths(path, dp, n=n) for dp in demo_paths.about_goal]
    best = int(np.argmin([c["dtw"] for c in cmps]))
    aligned = min(compare_paths(path, dp, n=n)["dtw"] for dp in demo_paths.aligned)
    return {"rollout": r, "demo": di, "subtask": s, "dtw": cmps[best]["dtw"],
            "dtw_per_point": cmps[best]["dtw"] / n, "nearest_demo": best,
            "dtw_aligned_per_point": aligned / n,
            "dtw_own": cmps[di]["dtw"] / n if di >= 0 else None,
            "frechet": cmps[best]["frechet"], "swept_area": cmps[best]["swept_area"],
            "final_distance": float(np.linalg.norm(path[-1])),
            "arrived": bool(np.linalg.norm(path[-1]) < tol),
            "horizon": float(ro.data["horizon"][r]), "stop_reason": str(ro.data["stop_reason"][r])}


def _time_to_arrive(dist_t: list[np.ndarray], t: np.ndarray, tol: float) -> float | None:
    """s: the first sample time after which every control point stays within ``tol`` m of its goal (0: from the
    start; None: never). ``dist_t``: per point (S,) m its distance per sample, NaN after the stop."""
    d_all = np.fmax.reduce(np.stack(dist_t), axis=0)  # (S,) worst point per sample (NaN after the stop)
    valid = np.isfinite(d_all)
    outside = np.flatnonzero(valid & (d_all >= tol))
    last_valid = np.flatnonzero(valid)[-1]
    return None if outside.size and outside[-1] >= last_valid else (
        float(t[outside[-1] + 1]) if outside.size else 0.0)


def _orientation_error(finals: dict[str, np.ndarray], shifts: dict[str, np.ndarray]) -> float | None:
    """Degrees between the final and the demonstrated fingertip axis (finger_right -> finger_left), or None
    without both fingertips. ``finals``: each point's last position about its goal; ``shifts``: the goals, m."""
    if "finger_left" not in finals or "finger_right" not in finals:
        return None
    goal_axis = shifts["finger_left"] - shifts["finger_right"]
    axis = finals["finger_left"] + shifts["finger_left"] - finals["finger_right"] - shifts["finger_right"]
    cosang = float(np.dot(goal_axis, axis) / (np.linalg.norm(goal_axis) * np.linalg.norm(axis)))
    return float(np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0))))


class _Contacts(NamedTuple):
    """The contact checks' records of a rollouts artifact (one per contact found, every rollout together)."""

    rollout: np.ndarray  # (N,) int, the rollout of each contact
    body: np.ndarray  # (N,) the body touched (bytes or str)
    time: np.ndarray  # (N,) s
    roles: dict[str, str]  # body name -> its role in the scene (target, obstacle, ...)
    check_hz: float  # Hz, the rate of the contact checks

    @classmethod
    def of(cls, ro: Any, cfg: Any) -> _Contacts:
        contacts = ro.data.get("contacts", {})
        roles = {str(k): str(v) for k, v in (ro.attrs.get("objects") or {}).items()}  # body name -> role
        check_hz = float((ro.attrs.get("rates_hz") or {}).get("scene_checks", cfg.simulate.check_rate))
        return cls(np.asarray(contacts.get("rollout", np.zeros(0, dtype=np.int64))),
                   np.asarray(contacts.get("body", [])), np.asarray(contacts.get("time", np.zeros(0))), roles, check_hz)

    def of_rollout(self, r: int) -> tuple[list[str], set[float]]:
        """Rollout ``r``'s bodies touched (one name per contact) and the check times (s) it touched a target."""
        mine = self.rollout == r
        bodies = self.body[mine] if self.rollout.size else np.zeros(0)
        names = [b.decode() if isinstance(b, bytes) else str(b) for b in bodies]
        times = self.time[mine] if self.rollout.size else np.zeros(0)
        return names, {float(tk) for tk, b in zip(times, names, strict=True) if self.roles.get(b) == "target"}


def _dynamics_row(ro: Any, r: int) -> dict:
    """Per-rollout outcomes of a dynamics run (empty for a kinematic one): each articulation's
    ``<name>_opening_start`` / ``_final`` (m) and ``<name>_closed`` (final opening ≤ its
    ``closed_tolerance``), ``tracking_p50`` / ``tracking_p99`` (rad, max over joints of
    |q − q_desired|, over every control tick), ``clipped_fraction`` (of the control ticks with a
    clipped torque), ``peak_force_<body>`` (N)."""
    if ro.attrs.get("mode") not in ("dynamics", "deploy"):
        return {}
    dyn = ro.data["dynamics"]
    row: dict[str, Any] = {}
    for name, obj in (ro.data.get("objects") or {}).items():
        tol = float(ro.attrs["articulated"][name]["closed_tolerance"])
        final = float(np.asarray(obj["q_final"])[r])
        row[f"{name}_opening_start"] = float(np.asarray(obj["q_start"])[r])
        row[f"{name}_opening_final"] = final
        row[f"{name}_closed"] = bool(final <= tol)
    ticks = int(np.asarray(dyn["n_ticks"])[r])
    row["tracking_p50"] = float(np.asarray(dyn["tracking_p50"])[r])
    row["tracking_p99"] = float(np.asarray(dyn["tracking_p99"])[r])
    row["clipped_fraction"] = float(np.asarray(dyn["n_clipped"])[r]) / max(ticks, 1)
    for body, f in (dyn.get("peak_force") or {}).items():
        row[f"peak_force_{body}"] = float(np.asarray(f)[r])
    return row


def aggregate(df: Any, per_rollout: list[dict], robot: bool, ro: Any) -> tuple[dict, dict]:
    """The ``aggregate`` and ``per_subtask`` summaries of ``metrics.json`` from the per rollout ×
    subtask rows (``df``) and, for robot rollouts, the per-rollout outcomes."""
    import pandas as pd

    agg: dict[str, Any] = {
        "n_rollouts": int(df["rollout"].nunique()),
        "n_arrived": int(df.groupby("rollout")["arrived"].all().sum()),
        "mean_dtw": float(df["dtw"].mean()),
        "mean_dtw_per_point": float(df["dtw_per_point"].mean()),
        "mean_frechet": float(df["frechet"].mean()),
        "mean_swept_area": float(df["swept_area"].mean()),
        "max_final_distance": float(df["final_distance"].max()),
        "mean_final_distance": float(df["final_distance"].mean()),
    }
    if robot:
        pr = pd.DataFrame(per_rollout)
        clear = pr["min_clearance"].dropna()
        orient = pr["orientation_error_deg"].dropna()
        agg.update({
            "n_success": int(pr["success"].sum()), "success_rate": float(pr["success"].mean()),
            "min_joint_margin": float(pr["min_joint_margin"].min()),
            "n_limit_violations": int((pr["min_joint_margin"] < 0).sum()),
            "n_collisions": int((pr["stop_reason"] == "collision").sum()),
            "min_clearance": float(clear.min()) if len(clear) else None,
            "mean_orientation_error_deg": float(orient.mean()) if len(orient) else None,
            "max_orientation_error_deg": float(orient.max()) if len(orient) else None,
            "mean_time_to_arrive": float(pr["time_to_arrive"].dropna().mean())
            if pr["time_to_arrive"].notna().any() else None,
            "stop_reasons": {str(k): int(v) for k, v in pr["stop_reason"].value_counts().items()},
        })
        if ro.attrs.get("mode") == "dynamics":
            for name in ro.data.get("objects") or {}:
                agg[f"n_{name}_closed"] = int(pr[f"{name}_closed"].sum())
                agg[f"max_{name}_opening_final"] = float(pr[f"{name}_opening_final"].max())
            agg["tracking_p50"] = float(pr["tracking_p50"].median())
            agg["max_tracking_p99"] = float(pr["tracking_p99"].max())
            agg["max_clipped_fraction"] = float(pr["clipped_fraction"].max())
            for col in [c for c in pr.columns if c.startswith("peak_force_")]:
                agg[f"max_{col}"] = float(pr[col].max())
    per_sub = {
        s: {"n": int(len(g)), "n_arrived": int(g["arrived"].sum()), "dtw": float(g["dtw"].mean()),
            "dtw_per_point": float(g["dtw_per_point"].mean()), "frechet": float(g["frechet"].mean()),
            "max_final_distance": float(g["final_distance"].max()),
            "mean_final_distance": float(g["final_distance"].mean()),
            **({"dtw_aligned_per_point": float(g["dtw_aligned_per_point"].mean())} if robot else {})}
        for s, g in df.groupby("subtask", sort=False)
    }
    return agg, per_sub
