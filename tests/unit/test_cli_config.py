"""Variant run folders, ``--cfg job`` and the config keys in ``rmp <stage> --help``."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest
import yaml
from helpers import assert_names
from omegaconf import OmegaConf
from typer.testing import CliRunner

from rmpcli.cli import app
from rmpcli.config.compose import compose
from rmpcli.config.schema import RootCfg
from rmpcli.errors import ConfigError
from rmpcli.stages.keys import STAGE_SECTIONS, field_docs, stage_keys

runner = CliRunner()


@pytest.mark.parametrize("overrides,run_dir,variant", [
    (["task=drawer_closing"], "outputs/drawer_closing", ""),
    (["task=drawer_closing", "tree=drawer"], "outputs/drawer_closing", ""),  # the task's own tree: nominal
    (["task=drawer_closing", "tree=drawer_gripper"], "outputs/drawer_closing/tree-drawer_gripper",
     "tree-drawer_gripper"),
    (["task=door_reaching", "scenario=door_moved"], "outputs/door_reaching/scenario-door_moved",
     "scenario-door_moved"),
    (["task=drawer_closing", "profile=smoke", "metric=identity"],
     "outputs/drawer_closing/metric-identity+profile-smoke", "metric-identity+profile-smoke"),
    (["task=drawer_closing", "variant=mine", "simulate.dt=0.002"], "outputs/drawer_closing/mine", "mine"),
    (["task=drawer_closing", "metric=identity", "run_dir=/tmp/x"], "/tmp/x", "metric-identity"),
    (["task=drawer_closing", "simulate.dt=0.002"], "outputs/drawer_closing", ""),  # a plain key: same run
])
def test_variants_get_their_own_run_folder(overrides, run_dir, variant):
    cfg = compose(overrides)
    assert (cfg.run_dir, cfg.variant) == (run_dir, variant)


def test_variant_choice_is_kept_in_the_config():
    cfg = compose(["task=drawer_closing", "scenario=drawer_obstacle"])
    assert cfg.scenario_name == "drawer_obstacle" and "obstacle" in cfg.tree.leaves


def test_a_key_only_the_chosen_variant_has_can_be_overridden():
    """The variant's name is found by composing the command line without its groups; a value override of a
    key that only the chosen group's config declares (the obstacle tree's pole) used to be refused there as
    an unknown key."""
    cfg = compose(["task=drawer_closing", "scenario=drawer_obstacle", "tree.obstacles.pole.radius=0.05",
                   "tree.leaves.obstacle.active_distance=0.15"])
    assert cfg.tree.obstacles.pole.radius == 0.05 and cfg.tree.leaves.obstacle.active_distance == 0.15
    assert cfg.variant == "scenario-drawer_obstacle"
    with pytest.raises(ConfigError, match="tree.obstacles.pole.radius"):  # without that group it is unknown
        compose(["task=drawer_closing", "tree.obstacles.pole.radius=0.05"])


def test_cfg_job_prints_the_composed_config_and_does_nothing(tmp_path: Path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, ["run", "task=drawer_closing", "tree=drawer_gripper", "--cfg", "job"])
    assert res.exit_code == 0, res.output
    printed = yaml.safe_load(res.output)
    want = OmegaConf.to_container(compose(["task=drawer_closing", "tree=drawer_gripper"]), resolve=True)
    assert printed == want
    assert not (tmp_path / "outputs").exists()
    res = runner.invoke(app, ["simulate", "--cfg", "hydra"])
    assert res.exit_code != 0 and "--cfg job" in str(res.exception)


@pytest.mark.parametrize("stage", [s for s in STAGE_SECTIONS if s != "run"])
def test_stage_help_lists_every_key_of_its_sections_with_default_and_unit(stage):
    res = runner.invoke(app, [stage.replace("_", "-"), "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    assert "<bool>" not in res.output
    cfg = compose([])
    for section in STAGE_SECTIONS[stage]:
        cls = type(getattr(RootCfg(), section))
        docs = field_docs(cls)
        for f in dataclasses.fields(cls):
            value = cfg[section][f.name]
            if OmegaConf.is_dict(value):
                continue
            key = f"{section}.{f.name}"
            assert key in res.output, key
            assert f.name in docs, f"{key} has no comment (unit and meaning) in rmpcli/config/schema.py"
    rows = {k: (v, d) for k, v, d in stage_keys(stage, cfg)}
    if stage == "fit_metric":  # the default task's composed value, with the schema's comment
        assert rows["metric.lr"] == ("0.005", "Adam learning rate (dimensionless, on the network weights)")
    if stage == "simulate":
        assert rows["simulate.dt"][1].startswith("s,")


def test_a_run_refused_before_its_first_stage_leaves_nothing_behind(tmp_path: Path):
    from rmpcli.errors import RmpError

    run = tmp_path / "new" / "run"
    res = runner.invoke(app, ["run", "task=drawer_closing", f"task.demos={tmp_path / 'missing'}", "--run-dir",
                              str(run)])
    assert isinstance(res.exception, RmpError)
    assert_names(res.exception, "task.demos", tmp_path / "missing")
    assert not (tmp_path / "new").exists()  # no rmp.log, no empty folders
    (tmp_path / "kept").mkdir()  # a folder that was there before is kept, and stays empty
    res = runner.invoke(app, ["run", "task=drawer_closing", f"task.demos={tmp_path / 'missing'}", "--run-dir",
                              str(tmp_path / "kept")])
    assert isinstance(res.exception, RmpError) and list((tmp_path / "kept").iterdir()) == []


@pytest.mark.parametrize("task", sorted(p.stem for p in (Path(__file__).resolve().parents[2] / "conf/task").glob(
    "*.yaml")))
def test_every_schema_key_of_every_task_can_be_overridden(task):
    """Hydra refuses an override of a key its composed config lacks: with the schema (RootCfg, registered
    as ``rmp_schema``) first in config.yaml's defaults, every field of every section is there for every
    task, though the YAML files hold only what differs from the schema's defaults."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from rmpcli.config.compose import compose, config_dir, register_schema
    from rmpcli.config.schema import RootCfg

    register_schema()
    with initialize_config_dir(config_dir=str(config_dir()), version_base=None):
        raw = hydra_compose(config_name="config", overrides=[f"task={task}"])
    keys = [(sec.name, f.name) for sec in dataclasses.fields(RootCfg) if dataclasses.is_dataclass(sec.default_factory)
            for f in dataclasses.fields(sec.default_factory)]
    assert len(keys) > 80  # every section's fields (task, simulate, metric, ...)
    missing = [f"{a}.{b}" for a, b in keys if b not in raw[a]]
    assert not missing, f"task={task} composes without {missing}"
    # and an override of a key no YAML file writes goes through
    assert compose([f"task={task}", "simulate.kp=400", "fit_potential.goal_weight=10"]).simulate.kp == 400


