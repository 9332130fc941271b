"""The bad-input catalogue (docs/errors.md): every user error exits non-zero with one line naming
the file, field or value and what is valid, no traceback, and writes or overwrites nothing.

Runs ``rmpcli.cli.main`` in-process (the console script's entry point) to keep it fast; the
subprocess path is covered by test_cli_lasa.py.
"""

from __future__ import annotations

import re
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_names, cli_error, number

from rmpcli.cli import main
from rmpcli.io import Artifact, write_artifact

REPO = Path(__file__).resolve().parents[2]
DRAWER = REPO / "data/franka/drawer_closing"


def run_cli(args: list[str], capsys, monkeypatch) -> str:
    """Run ``rmp ARGS``; assert a user error and return its one line."""
    monkeypatch.setattr(sys, "argv", ["rmp", *args])
    with pytest.raises(SystemExit) as exc:
        main()
    err = capsys.readouterr().err
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 1, err  # the error line, and nothing else
    return cli_error(exc.value.code, err)  # exit 2, no traceback


def _rows(n: int = 60, phase: float = 0.0, end: tuple[float, float] = (0.0, 0.0)) -> list[str]:
    t = np.linspace(0, 2, n)
    x = 30 * np.cos(np.pi * t / 2 + phase) - 30 * np.cos(np.pi + phase) + end[0]
    y = 20 * np.sin(np.pi * t / 2) - 20 * np.sin(np.pi) + end[1]
    return [f"{a:.6f},{b:.6f},{c:.6f}" for a, b, c in zip(t, x, y, strict=True)]


def _folder(tmp: Path, files: dict[str, str]) -> Path:
    d = tmp / "demos"
    d.mkdir(exist_ok=True)
    for name, text in files.items():
        (d / name).write_text(text)
    return d


def _good(tmp: Path, n_files: int = 3, **kw) -> Path:
    return _folder(tmp, {f"demo_{i:02d}.csv": "t,x,y\n" + "\n".join(_rows(phase=0.05 * i, **kw)) + "\n"
                         for i in range(n_files)})


def _with_row(tmp: Path, row_index: int, row: str) -> Path:
    d = _good(tmp)
    rows = _rows(phase=0.05)
    rows[row_index] = row
    (d / "demo_01.csv").write_text("t,x,y\n" + "\n".join(rows) + "\n")
    return d


POINT = ["task.source=point", "task.name=mine"]

# case id -> (build inputs in tmp -> (args, run_dir), what the message must name: helpers.assert_names, with the
# tmp folder written <tmp>)
Case = Callable[[Path], tuple[list[str], Path]]


def _pre(tmp: Path, demos: Path | str, *extra: str) -> tuple[list[str], Path]:
    run = tmp / "run"
    return ["preprocess", *POINT, f"task.demos={demos}", *extra, "--run-dir", str(run)], run


D00, D01 = "<tmp>/demos/demo_00.csv", "<tmp>/demos/demo_01.csv"
DEMO_CASES: dict[str, tuple[Case, list]] = {
    "demo_folder_missing": (lambda t: _pre(t, t / "nowhere"), ["task.demos", "<tmp>/nowhere"]),
    "demo_folder_empty": (lambda t: _pre(t, _folder(t, {})), ["<tmp>/demos", "*.csv"]),
    "demo_file_empty": (lambda t: _pre(t, _folder(t, {"demo_00.csv": "", "demo_01.csv": ""})), [D00, "empty"]),
    "wrong_column_count": (lambda t: _pre(t, _with_row(t, 5, "0.169492,1.0,2.0,3.0")),
                           [D01, "row 7", number(4), number(3)]),  # the cells it has, those expected
    "non_numeric": (lambda t: _pre(t, _with_row(t, 5, "0.169492,abc,2.0")), [D01, "row 7", "'x'", "'abc'"]),
    "nan": (lambda t: _pre(t, _with_row(t, 5, "0.169492,nan,2.0")), [D01, "row 7", "'x'", "'nan'"]),
    "inf": (lambda t: _pre(t, _with_row(t, 5, "0.169492,1.0,inf")), [D01, "row 7", "'y'", "'inf'"]),
    "non_increasing_time": (lambda t: _pre(t, _with_row(t, 5, "0.0,1.0,2.0")),
                            [D01, "row 7", number("0.0"), "row 6", "0.135593", "increasing"]),
    "fewer_samples_than_window": (
        lambda t: _pre(t, _folder(t, {"demo_00.csv": "t,x,y\n" + "\n".join(_rows(n=9)) + "\n",
                                      "demo_01.csv": "t,x,y\n" + "\n".join(_rows(n=60)) + "\n"})),
        [D00, number(9), number(15), "preprocess.smooth_window"]),
    "single_demo": (lambda t: _pre(t, _good(t, n_files=1)), [number(1), "preprocess.min_demos", number(2)]),
    "endpoints_disagree": (
        lambda t: _pre(t, _folder(t, {"demo_00.csv": "t,x,y\n" + "\n".join(_rows()) + "\n",
                                      "demo_01.csv": "t,x,y\n" + "\n".join(_rows(end=(40.0, 0.0))) + "\n"}),
                       "preprocess.endpoint_tolerance=5"),
        ["preprocess.endpoint_tolerance", number(5), "demo_01=20", "spread 40"]),
}


