"""``rmp run -m``: Hydra multiruns (sweeps, ablations, seeds) on a real Hydra launcher, each job a whole
``rmp run`` in its own folder (:func:`multirun`).
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path
from typing import Any

from rmpcli.config.compose import config_dir, register_schema

log = logging.getLogger("rmpcli")
STATUS = "job_status.json"


def _first_job(overrides: list[str]) -> list[str] | None:
    """The first job's overrides: each sweep (``seed=0,1``, ``x=range(0,3)``) replaced by its first value;
    ``None`` where that cannot be known before Hydra's sweeper runs (``glob(...)``, ``interval(...)``,
    ``${hydra:...}`` values, an override Hydra's own parser should report)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    if any("${hydra:" in ov for ov in overrides):
        return None
    out: list[str] = []
    try:
        for ov in OverridesParser.create().parse_overrides(overrides):
            out.append(f"{ov.get_key_element()}={next(iter(ov.sweep_string_iterator()))}" if ov.is_sweep_override()
                       else str(ov.input_line))
    except (HydraException, ValueError, TypeError):
        return None
    return out


def _job(raw: Any) -> dict:
    import torch
    from hydra.core.hydra_config import HydraConfig

    from rmpcli.config.compose import DELETED_KEY, typed
    from rmpcli.errors import RmpError
    from rmpcli.io.lock import run_folder_lock
    from rmpcli.stages.pipeline import run_all

    out = Path(HydraConfig.get().runtime.output_dir)
    torch.set_num_threads(1)
    overrides = []  # as typed: a deletion the jobs carry as +rmp_deleted=[...] is shown as ~key again
    for ov in HydraConfig.get().overrides.task:
        keys = ov.split("=", 1)[1].strip("[]").split(",") if ov.startswith(f"+{DELETED_KEY}=") else None
        overrides += [f"~{k.strip()}" for k in keys] if keys is not None else [ov]
    try:
        cfg = typed(raw, run_dir=str(out), variant=" ".join(overrides))
        with run_folder_lock(out):  # two jobs in one folder: the second is refused, not mixed in
            metrics = run_all(cfg, force=True, quiet=True)
        status = {"ok": True, "overrides": overrides}
    except RmpError as exc:
        status = {"ok": False, "overrides": overrides, "error": str(exc)}
        metrics = {}
        log.error("error: job %s (%s): %s", out.name, " ".join(overrides), exc)
    (out / STATUS).write_text(json.dumps(status))
    return {"ok": status["ok"], "aggregate": metrics.get("aggregate", {})}


def multirun(overrides: list[str], sweep_dir: Path | None = None, console_level: str = "INFO") -> Path:
    """Launch the sweep; returns the sweep folder. Raises RmpError if any job failed.

    ``console_level`` (a logging level name) filters what the jobs print; each job's run.log
    keeps everything at INFO and above whatever it is.

    ``overrides`` are Hydra's command line: ``key=a,b`` sweeps, ``hydra/launcher=joblib`` runs jobs in
    parallel on this machine (hydra-joblib-launcher; ``hydra.launcher.n_jobs=N``), ``hydra/launcher=submitit_slurm``
    submits them to SLURM (``pip install -e ".[cluster]"``; ``conf/hydra/launcher/`` has no file of ours: Hydra's
    plugin configs apply, see README). Every job is a whole ``rmp run`` in its own folder
    ``<hydra.sweep.dir>/<job number>`` (stage outputs, ``.hydra/`` with the job's config and overrides, Hydra's
    log file ``run.log``), with one torch thread. A job that fails with a user error writes ``job_status.json``
    with the message; the command exits 2 if any job failed."""
    import datetime

    import hydra
    from hydra.core.global_hydra import GlobalHydra

    from rmpcli.config.compose import DELETED_KEY, compose, deletion_defaults, quoted, split_deletions
    from rmpcli.errors import RmpError

    deleted, args = split_deletions(list(overrides))
    for a in args:  # every job writes its own folder: a sub-folder that does not vary would put them in one
        if a.startswith("hydra.sweep.subdir=") and "hydra.job" not in a and "$" not in a:
            raise RmpError(f"{a}: every job of a sweep needs its own folder; keep ${{hydra.job.num}} (or another "
                           "per-job value) in hydra.sweep.subdir")
    if deleted:
        deletion_defaults(deleted)  # a key the schema lacks fails here, before any job
    # the first job's config, composed once (the first value of every sweep): a misspelt key, a value of the
    # wrong type or out of range fails here in one line, not in Hydra's launcher after the sweep folder exists
    first = _first_job(args)
    if first is not None:
        compose([*first, *(f"~{k}" for k in deleted)])
    if deleted:
        # Hydra cannot delete a schema field: the jobs reset these keys (config.compose.reset_deleted)
        args.append(f"+{DELETED_KEY}=[{','.join(deleted)}]")
    if sweep_dir is None:
        sweep_dir = Path("multirun") / datetime.datetime.now().strftime("%Y-%m-%d/%H-%M-%S")
    args.append(f"hydra.sweep.dir={quoted(sweep_dir)}")
    args += ["hydra.job.chdir=false", "hydra.job_logging.handlers.file.filename=${hydra.runtime.output_dir}/run.log",
             f"+hydra.job_logging.handlers.console.level={console_level}",
             # parallel jobs interleave their lines: each console line starts with its job's number
             "+hydra.job_logging.formatters.job.format='[job ${hydra.job.num}][%(levelname)s] %(message)s'",
             "hydra.job_logging.handlers.console.formatter=job"]
    if "hydra/launcher=submitit_local" in args and not any(a.startswith("hydra.launcher.submitit_folder=")
                                                            for a in args):
        # submitit's local controller opens its logs in <folder>/<its pid>/, which the submitting process
        # creates only after the controller has started: on a busy machine the controller can win that
        # race, fail to open its log and leave a job with no result. One folder for every job, which the
        # controller creates itself, has no race.
        args.append("hydra.launcher.submitit_folder=${hydra.sweep.dir}/.submitit")
    if logging.getLevelName(console_level) > logging.INFO:  # -q: Hydra's "Launching job #i" lines too
        args.append(f"hydra.hydra_logging.root.level={console_level}")
    register_schema()
    main = hydra.main(config_path=str(config_dir()), config_name="config", version_base="1.3")(_job)
    saved = sys.argv
    sys.argv = ["rmp", "--multirun", *args]
    GlobalHydra.instance().clear()
    try:
        main()
    finally:
        sys.argv = saved
    sweep = Path(sweep_dir)
    failed = [p.parent.name for p in sorted(sweep.glob(f"*/{STATUS}")) if not json.loads(p.read_text())["ok"]]
    if failed:
        raise RmpError(f"{len(failed)} job(s) of the sweep in {sweep} failed: {', '.join(failed)} "
                       f"(see their {STATUS})")
    return sweep
