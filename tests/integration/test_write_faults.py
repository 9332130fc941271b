"""Fault injection through the real CLI in subprocesses: a file-size limit (RLIMIT_FSIZE) for every
artifact kind, a read-only and a full run folder (real mounts, where this machine allows them), two
writers in one run folder, SIGTERM and SIGINT mid-stage. Each case: the exit code, one line on stderr
naming the file, no traceback, no crash, the previous artifact byte-identical, no temporary file left,
and a following ``rmp run`` that completes."""

from __future__ import annotations

import os
import re
import resource
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from helpers import assert_names, number
from test_cli_lasa import RMP, rmp

SMOKE = ["profile=smoke"]
FILES = {"preprocess": "01_preprocess/demos.h5", "select-nominal": "02_select_nominal/nominal.h5",
         "fit-potential": "03_fit_potential/potential.h5", "fit-metric": "04_fit_metric/metric.h5",
         "simulate": "06_simulate/rollouts.h5", "evaluate": "07_evaluate/metrics.csv"}


@pytest.fixture(scope="module")
def lasa(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("faults") / "lasa"
    res = rmp("run", *SMOKE, "--run-dir", str(run), "-q")
    assert res.returncode == 0, res.stderr[-3000:]
    return run


def _copy(run: Path, tmp: Path) -> Path:
    out = tmp / "run"
    shutil.copytree(run, out)
    return out


def _limited(*args: str, fsize: int) -> subprocess.CompletedProcess:
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return subprocess.run([*RMP, *args], capture_output=True, text=True, timeout=600, preexec_fn=limit)


def _one_line(res: subprocess.CompletedProcess, code: int = 2) -> str:
    assert res.returncode == code, (res.returncode, res.stderr[-2000:])
    assert "Traceback" not in res.stderr and "Segmentation" not in res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    return lines[0]


def _cannot_write(line: str, folder: Path, cause: str, outcome: str = "kept") -> str:
    """A refused write's line names the one file it could not write under ``folder`` (in full), the cause
    (``cause``: the errno's words, e.g. file-size) and the outcome (``kept``: the previous file, named again;
    ``nothing``: there was none). Returns the file."""
    written = [t.rstrip(":;,") for t in line.split() if t.startswith(f"{folder}/")]
    assert len(written) == 1, line
    assert_names(line, cause, outcome)
    assert outcome != "kept" or line.count(Path(written[0]).name) >= 2, line  # the previous one, by name
    return written[0]


def _temps(run: Path) -> list[Path]:
    return [p for p in run.rglob("*") if re.fullmatch(r"\..+\.\d+\.[0-9a-f]{8}\.tmp", p.name)]


def _digests(run: Path) -> dict[str, bytes]:
    return {str(p.relative_to(run)): p.read_bytes() for p in run.rglob("*") if p.is_file() and p.name != "rmp.log"}


@pytest.mark.parametrize("stage", list(FILES))
def test_a_file_size_limit_is_one_line_and_keeps_the_previous_artifact(stage: str, lasa: Path, tmp_path: Path):
    run = _copy(lasa, tmp_path)
    before = _digests(run)
    line = _one_line(_limited(stage, *SMOKE, "--run-dir", str(run), "--force", "-q", fsize=256))
    _cannot_write(line, (run / FILES[stage]).parent, "file-size")  # a file of the stage's folder
    assert _digests(run) == before and not _temps(run)


def test_the_report_under_a_file_size_limit(lasa: Path, tmp_path: Path):
    run = _copy(lasa, tmp_path)
    before = _digests(run)
    line = _one_line(_limited("report", str(run), "--no-snapshots", fsize=1024))
    _cannot_write(line, run / "report", "file-size")
    assert _digests(run) == before and not _temps(run)


def _mount(*args: str) -> bool:
    return shutil.which("mount") is not None and subprocess.run(["mount", *args], capture_output=True).returncode == 0


def test_a_read_only_run_folder(lasa: Path, tmp_path: Path):
    run = _copy(lasa, tmp_path)
    ro = tmp_path / "ro"
    ro.mkdir()
    if not (_mount("--bind", str(run), str(ro)) and _mount("-o", "remount,ro,bind", str(ro))):
        subprocess.run(["umount", str(ro)], capture_output=True)
        pytest.skip("no read-only bind mount on this machine (needs root)")
    try:
        before = _digests(ro)
        line = _one_line(subprocess.run([*RMP, "simulate", *SMOKE, "--run-dir", str(ro), "--force", "-q"],
                                        capture_output=True, text=True, timeout=600))
        assert _cannot_write(line, ro, "read-only", "nothing") == f"{ro}/.rmp.lock"
        assert _digests(ro) == before
    finally:
        subprocess.run(["umount", str(ro)], capture_output=True)


def test_a_full_disk(lasa: Path, tmp_path: Path):
    disk = tmp_path / "disk"
    disk.mkdir()
    size = sum(p.stat().st_size for p in lasa.rglob("*") if p.is_file() and "report" not in p.parts)
    if not _mount("-t", "tmpfs", "-o", f"size={size // 1024 + 512}k", "tmpfs", str(disk)):
        pytest.skip("no tmpfs mount on this machine (needs root)")
    try:
        run = disk / "run"
        shutil.copytree(lasa, run, ignore=shutil.ignore_patterns("report"))
        filler = disk / "filler"
        with open(filler, "wb", buffering=0) as fh:  # fill the disk
            try:
                while True:
                    fh.write(b"\0" * 4096)
            except OSError:
                pass
        filler.write_bytes(filler.read_bytes()[: -32 * 1024])  # 32 kB free: the lock fits, rollouts.h5 not
        before = _digests(run)
        line = _one_line(subprocess.run([*RMP, "simulate", *SMOKE, "--run-dir", str(run), "--force", "-q"],
                                        capture_output=True, text=True, timeout=600))
        assert _cannot_write(line, run / "06_simulate", "no space") == f"{run}/06_simulate/rollouts.h5"
        assert _digests(run) == before and not _temps(run)
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)