@pytest.mark.parametrize("case", list(DEMO_CASES))
def test_bad_demonstrations(case: str, tmp_path: Path, capsys, monkeypatch):
    build, parts = DEMO_CASES[case]
    args, run = build(tmp_path)
    assert_names(run_cli(args, capsys, monkeypatch).replace(str(tmp_path), "<tmp>"), *parts)
    assert not run.exists()  # nothing written


def test_joint_values_outside_limits(tmp_path: Path, capsys, monkeypatch):
    d = tmp_path / "demos"
    d.mkdir()
    for f in sorted(DRAWER.glob("demo_0[0-2].csv")):
        shutil.copy(f, d / f.name)
    lines = (d / "demo_02.csv").read_text().splitlines()
    cells = lines[3].split(",")
    cells[6] = "-0.5"  # q6 below its limit -0.0175 rad
    lines[3] = ",".join(cells)
    (d / "demo_02.csv").write_text("\n".join(lines) + "\n")
    msg = run_cli(["preprocess", "task=drawer_closing", f"task.demos={d}", "--run-dir", str(tmp_path / "r")],
                  capsys, monkeypatch)
    assert "demo_02.csv" in msg and "q6" in msg and "-0.0175" in msg and "robot.lower" in msg
    assert not (tmp_path / "r").exists()


@pytest.fixture()
def lasa_run(tmp_path: Path, monkeypatch) -> Path:
    """A LASA run folder with preprocess and select-nominal done (smoke profile)."""
    run = tmp_path / "lasa"
    for stage in ("preprocess", "select-nominal"):
        monkeypatch.setattr(sys, "argv", ["rmp", stage, "profile=smoke", "--run-dir", str(run), "-q"])
        with pytest.raises(SystemExit) as exc:
            main()
        assert exc.value.code in (0, None)
    return run


