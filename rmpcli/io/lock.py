"""One writer per run folder: ``rmp run`` and every stage hold ``<run_dir>/.rmp.lock`` while they work
(:func:`run_folder_lock`).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from rmpcli.errors import RmpError

LOCK_NAME = ".rmp.lock"


class RunFolderBusy(RmpError):
    """Another process is writing this run folder."""


def _holder(path: Path) -> str:
    try:
        info = json.loads(path.read_text(encoding="utf-8") or "{}")
    except (OSError, ValueError):
        info = {}
    if not isinstance(info, dict) or "pid" not in info:
        return "another process"
    return f"pid {info['pid']} (`{info.get('command', '?')}`, started {info.get('started', '?')})"


@contextlib.contextmanager
def run_folder_lock(run_dir: Path, wait: bool = False) -> Iterator[None]:
    """Hold the run folder's lock for the block; RunFolderBusy (one line, naming the holder) when
    another live process holds it, or with ``wait`` block until it is free. A folder this call
    created is removed again if the block left it empty.

    The lock is ``fcntl.flock`` on ``<run_dir>/.rmp.lock``: the kernel releases it when the process ends
    however it ends (a crash, SIGKILL), so a lock of a dead process is never in the way: only a live writer
    is. The file records the holder (pid, command, start time) for the refusal's one line. Readers
    (``rmp report``, ``rmpcli.load_policy``) take no lock: every write is atomic."""
    run_dir = Path(run_dir)
    created = [p for p in (run_dir, *run_dir.parents) if not p.exists()]
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        from rmpcli.io.atomic import write_error

        raise write_error(run_dir / LOCK_NAME, exc) from None
    path = run_dir / LOCK_NAME
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            from rmpcli.io.atomic import write_error

            raise write_error(path, exc) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            os.close(fd)
            raise RunFolderBusy(f"{run_dir} is being written by {_holder(path)}; wait for it to finish, or pass "
                                "--wait to wait for it (two writers would mix their stages' inputs)") from None
        try:  # the holder before us may have removed the file: lock the file that is there
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        info = {"pid": os.getpid(), "command": " ".join(["rmp", *sys.argv[1:]])[:300],
                "started": time.strftime("%Y-%m-%d %H:%M:%S")}
        with contextlib.suppress(OSError):  # a full disk: the lock holds all the same, unnamed
            os.ftruncate(fd, 0)
            os.write(fd, json.dumps(info).encode())
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)  # while still held: a waiter then re-opens and locks the new file
        os.close(fd)
        for d in created:  # innermost first: only folders this call made and left empty
            with contextlib.suppress(OSError):
                d.rmdir()
