"""The stage table: every stage of the pipeline declared once.

Each :class:`Stage` names its module (``rmpcli.stages.<name>``, whose ``run(cfg, force)`` is the
stage), the file it writes in a run folder, the artifact kind of that file, the stages whose
outputs it reads, and its config sections. The CLI's stage commands, ``rmp run``, multiruns,
the benchmarks, the report, ``--help``'s key tables and the staleness checks are all generated
from this table; no stage module imports another.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rmpcli.robots.panda import is_arm


@dataclass(frozen=True)
class Stage:
    name: str  # module name, e.g. fit_metric (the command is fit-metric)
    folder: str  # its subfolder of a run folder, e.g. 04_fit_metric
    file: str  # the file it writes there
    kind: str | None  # artifact kind of that file (None: evaluate's metrics.json)
    reads: tuple[str, ...]  # stages whose outputs it reads
    sections: tuple[str, ...]  # its own config sections (rmp <stage> --help lists their keys)
    also: tuple[str, ...]  # further config keys its output depends on (staleness)
    doc: str  # one line: what it does (the command's help)
    robot_only: bool = False  # runs only for an arm (robot=panda, robot=fr3)

    @property
    def command(self) -> str:
        return self.name.replace("_", "-")

    @property
    def depends(self) -> tuple[str, ...]:
        """The config sections and keys whose values its output depends on directly (upstream ones
        reach it through its inputs' hashes)."""
        return self.sections + self.also

    def path(self, cfg: Any) -> Path:
        return Path(cfg.run_dir) / self.folder / self.file

    def run(self, cfg: Any, force: bool = False) -> Path:
        return importlib.import_module(f"rmpcli.stages.{self.name}").run(cfg, force=force)


#: what fit-metric's certificates read besides its own sections: simulate's leaf rollouts (energy_rate, and the
#: convergence check of point tasks, which decides whether a leaf is refitted) and the arrival tolerance
CONVERGENCE_KEYS = ("robot.name", "simulate.dt", "simulate.horizon_factor", "simulate.damping", "simulate.speed",
                    "simulate.record_every", "evaluate.converge_tolerance")

#: what build-tree's fine-tune through the tree (``build_tree.fit.enabled``) reads besides its own section: its
#: acceptance check rolls the tree out at simulate's rates and judges arrival and DTW as evaluate does, and it
#: recertifies each leaf as fit-metric does. A derived key (:func:`fit_check`): these matter only with the fine-tune on
FIT_CHECK_KEY = "build_tree.fit.check"
FIT_CHECK_KEYS = ("seed", "simulate.dt", "simulate.learned_rate", "simulate.hand_rate", "simulate.horizon_factor",
                  "simulate.record_every", "simulate.stop_tolerance", "simulate.stop_speed",
                  "evaluate.success_tolerance", "evaluate.n_resample", "fit_metric.cert_starts", "fit_metric.cert_dt",
                  "fit_metric.cert_steps", "fit_metric.min_flow_gain")


def fit_check(config: dict) -> dict | None:
    """The values of :data:`FIT_CHECK_KEYS` in a plain ``config`` dict when its fine-tune is on, else None."""
    def get(key: str) -> Any:
        node: Any = config
        for part in key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        return node

    return {k: get(k) for k in FIT_CHECK_KEYS} if get("build_tree.fit.enabled") else None


STAGES: tuple[Stage, ...] = (
    Stage("preprocess", "01_preprocess", "demos.h5", "demos", (), ("task", "preprocess"), ("robot", "seed"),
          "Load demonstrations; remove static segments; smooth; resample; shift to the origin."),
    Stage("select_nominal", "02_select_nominal", "nominal.h5", "nominal", ("preprocess",), ("select_nominal",), (),
          "Pairwise DTW between demonstrations; the nominal has the least mean DTW."),
    Stage("fit_potential", "03_fit_potential", "potential.h5", "potential", ("preprocess", "select_nominal"),
          ("potential", "fit_potential"), (), "Fit the potential's biases on the nominal (QP, eq. 7)."),
    Stage("fit_metric", "04_fit_metric", "metric.h5", "metric", ("preprocess", "fit_potential"),
          ("metric", "fit_metric"), (*CONVERGENCE_KEYS, "tree.learned_subtasks"),
          "Fit the Riemannian metric (Cholesky MLP, eq. 8) on all demonstrations."),
    Stage("build_tree", "05_build_tree", "policy.h5", "policy", ("preprocess", "fit_potential", "fit_metric"),
          ("build_tree",), ("tree", "robot", FIT_CHECK_KEY), "Compile the tree YAML and the learned leaves into one "
          "self-contained policy.h5.", robot_only=True),
    Stage("simulate", "06_simulate", "rollouts.h5", "rollouts", ("build_tree",), ("simulate",), (),
          "Roll out the learned leaves (robot=point) or the compiled policy in a PyBullet scene (robot=panda, fr3)."),
    Stage("evaluate", "07_evaluate", "metrics.json", None, ("preprocess", "simulate"), ("evaluate",), (),
          "Compare reproductions with demonstrations: DTW, Fréchet, swept area, convergence."),
)

#: ``rmp deploy``: a stage of its own (its artifact, provenance and --help keys), never run by ``rmp run``
DEPLOY = Stage("deploy", "08_deploy", "rollouts.h5", "rollouts", ("build_tree",), ("deploy",), ("robot",),
               "Run the policy on a Franka (FR3) through libfranka at 1 kHz; record every tick (docs/deploy.md).",
               robot_only=True)

BY_NAME: dict[str, Stage] = {s.name: s for s in (*STAGES, DEPLOY)}
ORDER: tuple[str, ...] = tuple(s.name for s in STAGES)
#: stage -> (subfolder, file) of a run folder (deploy's too: its recording is read by evaluate and report)
STAGE_FILES: dict[str, tuple[str, str]] = {s.name: (s.folder, s.file) for s in (*STAGES, DEPLOY)}
#: stage -> artifact kind written
STAGE_KIND: dict[str, str] = {s.name: s.kind for s in (*STAGES, DEPLOY) if s.kind is not None}


def stage_path(cfg: Any, stage: str) -> Path:
    """The file ``stage`` writes in ``cfg.run_dir``."""
    sub, name = STAGE_FILES[stage]
    return Path(cfg.run_dir) / sub / name


def stages_for(robot: str) -> tuple[Stage, ...]:
    """The stages ``rmp run`` runs for a robot (build-tree only for an arm)."""
    return tuple(s for s in STAGES if is_arm(robot) or not s.robot_only)


def run_stage(name: str, cfg: Any, force: bool = False) -> Path:
    """Run one stage by name (its module's ``run``)."""
    return BY_NAME[name].run(cfg, force=force)