def _start(run: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([*RMP, "run", *SMOKE, "metric.n_updates=3000", *args, "--run-dir", str(run), "--force",
                             "--no-report", "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(pred, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while not pred():
        assert time.monotonic() - t0 < timeout, "timed out"
        time.sleep(0.05)


def test_a_second_writer_is_refused_naming_the_first_and_waits_with_wait(lasa: Path, tmp_path: Path):
    run = _copy(lasa, tmp_path)
    first = _start(run)
    try:
        _wait_for(lambda: (run / ".rmp.lock").is_file() and b"pid" in (run / ".rmp.lock").read_bytes())
        res = subprocess.run([*RMP, "simulate", *SMOKE, "--run-dir", str(run), "--force", "-q"], capture_output=True,
                             text=True, timeout=60)
        line = _one_line(res)
        assert_names(line, run, number(first.pid), "rmp run", "--wait")  # the folder, the writer, the way out
        waiter = subprocess.run([*RMP, "simulate", *SMOKE, "--run-dir", str(run), "--force", "--wait", "-q"],
                                capture_output=True, text=True, timeout=600)
        assert first.poll() is not None  # the waiter ran after the first writer was done
        assert waiter.returncode == 0, waiter.stderr[-2000:]
    finally:
        first.kill()
        first.wait()
    assert first.returncode == 0 and not (run / ".rmp.lock").exists()


def test_a_killed_writers_lock_is_not_in_the_way(lasa: Path, tmp_path: Path):
    run = _copy(lasa, tmp_path)
    first = _start(run)
    _wait_for(lambda: (run / ".rmp.lock").is_file() and b"pid" in (run / ".rmp.lock").read_bytes())
    first.send_signal(signal.SIGKILL)
    first.wait()
    assert (run / ".rmp.lock").is_file()  # the file is left; the kernel released its lock
    res = rmp("run", *SMOKE, "--run-dir", str(run), "--no-report", "-q")
    assert res.returncode == 0, res.stderr[-2000:]


_TERM, _INT = (signal.SIGTERM, 143, "SIGTERM"), (signal.SIGINT, 130, "Ctrl-C")


@pytest.mark.parametrize(("sig", "code", "word", "during"), [
    (*_TERM, "fit-metric"), (*_INT, "simulate"),
    pytest.param(*_INT, "fit-metric", marks=pytest.mark.slow), pytest.param(*_TERM, "simulate", marks=pytest.mark.slow),
])
def test_a_signal_mid_stage_keeps_the_previous_artifact_and_run_resumes(sig, code: int, word: str, during: str,
                                                                         lasa: Path, tmp_path: Path):
    run = _copy(lasa, tmp_path)
    before = _digests(run)
    # the stage before `during` logged its time: `during` is running
    prev = {"fit-metric": "fit-potential:", "simulate": "fit-metric:"}[during]
    extra = ["simulate.horizon_factor=40"] if during == "simulate" else []
    proc = _start(run, *extra)
    _wait_for(lambda: prev in ((run / "rmp.log").read_text() if (run / "rmp.log").is_file() else ""), 300)
    time.sleep(0.3)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err[-2000:]
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert_names(lines[0], word, "rmp run")  # the signal, and the command that resumes
    assert _digests(run)[FILES[during]] == before[FILES[during]]
    assert not _temps(run) and not (run / ".rmp.lock").exists()
    res = rmp("run", *SMOKE, *extra, "--run-dir", str(run), "--no-report", "-q")
    assert res.returncode == 0, res.stderr[-2000:]
    assert not os.path.exists(run / ".rmp.lock")


def test_a_sweep_whose_jobs_share_one_folder_is_refused_before_any_job(tmp_path: Path):
    sweep = tmp_path / "sweep"
    res = rmp("run", "-m", *SMOKE, "seed=0,1", "hydra.sweep.subdir=same", "--sweep-dir", str(sweep), "-q")
    line = _one_line(res)
    assert_names(line, "hydra.sweep.subdir", "same")
    assert not sweep.exists()


def test_a_file_size_limit_on_the_policy_and_robot_rollouts(tmp_path: Path):
    run = tmp_path / "drawer"
    res = rmp("run", "task=drawer_closing", *SMOKE, "simulate.max_starts=1", "--run-dir", str(run), "--no-report",
              "-q")
    assert res.returncode == 0, res.stderr[-2000:]
    before = _digests(run)
    for stage, file in (("build-tree", "05_build_tree/policy.h5"), ("simulate", "06_simulate/rollouts.h5")):
        line = _one_line(_limited(stage, "task=drawer_closing", *SMOKE, "simulate.max_starts=1", "--run-dir",
                                  str(run), "--force", "-q", fsize=256))
        assert _cannot_write(line, (run / file).parent, "file-size") == str(run / file)
    assert _digests(run) == before and not _temps(run)
