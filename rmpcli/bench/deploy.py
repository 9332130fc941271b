"""``rmp bench deploy``: ``rmp deploy`` of the drawer and door policies (built for robot=fr3) against
franky-sim (MuJoCo FR3, libfranka protocol) on loopback, from every demo start.

Per deployment: the stop, every control point's final distance to its goal (mm, from the robot's
reported joints), per-tick work p50/p99/max (µs, reading the state to writing the torque), late
ticks (period over 1.5 ms), libfranka's least command success rate, the tracking error p50/p99
(rad). On a machine with two or more cores the simulator runs on core 0 and ``rmp deploy`` on core
1 (``taskset``), as a robot's controller and its workstation are two machines; the report says so.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from rmpcli.errors import RmpError

TASKS = ("drawer_closing", "door_reaching")


def _rmp() -> list[str]:
    exe = shutil.which("rmp")
    return [exe] if exe else [sys.executable, "-m", "rmpcli"]


def _pin(core: int) -> list[str]:
    return ["taskset", "-c", str(core)] if shutil.which("taskset") and (os.cpu_count() or 1) >= 2 else []


def _server(ip: str) -> subprocess.Popen:
    if shutil.which("franky-sim") is None:
        raise RmpError("rmp bench deploy needs franky-sim: pip install -e '.[robot]'")
    proc = subprocess.Popen([*_pin(0), "franky-sim", "-s", "mujoco", "--hostname", ip], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    t0 = time.monotonic()
    while True:
        with socket.socket() as s:
            if s.connect_ex((ip, 1337)) == 0:
                return proc
        if proc.poll() is not None or time.monotonic() - t0 > 60:
            raise RmpError(f"franky-sim did not start on {ip}")
        time.sleep(0.2)


def _row(path: Path) -> dict:
    from rmpcli.io import read_artifact

    ro = read_artifact(path, "rollouts")
    d, a = ro.data, ro.attrs
    work = d["deploy"]["work"][0]
    work = work[np.isfinite(work)] * 1e6
    final = {s: float(np.linalg.norm(d["subtasks"][s]["x"][0, -1]) * 1e3) for s in a["subtasks"]}
    nxt = d["deploy"]["work_next"][0]
    nxt = nxt[np.isfinite(nxt)] * 1e6
    total = (d["deploy"]["work"][0] + np.nan_to_num(d["deploy"]["work_next"][0]))
    total = total[np.isfinite(total)] * 1e6
    return {"stop": str(d["stop_reason"][0]), "t_s": float(d["t"][-1]), "final_mm": final,
            "work_p50_us": float(np.percentile(work, 50)), "work_p99_us": float(np.percentile(work, 99)),
            "work_max_us": float(work.max()), "next_p50_us": float(np.percentile(nxt, 50)),
            "next_p99_us": float(np.percentile(nxt, 99)), "total_p99_us": float(np.percentile(total, 99)),
            "total_max_us": float(total.max()), "late_ticks": int(np.sum(d["deploy"]["period"][0] > 0.0015)),
            "ticks": int(d["dynamics"]["n_ticks"][0]),
            "success_min": float(np.nanmin(d["deploy"]["success_rate"][0])),
            "tracking_p50_rad": float(d["dynamics"]["tracking_p50"][0]),
            "tracking_p99_rad": float(d["dynamics"]["tracking_p99"][0]),
            "message": a["deploy"]["stop_message"]}


def run_deploy_bench(out: Path, tasks: list[str] | None = None, n_starts: int = 6, root: Path | None = None) -> dict:
    root = root or Path("outputs/bench/deploy")
    res: dict = {"pinned": bool(_pin(0)), "cores": os.cpu_count(), "tasks": {}}
    for i, task in enumerate(tasks or TASKS):
        run = root / task
        p = subprocess.run([*_rmp(), "run", f"task={task}", "robot=fr3", "--run-dir", str(run), "--no-report", "-q"],
                           capture_output=True, text=True)
        if p.returncode != 0:
            raise RmpError(f"rmp run task={task} robot=fr3 failed: {p.stderr.strip()[-500:]}")
        ip = f"127.0.{40 + i}.{10 + os.getpid() % 200}"
        server = _server(ip)
        rows = []
        try:
            for k in range(n_starts):
                p = subprocess.run([*_pin(1), *_rmp(), "deploy", f"task={task}", "robot=fr3", f"deploy.robot_ip={ip}",
                                    f"deploy.start=demo:{k}", "--run-dir", str(run), "--force", "-q"],
                                   capture_output=True, text=True)
                row = _row(run / "08_deploy/rollouts.h5") if (run / "08_deploy/rollouts.h5").is_file() else {}
                row.update({"start": k, "exit": p.returncode, "error": p.stderr.strip()[-300:] if p.returncode else ""})
                rows.append(row)
                (run / "08_deploy/rollouts.h5").rename(run / f"08_deploy/rollouts_demo{k}.h5")
        finally:
            server.terminate()
            server.wait(10)
        res["tasks"][task] = rows
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(res, indent=1))
    out.write_text(_markdown(res))
    return res


def _markdown(res: dict) -> str:
    lines = ["# rmp deploy against franky-sim (generated by `rmp bench deploy`)", "",
             "The run's policy (built with `robot=fr3`, default settings) deployed by `rmp deploy` through pylibfranka "
             "0.21 to franky-sim 1.0.4 (MuJoCo FR3) on loopback, from each demo start (the drawer and the door are not "
             "in that simulator: the hand reaches the learned goal in free space). Final error: each control point's "
             "distance to its goal at the stop, from the robot's reported joints by forward kinematics. Work: from "
             "reading the tick's state to writing its torque; after: the policy evaluated for the next tick once the "
             "torque is written (controller `prepare`, reference desired); total: both, which must fit in the 1 ms "
             "tick. "
             + ("The simulator ran on core 0 and rmp deploy on core 1 (taskset)." if res["pinned"] else
                "Simulator and client shared the cores."), ""]
    for task, rows in res["tasks"].items():
        lines += [f"## {task}", "", "| start | stop | t (s) | final error per point (mm) | read-to-write work p50 / "
                  "p99 / max (µs) | after p50 / p99 (µs) | total p99 / max (µs) | late ticks | success min | tracking "
                  "p50 / p99 (mrad) |", "|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if "stop" not in r:
                lines.append(f"| demo {r['start']} | no recording (exit {r['exit']}: {r['error']}) |||||||||")
                continue
            fin = ", ".join(f"{s} {v:.1f}" for s, v in r["final_mm"].items())
            lines.append(f"| demo {r['start']} | {r['stop']} | {r['t_s']:.1f} | {fin} | {r['work_p50_us']:.0f} / "
                         f"{r['work_p99_us']:.0f} / {r['work_max_us']:.0f} | {r['next_p50_us']:.0f} / "
                         f"{r['next_p99_us']:.0f} | {r['total_p99_us']:.0f} / {r['total_max_us']:.0f} | "
                         f"{r['late_ticks']} of {r['ticks']} | "
                         f"{r['success_min']:.3f} | {r['tracking_p50_rad'] * 1e3:.1f} / "
                         f"{r['tracking_p99_rad'] * 1e3:.1f} |")
        lines.append("")
    return "\n".join(lines) + "\n"