def test_simulate_speed_on_a_robot_task_is_refused_naming_the_leaf_key():
    """On a robot task the learned leaves' speed is set per leaf (tree.leaves.<leaf>.speed);
    simulate.speed used to be ignored there without a word."""
    with pytest.raises(ConfigError) as exc:
        compose(["task=drawer_closing", "simulate.speed=0.15"])
    assert_names(exc.value, "simulate.speed", "0.15", "tree.leaves.<leaf>.speed")
    assert compose(["task=lasa", "simulate.speed=0.15"]).simulate.speed == 0.15


def test_the_residual_warp_is_refused_where_rollouts_run_in_the_training_frame():
    """Point rollouts (robot=point: LASA) start in the frame the leaves were trained in, so a warp
    onto it would be applied to nothing; the option is for robot tasks."""
    with pytest.raises(ConfigError) as exc:
        compose(["task=lasa", "metric.warp.type=residual"])
    assert_names(exc.value, "metric.warp.type", "residual", "robot=panda")
    assert compose(["task=drawer_closing", "metric.warp.type=residual"]).metric.warp.type == "residual"


def _command_names() -> list[str]:
    import typer.main

    group = typer.main.get_command(app)
    return sorted(group.commands)  # type: ignore[attr-defined]


@pytest.mark.parametrize("command", _command_names())
def test_every_command_help_renders(command):
    """`rmp run --help` once crashed: a key's doc held "[/<variant>]", which rich read as markup."""
    res = runner.invoke(app, [command, "--help"], env={"COLUMNS": "120"})
    assert res.exit_code == 0, res.output + repr(res.exception)
    assert "Usage" in res.output


def test_a_key_inside_a_free_form_section_is_deleted_and_a_misspelt_one_is_refused():
    """``~tree.leaves.X`` removes a leaf the YAML declares (tree and task.scene are the YAML's content, not
    schema fields that could only be reset); a key neither the schema nor the YAML has is refused."""
    base = compose(["task=drawer_closing"])
    assert "avoid_cabinet" in base.tree.leaves and "cabinet" in base.tree.obstacles
    cfg = compose(["task=drawer_closing", "task.scene=null", "~tree.obstacles.cabinet", "~tree.leaves.avoid_cabinet",
                   "~tree.leaves.damping"])
    assert set(cfg.tree.leaves) == set(base.tree.leaves) - {"avoid_cabinet", "damping"}
    assert "cabinet" not in cfg.tree.obstacles and "joint_limits" in cfg.tree.leaves
    one = compose(["task=drawer_closing", "~task.scene.drawer_front"])
    assert set(one.task.scene) == {"cabinet"}
    for bad in ("~tree.leaves.avoid_cabnet", "~tree.nothing.here", "~task.sceen"):
        with pytest.raises(ConfigError) as exc:
            compose(["task=drawer_closing", bad])
        assert_names(exc.value, bad)


@pytest.mark.parametrize("folder", ["/tmp/my run (v2)", "/tmp/a,b=c [x]", "/tmp/it's {here}"])
def test_a_run_folder_with_grammar_characters_is_taken_as_it_is(folder: str):
    """--run-dir becomes a quoted override: parentheses, commas, brackets, '=' and quotes in a folder name used
    to stop the command with Hydra's "mismatched input '('"."""
    res = runner.invoke(app, ["preprocess", "task=lasa", "--run-dir", folder, "--cfg", "job"])
    assert res.exit_code == 0, res.output
    assert yaml.safe_load(res.output)["run_dir"] == folder


@pytest.mark.parametrize("bad,close", [("potental.sigma=0.1", "potential.sigma"), ("simulate.dtt=0.1", "simulate.dt"),
                                       ("metric.warp.typ=residual", "metric.warp.type")])
def test_a_misspelt_key_gets_the_closest_real_one(bad: str, close: str):
    with pytest.raises(ConfigError) as exc:
        compose([bad])
    # the key typed, and the suggestion: a whole key (simulate.dt is not the start of simulate.dtt)
    assert_names(exc.value, f"'{bad.split('=')[0]}'", re.compile(rf"{re.escape(close)}\b(?!\.)"))
    with pytest.raises(ConfigError) as exc:  # nothing close: no guess, the key typed is the only one named
        compose(["zzz.qqq=1"])
    assert re.findall(r"[\w<>~+]+(?:\.[\w<>]+)+", assert_names(exc.value, "'zzz.qqq'")) == ["zzz.qqq"]
