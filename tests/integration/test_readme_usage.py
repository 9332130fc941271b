"""The README's commands, pasted in order into a fresh folder, work: the set-up command's main job,
then every line of the usage block, each through the real ``rmp`` command.

Smoke-sized, and changed only in that: every ``rmp`` line gets the smoke profile's values as plain
``key=value`` overrides right after its command (read from ``conf/profile/smoke.yaml``, so they do
not make a run a variant and the line's own overrides still win), plus ``simulate.max_starts=1``;
``/tmp/run1`` becomes a folder of the test. The benchmark lines (minutes each) run in the slow test
with their own size options. The GUI line must fail fast with a one-line error when there is no
display, and pass otherwise. A line that breaks fails the test with its text.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import cli_error
from test_cli_lasa import RMP

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()


def _block(title: str, nth: int = 0) -> list[str]:
    """Command lines of the ``nth`` bash block after ``title``: continuations joined, comments dropped."""
    text = README[README.index(title):]
    blocks = re.findall(r"```bash\n(.*?)```", text, flags=re.S)
    lines, cur = [], ""
    for raw in blocks[nth].splitlines():
        cur += raw.rstrip()
        if cur.endswith("\\"):
            cur = cur[:-1] + " "
            continue
        if shlex.split(cur, comments=True):
            lines.append(cur)
        cur = ""
    return lines


def _smoke_overrides() -> list[str]:
    prof = yaml.safe_load((ROOT / "conf/profile/smoke.yaml").read_text())

    def flat(prefix: str, node) -> list[str]:
        if isinstance(node, dict):
            return [o for k, v in node.items() for o in flat(f"{prefix}.{k}" if prefix else str(k), v)]
        return [f"{prefix}={node}"] if "." in prefix else []  # top-level scalars (profile_name) are not keys

    return [*flat("", prof), "simulate.max_starts=1"]


def _argv(line: str, tmp: Path, smoke: bool = True) -> list[str]:
    words = shlex.split(line.replace("/tmp/run1", str(tmp / "run1")), comments=True)
    if words[0] == "python":
        return [sys.executable, *words[1:]]
    assert words[0] == "rmp", line
    cmd, rest = words[1], words[2:]
    extra = _smoke_overrides() if smoke and cmd not in ("report", "shapes", "bench", "new-task") else []
    return [*RMP, cmd, *extra, *rest]


def _run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    return subprocess.run(argv, capture_output=True, text=True, cwd=cwd, timeout=900, env=env)


def _is_bench(line: str) -> bool:
    return line.startswith(("rmp bench", "python benchmarks/"))


def test_readme_main_job_and_usage_block_in_order(tmp_path: Path):
    setup = _block("## Set up and run")[0]
    main_job = setup.split("&&", 1)[1].strip()
    lines = [main_job, *[ln for ln in _block("## Usage") if not _is_bench(ln)]]
    assert len(lines) >= 15, lines
    for k, line in enumerate(lines):
        if k == 1:  # after the main job: the README's Python snippet, pasted as it stands
            snippet = re.search(r"```python\n(.*?)```", README, flags=re.S).group(1)
            res = subprocess.run([sys.executable, "-c", snippet + "\nassert qdd.shape == (7,)\n"], cwd=tmp_path,
                                 capture_output=True, text=True, timeout=300)
            assert res.returncode == 0, f"the README's Python snippet failed:\n{res.stderr[-2000:]}"
        t0 = time.perf_counter()
        res = _run(_argv(line, tmp_path), tmp_path)
        took = time.perf_counter() - t0
        if "simulate.gui=true" in line:  # no display here: a one-line error within seconds, nothing run
            assert len([ln for ln in res.stderr.splitlines() if ln.strip()]) == 1, (line, res.stderr)
            cli_error(res.returncode, res.stderr, "simulate.gui", "DISPLAY")
            assert took < 30, (line, took)
            continue
        assert res.returncode == 0, f"README line failed (exit {res.returncode}): {line}\n{res.stderr[-2000:]}"
    # every variant went to its own folder beside the nominal run, which none of them overwrote
    out = tmp_path / "outputs"
    assert (out / "drawer_closing/report/index.html").is_file()
    for variant in ("drawer_closing/tree-drawer_gripper", "drawer_closing/scenario-drawer_obstacle",
                    "drawer_closing/scenario-perturbed", "drawer_closing/explicit_start",
                    "door_reaching/scenario-door_moved", "drawer_closing/scenario-dynamics",
                    "drawer_closing/scenario-push", "drawer_closing/fine_tune-tree", "franka_reach", "my_task"):
        assert (out / variant / "07_evaluate/metrics.json").is_file(), variant
    assert "variant tree-drawer_gripper" in (out / "drawer_closing/tree-drawer_gripper/report/report.md").read_text()
    dyn = (out / "drawer_closing/scenario-dynamics/07_evaluate/summary.md").read_text()
    assert "drawer closed at the end" in dyn and "torque-controlled" in dyn
    # the bar across the path: its clearance recorded, never touched (tests/integration/test_cli_franka.py
    # checks this same run in detail, marked slow)
    from rmpcli.io import read_artifact

    bar = read_artifact(out / "drawer_closing/scenario-drawer_obstacle/06_simulate/rollouts.h5", "rollouts")
    assert bar.attrs["obstacles"] == ["pole"] and np.nanmin(bar.data["clearance"]) > 0  # m
    # the pushed run: one seeded 20 N push recorded, the drawer still closed, within the torque limits
    # (its physics record in detail: tests/integration/test_cli_dynamics.py, marked slow: this is the same run)
    pushed = out / "drawer_closing/scenario-push"
    row = json.loads((pushed / "07_evaluate/metrics.json").read_text())["per_rollout"][0]
    assert row["drawer_closed"] and row["success"] and row["peak_force_drawer_front"] > 0
    ro = read_artifact(pushed / "06_simulate/rollouts.h5", "rollouts")
    assert np.linalg.norm(ro.data["pushes"]["force"][0]) == pytest.approx(20.0)
    tau, limit = ro.data["dynamics"]["tau_applied"][0], np.asarray(ro.attrs["controller"]["torque_limit"])
    assert np.nanmax(np.abs(tau) / limit) <= 1.0 + 1e-12
    assert not (out / "drawer_closing/watch").exists()  # the refused GUI run left nothing behind


@pytest.mark.slow
def test_readme_benchmark_lines_smoke_sized(tmp_path: Path):
    size = {"rmp bench lasa": ["--shapes", "Angle", "--no-baselines", "--seeds", "none", "profile=smoke"],
            "rmp bench franka": ["--tasks", "drawer_closing", "--seeds", "none", "profile=smoke",
                                 "simulate.max_starts=1"],
            "rmp bench loop": ["--duration", "1"], "rmp bench perf": []}
    for line in [ln for ln in _block("## Usage") if _is_bench(ln)]:
        argv = _argv(line, tmp_path, smoke=False)
        key = next((k for k in size if line.startswith(k)), None)
        res = _run([*argv, *(size[key] if key else [])], tmp_path)
        assert res.returncode == 0, f"README line failed (exit {res.returncode}): {line}\n{res.stderr[-2000:]}"
