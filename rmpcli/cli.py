"""The ``rmp`` command line (Typer): one command per stage, no logic here; every command takes trailing ``key=value``
Hydra overrides (``rmp fit-metric metric.lr=0.01``). Heavy libraries are imported inside the commands so that
``rmp --help`` stays fast.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Any

import typer
from typer.core import TyperCommand, TyperGroup

from rmpcli.errors import RmpError
from rmpcli.stages.table import DEPLOY, STAGES


def _flags_take_no_value(params: Any) -> None:
    """Typer shows a flag (``--help``, ``--force``) as ``<bool>``, as if it took a value: show none."""
    for p in params:
        if getattr(p, "is_flag", False) and p.metavar is None:
            p.metavar = ""


class _NoBoolFlags:
    def format_help(self, ctx: Any, formatter: Any):
        _flags_take_no_value(self.get_params(ctx))  # type: ignore[attr-defined]
        super().format_help(ctx, formatter)  # type: ignore[misc]


class Group(_NoBoolFlags, TyperGroup):
    pass


class Command(_NoBoolFlags, TyperCommand):
    pass


app = typer.Typer(
    cls=Group,
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Learn stable reactive motion policies (RMPs) from demonstrations, stage by stage.",
)

OVERRIDES = typer.Argument(None, metavar="KEY=VALUE...",
                           help="Hydra overrides key=value, e.g. task.shape=Angle profile=smoke")
FORCE = typer.Option(False, "--force", metavar="", help="overwrite this stage's existing outputs")
RUN_DIR = typer.Option(None, "--run-dir", metavar="DIR",
                       help="run folder (default: outputs/<task name>, or outputs/<task name>/<variant>)")
VERBOSE = typer.Option(False, "-v", "--verbose", metavar="", help="debug logging")
QUIET = typer.Option(False, "-q", "--quiet", metavar="", help="warnings and errors only")
CONFIG_DIR = typer.Option(None, "--config-dir", metavar="DIR", help="a folder of your own configs (e.g. DIR/task/"
                          "NAME.yaml from rmp new-task), searched before the project's conf/")
ALLOW_STALE = typer.Option(False, "--allow-stale", metavar="", help="use inputs made from files that changed since "
                           "they were written (= allow_stale=true); refused otherwise")
WAIT = typer.Option(False, "--wait", metavar="", help="if another rmp is writing the run folder, wait for it (without "
                    "it: refused at once, naming that process)")
CFG = typer.Option(None, "--cfg", metavar="job", help="print the composed config (as Hydra's --cfg job) and exit "
                   "without doing any work")


class StageCommand(Command):
    """A command whose ``--help`` ends with the config keys it reads: their defaults (the default
    task's) and units, generated from the schema (:mod:`rmpcli.stages.keys`)."""

    def format_help(self, ctx: Any, formatter: Any):
        super().format_help(ctx, formatter)
        from rich.console import Console
        from rich.markup import escape
        from rich.table import Table

        from rmpcli.stages.keys import stage_keys

        stage = (self.name or "").replace("-", "_")
        table = Table(title=f"config keys of rmp {self.name} (defaults of the default task; a task's own: "
                      f"rmp {self.name} task=NAME --cfg job)", title_justify="left", show_edge=False)
        for col in ("key", "default", "unit and meaning"):
            table.add_column(col, overflow="fold")
        for row in stage_keys(stage):
            table.add_row(*(escape(str(c)) for c in row))  # docs hold brackets ([/<variant>]): not markup
        Console().print(table)


def _setup_logging(verbose: bool, quiet: bool) -> None:
    level = logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO
    logging.basicConfig(level=level, format="%(message)s", stream=sys.stderr, force=True)
    for h in logging.getLogger().handlers:  # the terminal shows `level`; a run's log file gets everything
        h.setLevel(level)
    logging.getLogger("rmpcli").setLevel(level)


def _searchpath(config_dir: Path | None) -> list[str]:
    """``--config-dir DIR`` as Hydra's search-path override (DIR's groups are found before conf/'s)."""
    if config_dir is None:
        return []
    d = Path(config_dir).expanduser().resolve()
    if not d.is_dir():
        raise RmpError(f"--config-dir {config_dir}: not a folder (give the folder that holds task/NAME.yaml)")
    from rmpcli.config.compose import quoted

    return [f"hydra.searchpath=[{quoted(f'file://{d}')}]"]


def _config(overrides: list[str] | None, run_dir: Path | None, cfg_: str | None = None,
            config_dir: Path | None = None):
    """Compose the config; with ``--cfg job`` print it and exit (no work, nothing written)."""
    from rmpcli.config.compose import compose, quoted, to_yaml

    if cfg_ is not None and cfg_ != "job":
        raise RmpError(f"--cfg {cfg_} is not supported; use --cfg job (the composed config of this command)")
    ov = [*_searchpath(config_dir), *(overrides or [])]
    if run_dir is not None:
        ov.append(f"run_dir={quoted(run_dir)}")
    cfg = compose(ov)
    if cfg_ is not None:
        typer.echo(to_yaml(cfg), nl=False)
        raise typer.Exit(0)
    return cfg


def _stage(name: str, overrides: list[str] | None, force: bool, opts: dict[str, Any]) -> None:
    """Run stage ``name``; ``opts`` the stage command's other options (run_dir, verbose, quiet, cfg_,
    config_dir, allow_stale, wait)."""
    from rmpcli.io.lock import run_folder_lock
    from rmpcli.stages.preflight import preflight
    from rmpcli.stages.runner import run_stage

    _setup_logging(opts["verbose"], opts["quiet"])
    stale = ["allow_stale=true"] if opts["allow_stale"] else []
    cfg = _config([*(overrides or []), *stale], opts["run_dir"], opts["cfg_"], opts["config_dir"])
    preflight(cfg)  # the rules across sections, before the stage runs (rmp run: run_all checks them)
    with run_folder_lock(Path(cfg.run_dir), wait=opts["wait"]):  # one writer per run folder
        out = run_stage(name, cfg, force=force)
    typer.echo(str(out))


def _stage_command(name: str, doc: str) -> None:
    """Register ``rmp <name>`` (hyphens) running stage ``name``."""

    # flat arguments: a typer command takes one parameter per command-line option
    def command(overrides: list[str] | None = OVERRIDES, force: bool = FORCE, run_dir: Path | None = RUN_DIR,
                verbose: bool = VERBOSE, quiet: bool = QUIET, cfg_: str | None = CFG,
                config_dir: Path | None = CONFIG_DIR, allow_stale: bool = ALLOW_STALE, wait: bool = WAIT) -> None:
        _stage(name, overrides, force, {"run_dir": run_dir, "verbose": verbose, "quiet": quiet, "cfg_": cfg_,
                                        "config_dir": config_dir, "allow_stale": allow_stale, "wait": wait})

    command.__doc__ = doc
    app.command(name.replace("_", "-"), cls=StageCommand)(command)


# flat arguments: a typer command takes one parameter per command-line option
def _build_tree(overrides: list[str] | None = OVERRIDES, force: bool = FORCE,
               run_dir: Path | None = RUN_DIR, verbose: bool = VERBOSE, quiet: bool = QUIET,
               allow_uncertified: bool = typer.Option(False, "--allow-uncertified", metavar="",
                                                      help="accept learned leaves whose stability certificate "
                                                      "failed (= build_tree.allow_uncertified=true)"),
               cfg_: str | None = CFG, config_dir: Path | None = CONFIG_DIR,
               allow_stale: bool = ALLOW_STALE, wait: bool = WAIT) -> None:
    extra = ["build_tree.allow_uncertified=true"] if allow_uncertified else []
    _stage("build_tree", [*(overrides or []), *extra], force, {
        "run_dir": run_dir, "verbose": verbose, "quiet": quiet, "cfg_": cfg_, "config_dir": config_dir,
        "allow_stale": allow_stale, "wait": wait})


for _s in (*STAGES, DEPLOY):  # one command per stage of the stage table, in its order; build-tree has one more option
    if _s.name == "build_tree":
        _build_tree.__doc__ = _s.doc
        app.command(_s.command, cls=StageCommand)(_build_tree)
    else:
        _stage_command(_s.name, _s.doc)


# flat arguments: a typer command takes one parameter per command-line option
@app.command(cls=StageCommand)
def run(overrides: list[str] | None = OVERRIDES,
        force: bool = typer.Option(False, "--force", metavar="", help="remake every stage, stale or not (without "
                                   "it: only the stages whose inputs or config changed)"),
        run_dir: Path | None = RUN_DIR, verbose: bool = VERBOSE, quiet: bool = QUIET,
        multirun: bool = typer.Option(False, "--multirun", "-m", help="Hydra multirun: sweep comma lists "
                                      "(seed=0,1 metric=default,identity); hydra/launcher=joblib runs jobs in "
                                      "parallel"),
        sweep_dir: Path | None = typer.Option(None, "--sweep-dir", help="multirun: folder of the jobs "
                                              "(default multirun/<date>/<time>)"),
        report: bool = typer.Option(True, "--report/--no-report", help="build RUN_DIR/report/index.html at the end "
                                    "(rmp report)"),
        cfg_: str | None = CFG, config_dir: Path | None = CONFIG_DIR, allow_stale: bool = ALLOW_STALE,
        wait: bool = WAIT) -> None:
    """Run every stage into one run folder (where a run exists: only what is stale); print a summary; -m sweeps."""
    from rmpcli.stages.pipeline import run_all

    _setup_logging(verbose, quiet)
    if multirun:
        if run_dir is not None:
            raise RmpError("--run-dir does not apply to a multirun (every job gets its own folder); use --sweep-dir")
        from rmpcli.multirun import multirun as launch

        level = "DEBUG" if verbose else "WARNING" if quiet else "INFO"
        typer.echo(str(launch([*_searchpath(config_dir), *(overrides or [])], sweep_dir, console_level=level)))
        return
    cfg = _config([*(overrides or []), *(["allow_stale=true"] if allow_stale else [])], run_dir, cfg_, config_dir)
    from rmpcli.io.lock import run_folder_lock

    chosen = next((o.split("=", 1)[1] for o in overrides or [] if o.split("=", 1)[0].lstrip("+~") == "task"), None)
    why = f"task={chosen}" if chosen else "the default task of conf/config.yaml: give task=drawer_closing for the " \
        "README's main job"
    with run_folder_lock(Path(cfg.run_dir), wait=wait):  # one writer per run folder, the report included
        run_all(cfg, force=force, quiet=quiet, why=why)
        if report:
            from rmpcli.report import build_report

            index = build_report(Path(cfg.run_dir))
            typer.echo(f"report: {index}")


@app.command(cls=Command)
def report(run_dirs: list[Path] = typer.Argument(..., metavar="RUN_DIR [RUN_B]", help="a run folder (every stage "
                                                 "done); two run folders of one task: compared side by side; with "
                                                 "--sweep a sweep folder"),
           sweep: bool = typer.Option(False, "--sweep", help="RUN_DIR is a multirun's sweep folder: one comparison "
                                      "table over its jobs (mean ± std over seeds per variant)"),
           out: Path | None = typer.Option(None, "--out", help="folder for index.html + report.md "
                                           "(default RUN_DIR/report)"),
           snapshots: bool = typer.Option(True, "--snapshots/--no-snapshots", help="PyBullet images (robot runs)"),
           verbose: bool = VERBOSE, quiet: bool = QUIET) -> None:
    """Self-contained HTML report (figures embedded) + Markdown summary of a run (or of a sweep, or
    two runs side by side)."""
    _setup_logging(verbose, quiet)
    if len(run_dirs) > 2 or (sweep and len(run_dirs) > 1):
        raise RmpError(f"rmp report takes one run folder, two to compare, or one sweep folder with --sweep; got "
                       f"{len(run_dirs)}: {' '.join(map(str, run_dirs))}")
    run_dir = run_dirs[0]
    if len(run_dirs) == 2:
        from rmpcli.report.compare import build_compare

        typer.echo(str(build_compare(run_dirs[0], run_dirs[1], out)))
        return
    if sweep:
        from rmpcli.report.sweep import build_sweep_report

        out_html = build_sweep_report(run_dir)
        md = (out_html.parent / "sweep.md").read_text().splitlines()
        typer.echo("\n".join(ln for ln in md if ln.startswith("|") or ln.startswith("Sweep folder")))
        typer.echo(str(out_html))
        return
    if (run_dir / "multirun.yaml").is_file():
        raise RmpError(f"{run_dir} is a sweep folder (it holds multirun.yaml): use rmp report --sweep {run_dir}")
    from rmpcli.report import build_report

    typer.echo(str(build_report(run_dir, out, snapshots=snapshots)))


@app.command("new-task", cls=Command)
def new_task(name: str = typer.Argument(..., help="the task's name (task=NAME)"),
             demos: Path = typer.Option(..., "--demos", metavar="PATH", help="your demonstrations: a folder of "
                                        "CSVs (joint recordings t,q1..q7 or point paths t,x,y[,z]), a ROS 2 bag, a "
                                        "robomimic .hdf5 or a LeRobot folder (data/README.md, docs/own-demos.md)"),
             config_dir: Path = typer.Option(Path("rmp_conf"), "--config-dir", metavar="DIR",
                                             help="your config folder: the task goes to DIR/task/NAME.yaml"),
             units: str = typer.Option("m", "--units", help="point paths: their length unit, m or mm"),
             force: bool = typer.Option(False, "--force", metavar="", help="overwrite DIR/task/NAME.yaml if it "
                                        "exists")) -> None:
    """Write a task config for your own demonstrations and print how to run it."""
    from rmpcli.config.new_task import write_task

    out = write_task(name, demos, config_dir, units=units, force=force)
    typer.echo(f"wrote {out}\nrun it:  rmp run --config-dir {config_dir} task={name}")


@app.command(cls=Command)
def shapes() -> None:
    """List the LASA shapes (task.shape=...)."""
    from rmpcli.demos.loaders import LASA_SHAPES

    typer.echo("\n".join(LASA_SHAPES))


# flat arguments: a typer command takes one parameter per command-line option
@app.command(cls=Command)
def bench(
    suite: str = typer.Argument("lasa", help="lasa: all 26 LASA shapes with the GMR and DMP baselines; "
                                "franka: the drawer and door experiments and ablations on the simulated Panda; "
                                "smoke: the CI batch (smoke runs + reports + thresholds); perf: policy latency/"
                                "throughput (idle and busy), pipeline and rollout timings; loop: the policy in a "
                                "Python loop paced to 1 kHz; deploy: rmp deploy of both tasks against franky-sim"),
    out: Path | None = typer.Option(None, "--out", help="Markdown report to write (default "
                                    "docs/benchmarks/<suite>.md)"),
    shapes_: str | None = typer.Option(None, "--shapes", help="lasa: comma-separated subset of shapes"),
    baselines: bool = typer.Option(True, "--baselines/--no-baselines", help="lasa: run GMR and DMP too"),
    tasks: str | None = typer.Option(None, "--tasks", help="franka: comma-separated tasks (default both)"),
    variants: str | None = typer.Option(None, "--variants", help="franka: comma-separated variants (default all)"),
    report_only: bool = typer.Option(False, "--report-only", help="franka: re-read the runs' metrics, rewrite the "
                                     "report (after rmp evaluate --force in them)"),
    seeds: str | None = typer.Option(None, "--seeds", help="extra seeds, run-to-run variation (franka: the "
                                     "demo-start runs, default 1,2,3,4,5; lasa: rmp on every shape, default "
                                     "1,2); 'none' for none"),
    policy: Path | None = typer.Option(None, "--policy", help="perf, loop: a policy.h5 (default: the drawer "
                                       "pipeline's, run first by perf; loop: the synthetic drawer-sized tree)"),
    duration: float = typer.Option(60.0, "--duration", help="loop: seconds per variant (s)"),
    overrides: list[str] | None = typer.Argument(None, help="Hydra overrides for rmp's own runs"),
) -> None:
    """Benchmarks (writes JSON next to the Markdown report)."""
    _setup_logging(False, True)
    if suite not in ("lasa", "franka", "smoke", "perf", "loop", "deploy"):
        raise RmpError(f"unknown benchmark suite {suite!r}; available: lasa, franka, smoke, perf, loop, deploy")
    if suite in ("perf", "loop"):
        from rmpcli.bench.perf import pipeline_timings, run_perf_bench, write_performance

        out = out or Path("docs/benchmarks/performance.md")
        if suite == "perf":
            run = Path("outputs/bench/perf/drawer_closing")
            pipe = pipeline_timings(run) if policy is None else None
            res = run_perf_bench(out, policy or run / "05_build_tree" / "policy.h5")
            write_performance(out, perf=res, pipeline=pipe)
        else:
            from rmpcli.bench.loop import run_loop_bench

            write_performance(out, loop=run_loop_bench(policy, duration_s=duration))
        typer.echo(out.read_text())
        return
    if suite == "deploy":
        from rmpcli.bench.deploy import run_deploy_bench

        out = out or Path("docs/benchmarks/deploy.md")
        run_deploy_bench(out, [x.strip() for x in tasks.split(",")] if tasks else None)
        typer.echo(out.read_text())
        return
    if suite == "smoke":  # the CI batch: a folder of runs and reports, thresholds enforced
        from rmpcli.bench.smoke import run_smoke_bench

        run_smoke_bench(out or Path("outputs/ci_smoke"))
        return
    out = out or Path(f"docs/benchmarks/{suite}.md")

    def _list(v: str | None) -> list[str] | None:
        return [x.strip() for x in v.split(",") if x.strip()] if v else None

    spec = seeds if seeds is not None else ("1,2" if suite == "lasa" else "1,2,3,4,5")
    try:
        seed_list = [] if spec.strip().lower() == "none" else [int(k) for k in _list(spec) or []]
    except ValueError:
        raise RmpError(f"--seeds {spec!r}: give comma-separated integers, e.g. 1,2,3, or none") from None
    if suite == "lasa":
        from rmpcli.bench.lasa import run_lasa_bench

        run_lasa_bench(out, _list(shapes_), baselines, list(overrides or []), seeds=seed_list)
    else:
        from rmpcli.bench.franka import run_franka_bench

        run_franka_bench(out, _list(tasks), _list(variants), list(overrides or []), report_only=report_only,
                         seeds=seed_list)


class Terminated(BaseException):
    """SIGTERM (a cluster scheduler's preemption) or SIGINT (Ctrl-C): unwinds the stack, so that the file
    being written is not renamed into place, its temporary file is removed and the run folder's lock is
    released. Not a KeyboardInterrupt: the CLI library would swallow that with a silent exit 130."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _on_signal(signum: int, frame: Any) -> None:  # noqa: ARG001
    raise Terminated(signum)


_KEPT = ("every finished artifact is kept and the one being written was not replaced; `rmp run` resumes from "
         "what is up to date")


def main() -> None:
    import signal

    from rmpcli.threads import set_env_defaults

    set_env_defaults()  # one thread per pool unless RMP_THREADS says otherwise (before numpy/torch load)
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    try:
        app()
    except RmpError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(exc.exit_code)
    except (KeyboardInterrupt, Terminated) as exc:
        if getattr(exc, "signum", signal.SIGINT) == signal.SIGTERM:
            typer.echo(f"terminated (SIGTERM): {_KEPT}", err=True)
            sys.exit(143)
        typer.echo(f"interrupted (Ctrl-C): {_KEPT}", err=True)
        sys.exit(130)


if __name__ == "__main__":
    main()