def _artifact_case(run: Path, kind: str) -> None:
    demos = run / "01_preprocess/demos.h5"
    if kind == "truncated":
        data = demos.read_bytes()
        demos.write_bytes(data[: len(data) // 2])
    elif kind == "wrong_kind":
        shutil.copy(run / "02_select_nominal/nominal.h5", demos)
    elif kind == "newer_schema":
        write_artifact(demos, Artifact("demos", 99, {"task": "lasa_Sshape"}, {"x": np.zeros(3)}, {}), force=True,
                       layout=False)  # a future layout: refused on its version before its layout


@pytest.mark.parametrize("kind,needles", [
    ("truncated", ["demos.h5", "truncated"]),
    ("wrong_kind", ["demos.h5", "nominal", "demos"]),
    ("newer_schema", ["demos.h5", "99", "newer"]),
])
def test_bad_artifacts(kind: str, needles: list[str], lasa_run: Path, capsys, monkeypatch):
    _artifact_case(lasa_run, kind)
    before = (lasa_run / "02_select_nominal/nominal.h5").read_bytes()
    msg = run_cli(["select-nominal", "profile=smoke", "--run-dir", str(lasa_run), "--force"], capsys, monkeypatch)
    for n in needles:
        assert n in msg, msg
    assert (lasa_run / "02_select_nominal/nominal.h5").read_bytes() == before  # not overwritten


def test_artifact_of_another_task_or_robot(lasa_run: Path, capsys, monkeypatch):
    before = (lasa_run / "02_select_nominal/nominal.h5").read_bytes()
    msg = run_cli(["select-nominal", "task.shape=Angle", "task.name=lasa_Angle", "--run-dir", str(lasa_run),
                   "--force"], capsys, monkeypatch)
    assert "lasa_Sshape" in msg and "task=lasa_Angle" in msg
    msg = run_cli(["select-nominal", "robot=panda", "--run-dir", str(lasa_run), "--force"], capsys, monkeypatch)
    assert "robot=panda" in msg and "'point'" in msg
    assert (lasa_run / "02_select_nominal/nominal.h5").read_bytes() == before


def test_existing_output_is_refused_without_force(lasa_run: Path, capsys, monkeypatch):
    before = (lasa_run / "02_select_nominal/nominal.h5").read_bytes()
    msg = run_cli(["select-nominal", "profile=smoke", "--run-dir", str(lasa_run)], capsys, monkeypatch)
    assert "nominal.h5" in msg and "--force" in msg
    assert (lasa_run / "02_select_nominal/nominal.h5").read_bytes() == before


@pytest.mark.parametrize("override,needles", [
    ("robot.control_points.gripper.link=panda_foot", ["robot.control_points.gripper.link", "panda_hand"]),
    ("tree.leaves.gripper.type=lerned", ["tree.leaves.gripper", "learned"]),
    ("+tree.leaves.damping.gian=1.0", ["tree.leaves.damping", "'gian'", "gain"]),
    ("+tree.leaves.avoid={type:collision,obstacle:wall}", ["tree.leaves.avoid.obstacle", "wall"]),
])
def test_bad_tree_specs(override: str, needles: list[str], tmp_path: Path, capsys, monkeypatch):
    run = tmp_path / "r"
    msg = run_cli(["build-tree", "task=drawer_closing", override, "--run-dir", str(run)], capsys, monkeypatch)
    for n in needles:
        assert n in msg, msg
    assert not run.exists()


def test_learned_leaf_without_its_artifact(tmp_path: Path, capsys, monkeypatch):
    run = tmp_path / "r"
    monkeypatch.setattr(sys, "argv", ["rmp", "preprocess", "task=drawer_closing", "profile=smoke",
                                      "task.control_points=[gripper]", "--run-dir", str(run), "-q"])
    with pytest.raises(SystemExit) as exc:
        main()
    assert exc.value.code in (0, None)
    msg = run_cli(["build-tree", "task=drawer_closing", "task.control_points=[gripper]", "--run-dir", str(run)],
                  capsys, monkeypatch)
    assert "potential.h5" in msg and "rmp fit-potential" in msg
    assert not (run / "05_build_tree").exists()


@pytest.mark.parametrize("override,parts", [  # the key, the value, and what is valid
    ("task.shpe=Angle", ["task.shpe"]),
    ("metric.lr=fast", ["metric.lr", "'fast'", "Float"]),
    ("seed=abc", ["seed", "'abc'", "Integer"]),
    ("task.units=cm", ["task.units", "'cm'", re.compile(r"\bm\b"), "mm"]),
    ("threads=0", ["threads=0"]),  # not fit_metric.threads, which the user did not type (below)
    ("simulate.dt=-1", ["simulate.dt", "-1", "> 0"]),
    ("metric.path.step=0.5", ["metric.path.step", "0.5", "metric.path.window=0.25"]),
    ("metric.loss=l2", ["metric.loss", "'l2'", "metric.criterion=l2"]),
    ("metric.warp.slope=1.2", ["metric.warp.slope", "1.2", "< 1"]),
    ("metric.warp.type=residual", ["metric.warp.type", "'residual'", "robot=panda"]),  # the default task is LASA
    ("~task.sceen", ["~task.sceen"]),
    ("potential.sigma=wide", ["potential.sigma", "'wide'", "auto"]),
])
def test_bad_overrides(override: str, parts: list, tmp_path: Path, capsys, monkeypatch):
    msg = assert_names(run_cli(["run", override, "--run-dir", str(tmp_path / "r")], capsys, monkeypatch), *parts)
    assert "fit_metric.threads" not in msg
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("overrides,parts", [  # the key, the value, and what is valid
    (["simulate.hand_rate=1000", "simulate.dt=0.005"], ["simulate.hand_rate", "1000", "simulate.dt", "0.005",
                                                        number(200)]),  # ... and the highest rate that fits
    (["simulate.learned_rate=30"], ["simulate.learned_rate", number(30), "simulate.dt"]),
    (["tree.leaves.gripper.type=lerned"], ["tree.leaves.gripper.type", "'lerned'", "'learned'"]),  # the suggestion
    (["+tree.leaves.avoid={type:collision,obstacle:wall}"], ["tree.leaves.avoid.obstacle", "'wall'",
                                                             "tree.obstacles", "cabinet"]),
    (["simulate.events=[{type:explode,at:1.0}]"], ["simulate.events[0].type", "'explode'", "move_object",
                                                   "add_obstacle"]),
    (["task.scene.drawer_front.shape=cone"], ["task.scene.drawer_front.shape", "'cone'", "box"]),
    (["simulate.starts=explicit"], ["simulate.start_q"]),
    (["scenario=dynamics", "simulate.pushes=[{force:20}]"], ["simulate.pushes[0]", "at_fraction"]),
    # a leaf's numbers together and an obstacle's values: these failed in build-tree, after the fits
    (["+tree.leaves.joint_limits.min_distance=0.5"], ["tree.leaves.joint_limits", "min_distance", "0.5",
                                                      "active_distance", "0.2"]),
    (["scenario=drawer_obstacle", "tree.obstacles.pole.radius=-0.01"], ["tree.obstacles.pole", "radius", "-0.01",
                                                                        "> 0"]),
    (["tree.leaves.joint_limits.min_distance=0.5"], ["'tree.leaves.joint_limits.min_distance'",
                                                     "+tree.leaves.joint_limits.min_distance="]),  # the + form
    # an obstacle taken from the scene: a body it does not have, other fields beside it, a frame that is not one
    (["+tree.obstacles.c={scene:cupboard}"], ["tree.obstacles.c.scene", "'cupboard'", "task.scene", "drawer_front",
                                              "cabinet", "~tree.obstacles.c"]),  # ... and how to drop it
    (["task.scene=null"], ["tree.obstacles.cabinet.scene", "'cabinet'", "task.scene", "~tree.obstacles.cabinet",
                           "~tree.leaves.avoid_cabinet"]),
    (["+tree.obstacles.c={scene:cabinet,radius:0.1}"], ["tree.obstacles.c", "'scene'", "radius"]),
    (["scenario=drawer_obstacle", "+tree.obstacles.pole.frame=drawer"], ["tree.obstacles.pole.frame", "'drawer'",
                                                                         "base", "object"]),
    (["+tree.obstacles.x={shape:sphere,center:[0.5,0.4,0.3],radius:0.05,scene:cabinet}"],
     ["tree.obstacles.x", "scene", "shape"]),  # the two ways to declare it, of which it gave both
])
def test_rules_across_sections_fail_before_any_stage(overrides: list[str], parts: list, tmp_path: Path, capsys,
                                                     monkeypatch):
    """These used to fail only in build-tree or simulate, after a minute of fitting (rmpcli/stages/preflight.py)."""
    msg = run_cli(["run", "task=drawer_closing", *overrides, "--run-dir", str(tmp_path / "r")], capsys, monkeypatch)
    assert_names(msg, *parts)
    assert not (tmp_path / "r").exists()  # nothing ran, nothing was written


def test_a_gui_without_a_display_is_refused_at_once(tmp_path: Path, capsys, monkeypatch):
    """simulate.gui=true with no X server used to hang for ever in PyBullet's connect."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    msg = run_cli(["simulate", "task=drawer_closing", "simulate.gui=true", "--run-dir", str(tmp_path / "r")],
                  capsys, monkeypatch)
    assert_names(msg, "simulate.gui", "DISPLAY", "xvfb-run")
    assert not (tmp_path / "r").exists()


def _ok(args: list[str], monkeypatch) -> None:
    monkeypatch.setattr(sys, "argv", ["rmp", *args])
    with pytest.raises(SystemExit) as exc:
        main()
    assert exc.value.code in (0, None)


@pytest.mark.parametrize(("check", "extra"), [("energy_rate", []), ("warp_lipschitz", ["metric.warp.type=residual"])])
def test_build_tree_refuses_an_uncertified_leaf_unless_allowed(check: str, extra: list[str], tmp_path: Path, capsys,
                                                               monkeypatch):
    from rmpcli.io import read_artifact

    run = tmp_path / "r"
    common = ["task=drawer_closing", "profile=smoke", "task.control_points=[gripper]", "tree=drawer_gripper", *extra]
    for stage in ("preprocess", "select-nominal", "fit-potential", "fit-metric"):
        _ok([stage, *common, "--run-dir", str(run), "-q"], monkeypatch)
    metric = run / "04_fit_metric/metric.h5"
    art = read_artifact(metric, "metric")
    assert check in art.attrs["certificate"]["gripper"]
    assert all(c["passed"] for c in art.attrs["certificate"]["gripper"].values())
    art.attrs["certificate"]["gripper"][check].update(value=0.95, passed=False)  # as if it had failed
    write_artifact(metric, art, force=True)
    msg = run_cli(["build-tree", *common, "--run-dir", str(run)], capsys, monkeypatch)
    assert "tree.leaves.gripper" in msg and check in msg and "allow_uncertified" in msg
    assert not (run / "05_build_tree").exists()
    _ok(["build-tree", *common, "--allow-uncertified", "--run-dir", str(run), "-q"], monkeypatch)
    policy = read_artifact(run / "05_build_tree/policy.h5", "policy")
    assert policy.attrs["certificates"]["gripper"][f"metric_{check}"]["passed"] is False  # recorded as such


def test_a_bad_override_in_a_sweep_is_refused_before_the_launcher(tmp_path: Path, capsys, monkeypatch):
    """The first job's config is composed before Hydra's launcher: a misspelt key or a wrong type is one line,
    exit 2, and no sweep folder (Hydra's own message was 7 lines, exit 1, and suggested +task.shpe)."""
    sweep = tmp_path / "sweep"
    for bad, parts in (("task.shpe=x", ["'task.shpe'"]), ("metric.lr=fast", ["metric.lr", "'fast'", "Float"])):
        msg = run_cli(["run", "-m", "seed=0,1", bad, "profile=smoke", "--sweep-dir", str(sweep)], capsys, monkeypatch)
        assert "+task" not in assert_names(msg, *parts), msg
        assert not sweep.exists()


@pytest.mark.parametrize("args,parts", [
    (["task=drawer_closing", "task.units=mm"], ["task.units", "'mm'", "task.source=franka", re.compile(r"\bm\b")]),
    (["task=drawer_closing", "simulate.starts=explicit", "simulate.start_q=[[0,-0.3,0,-2.2,0,2.0,9]]"],
     ["simulate.start_q[0]", "q7", number(9), "[-2.897, 2.897]"]),  # the start, the joint, its value, the limits
    # the shipped gripper paths are in m; the default point task (LASA) is in mm
    (["task.source=point", f"task.demos={REPO / 'data/examples/drawer_gripper_paths'}", "task.name=mine"],
     ["drawer_gripper_paths/demo_00.csv", "preprocess.static_threshold", number(0.5), "mm", number(0.588),
      "task.units=m"]),  # the threshold, the farthest sample, and the setting for a file in metres
])
def test_unit_and_start_errors_name_the_value(args: list[str], parts: list, tmp_path: Path, capsys,
                                              monkeypatch):
    msg = run_cli(["run", *args, "profile=smoke", "--run-dir", str(tmp_path / "r"), "-q"], capsys, monkeypatch)
    assert_names(msg, *parts)
    assert not (tmp_path / "r").exists()


def test_report_on_a_sweep_folder_points_to_sweep(tmp_path: Path, capsys, monkeypatch):
    (tmp_path / "multirun.yaml").write_text("hydra: {}\n")
    msg = run_cli(["report", str(tmp_path)], capsys, monkeypatch)
    assert f"rmp report --sweep {tmp_path}" in msg


def test_report_takes_one_run_two_to_compare_or_a_sweep(tmp_path: Path, capsys, monkeypatch):
    msg = run_cli(["report", "a", "b", "c"], capsys, monkeypatch)
    assert_names(msg, number(3), "a b c", "--sweep")  # how many it got, which, and the sweep form
    msg = run_cli(["report", "--sweep", "a", "b"], capsys, monkeypatch)
    assert_names(msg, number(2), "a b")
    msg = run_cli(["report", str(tmp_path / "a"), str(tmp_path / "b")], capsys, monkeypatch)  # not evaluated
    assert_names(msg, tmp_path / "a/07_evaluate/metrics.json", "rmp run")  # what is missing, what makes it
    assert not (tmp_path / "a").exists()
