"""The stage table: every stage declared once, with what it reads per task kind; the runner, the CLI,
``rmp run``, ``--help`` and the staleness checks follow it.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rmpcli.inputs import plain
from rmpcli.robots.panda import is_arm

#: the task kinds a stage's reads depend on: a point task; an arm whose tree has learned leaves; an arm whose tree
#: is hand-designed (no learned leaf: the demos give its starts, object poses and a posture's target)
TASK_KINDS = ("point", "robot", "robot_hand")
ARMS = TASK_KINDS[1:]
#: in ``reads``: the stage named by ``evaluate.source`` (simulate, or deploy's recording)
SOURCE = "source"


@dataclass(frozen=True)
class Stage:
    name: str  # module name, e.g. fit_metric (the command is fit-metric)
    folder: str  # its subfolder of a run folder, e.g. 04_fit_metric
    file: str  # the file it writes there
    kind: str | None  # artifact kind of that file (None: evaluate's metrics.json)
    reads: dict[str, tuple[str, ...]]  # task kind -> the stages whose artifacts it reads, in order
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

    def inputs(self, cfg: Any) -> tuple[str, ...]:
        """The stages whose artifacts this stage reads for ``cfg`` (:data:`SOURCE` resolved)."""
        kind = task_kind(cfg)
        if kind not in self.reads:
            raise KeyError(f"stage {self.name} does not run for a {kind} task")
        return tuple(str(cfg.evaluate.source) if r == SOURCE else r for r in self.reads[kind])

    @property
    def module(self) -> Any:
        return importlib.import_module(f"rmpcli.stages.{self.name}")


def task_kind(cfg: Any) -> str:
    """One of :data:`TASK_KINDS` for the composed ``cfg`` (its robot and its tree's leaves)."""
    if not is_arm(cfg.robot.name):
        return "point"
    tree = plain(cfg.tree)
    leaves = tree.get("leaves") if isinstance(tree, dict) else None
    leaves = [lf for lf in (leaves or {}).values() if isinstance(lf, dict)] if isinstance(leaves, dict) else []
    return "robot" if any(lf.get("type") == "learned" for lf in leaves) else "robot_hand"


def _every(*reads: str) -> dict[str, tuple[str, ...]]:
    return dict.fromkeys(TASK_KINDS, reads)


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


_LEARNED = ("preprocess", "fit_potential", "fit_metric")
STAGES: tuple[Stage, ...] = (
    Stage("preprocess", "01_preprocess", "demos.h5", "demos", _every(), ("task", "preprocess"), ("robot", "seed"),
          "Load demonstrations; remove static segments; smooth; resample; shift to the origin."),
    Stage("select_nominal", "02_select_nominal", "nominal.h5", "nominal", _every("preprocess"), ("select_nominal",),
          (), "Pairwise DTW between demonstrations; the nominal has the least mean DTW."),
    Stage("fit_potential", "03_fit_potential", "potential.h5", "potential", _every("preprocess", "select_nominal"),
          ("potential", "fit_potential"), (), "Fit the potential's biases on the nominal (QP, eq. 7)."),
    Stage("fit_metric", "04_fit_metric", "metric.h5", "metric", _every("preprocess", "fit_potential"),
          ("metric", "fit_metric"), (*CONVERGENCE_KEYS, "tree.learned_subtasks"),
          "Fit the Riemannian metric (Cholesky MLP, eq. 8) on all demonstrations."),
    Stage("build_tree", "05_build_tree", "policy.h5", "policy", {"robot": _LEARNED, "robot_hand": ("preprocess",)},
          ("build_tree",), ("tree", "robot", FIT_CHECK_KEY), "Compile the tree YAML and the learned leaves into one "
          "self-contained policy.h5.", robot_only=True),
    # policy.h5 is self-contained: it holds the demos' starts, object poses, durations and goal shifts
    Stage("simulate", "06_simulate", "rollouts.h5", "rollouts",
          {"point": _LEARNED, **dict.fromkeys(ARMS, ("build_tree",))}, ("simulate",), (),
          "Roll out the learned leaves (robot=point) or the compiled policy in a PyBullet scene (robot=panda, fr3)."),
    Stage("evaluate", "07_evaluate", "metrics.json", None, _every("preprocess", SOURCE), ("evaluate",), (),
          "Compare reproductions with demonstrations: DTW, Fréchet, swept area, convergence."),
)

#: ``rmp deploy``: a stage of its own (its artifact, provenance and --help keys), never run by ``rmp run``
DEPLOY = Stage("deploy", "08_deploy", "rollouts.h5", "rollouts", dict.fromkeys(ARMS, ("build_tree",)), ("deploy",),
               ("robot",), "Run the policy on a Franka (FR3) through libfranka at 1 kHz; record every tick "
               "(docs/deploy.md).", robot_only=True)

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
