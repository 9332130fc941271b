"""Atomic files (temporary file, fsync, ``os.replace``: :func:`atomic_write`), the refusal to overwrite an output
without ``--force``, and strict JSON and text outputs.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import re
import secrets
import threading
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rmpcli.errors import ArtifactError, OutputExistsError, RmpError

#: temp files this process is writing right now (never treated as stale)
_IN_FLIGHT: set[str] = set()
_IN_FLIGHT_LOCK = threading.Lock()


def _temp_name(final: Path) -> str:
    """``.<name>.<pid>.<8 hex>.tmp`` (see :func:`_remove_stale_temps`)."""
    return f".{final.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this machine (conservatively ``True`` if unknown)."""
    if os.name != "posix":  # os.kill(pid, 0) would terminate the process on Windows
        return True
    if pid <= 0:
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: exists, owned by someone else
        return True
    return True


def _remove_stale_temps(final: Path) -> list[Path]:
    """Remove temp files of ``final`` left by writers that died (e.g. SIGKILL, power loss).

    A temp file ``.<name>.<pid>.<hex8>.tmp`` is stale if process ``pid`` no longer exists,
    or if ``pid`` is this process and no thread of it is writing that file. Temp files of
    live processes (a concurrent writer) are left alone. Returns the removed paths; errors
    are ignored (cleanup is best effort)."""
    pattern = re.compile(r"\." + re.escape(final.name) + r"\.(\d+)\.[0-9a-f]{8}\.tmp")
    removed: list[Path] = []
    try:
        entries = list(os.scandir(final.parent))
    except OSError:
        return removed
    me = os.getpid()
    for entry in entries:
        m = pattern.fullmatch(entry.name)
        if m is None:
            continue
        pid = int(m.group(1))
        with _IN_FLIGHT_LOCK:
            busy = entry.path in _IN_FLIGHT
        if busy or (pid != me and _pid_alive(pid)):
            continue
        try:
            if entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            pass
    return removed


def _fsync_path(path: Path, directory: bool = False) -> None:
    flags = (os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)) if directory else os.O_RDWR
    try:
        fd = os.open(path, flags)
    except OSError:
        if directory:  # not supported everywhere (e.g. Windows); data is already synced
            return
        raise
    try:
        os.fsync(fd)
    except OSError:
        if not directory:
            raise
    finally:
        os.close(fd)


def _exists_error(path: Path) -> OutputExistsError:
    return OutputExistsError(f"output {path} already exists; use --force to overwrite it")


#: errno -> the cause in words (the write errors a user can meet and act on)
_CAUSES = {errno.ENOSPC: "no space left on the device", errno.EFBIG: "file too large (a file-size limit)",
           errno.EDQUOT: "disk quota exceeded", errno.EROFS: "read-only file system",
           errno.EACCES: "permission denied", errno.EPERM: "operation not permitted"}


def write_error(path: Path, exc: OSError) -> ArtifactError:
    """One line for a failed write of ``path``: the cause in words and what was kept."""
    cause = _CAUSES.get(exc.errno or -1) or exc.strerror or str(exc)
    kept = f"the previous {path.name} is kept" if path.exists() else "nothing was written"
    return ArtifactError(f"cannot write {path}: {cause}; {kept}")


def write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to a fresh file ``path`` with plain file I/O (OSError with its errno on failure)."""
    fd = os.open(path, os.O_WRONLY | os.O_TRUNC)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
    finally:
        os.close(fd)


def write_bytes_atomic(path: Path, data: bytes, force: bool = False) -> Path:
    """Write ``data`` (a PNG, an image) atomically; see :func:`atomic_write`."""
    return atomic_write(Path(path), force, lambda tmp: write_bytes(tmp, data))


def refuse_existing(path: Path, force: bool) -> None:
    if path.is_dir():
        raise ArtifactError(f"output {path} is a directory; give a file path")
    if not force and (path.exists() or path.is_symlink()):
        raise _exists_error(path)


def atomic_write(path: Path, force: bool, write_tmp: Callable[[Path], None]) -> Path:
    """Write ``path`` atomically: ``write_tmp(tmp)`` fills a fresh temp file in the same
    folder, which is fsynced and then renamed over ``path``. On any exception the temp file
    is removed and ``path`` is untouched. Without ``force`` an existing ``path`` is never
    replaced, even one created concurrently (the final step is then ``os.link``, which
    fails if ``path`` exists). The folder is fsynced last: a reader sees either the previous file or the
    complete new one, even if the writer is killed. Temp files are named ``.<name>.<pid>.<hex>.tmp``; one
    left by a killed writer is removed by the next write of the same file (never one a live process is writing)."""
    path = Path(path)
    refuse_existing(path, force)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        cause = _CAUSES.get(exc.errno or -1) or exc.strerror or str(exc)
        raise ArtifactError(f"cannot create output folder {path.parent}: {cause}; nothing was written") from None

    tmp: Path | None = None
    try:
        for _ in range(100):
            candidate = path.parent / _temp_name(path)
            with _IN_FLIGHT_LOCK:  # registered first: a concurrent thread's cleanup must skip it
                _IN_FLIGHT.add(str(candidate))
            try:
                fd = os.open(candidate, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # umask applies
            except FileExistsError:
                with _IN_FLIGHT_LOCK:
                    _IN_FLIGHT.discard(str(candidate))
                continue
            except BaseException:
                with _IN_FLIGHT_LOCK:
                    _IN_FLIGHT.discard(str(candidate))
                raise
            os.close(fd)
            tmp = candidate
            break
        else:  # pragma: no cover - 100 collisions of 32 random bits
            raise ArtifactError(f"cannot create a temporary file next to {path}")

        write_tmp(tmp)
        _fsync_path(tmp)

        if force:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)  # atomic "create if absent"
            except FileExistsError:
                raise _exists_error(path) from None
            except OSError:  # file system without hard links: best effort
                if path.exists() or path.is_symlink():
                    raise _exists_error(path) from None
                os.replace(tmp, path)
        # `path` is now the new file; the temp name (gone, or a second hard link) is removed below
        _fsync_path(path.parent, directory=True)
    except RmpError:
        raise
    except OSError as exc:
        raise write_error(path, exc) from None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            with _IN_FLIGHT_LOCK:
                _IN_FLIGHT.discard(str(tmp))
    _remove_stale_temps(path)
    return path


def ensure_outputs_free(paths: list[Path], force: bool) -> None:
    """Fail early, before any work, if an output exists and ``force`` is false.

    Raises :class:`OutputExistsError` listing every existing path, or
    :class:`ArtifactError` if an output path is a directory (even with ``force``)."""
    paths = [Path(p) for p in paths]
    for p in paths:
        if p.is_dir():
            raise ArtifactError(f"output {p} is a directory; give a file path")
    if force:
        return
    existing = [p for p in paths if p.exists() or p.is_symlink()]
    if len(existing) == 1:
        raise OutputExistsError(f"output {existing[0]} already exists; use --force to overwrite")
    if existing:  # a whole run: name the folder, not every file
        import os

        root = Path(os.path.commonpath([str(p) for p in existing]))
        raise OutputExistsError(f"{root} already holds a run ({len(existing)} of these outputs exist, e.g. "
                                f"{existing[0].relative_to(root)}); use --force to overwrite it, or --run-dir "
                                "for another folder")


def write_text_atomic(path: Path, text: str, force: bool = False) -> Path:
    """Write ``text`` (UTF-8, newlines written as given) atomically; see :func:`write_artifact`
    for the refusal and atomicity rules."""
    if not isinstance(text, str):
        raise TypeError(f"text must be a str, got {type(text).__name__}")

    def write(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)

    return atomic_write(Path(path), force, write)


def _finite_json(obj: Any) -> Any:
    """Copy of ``obj`` with numpy values converted and NaN/inf floats replaced by ``None``."""
    if isinstance(obj, Mapping):
        return {(k.item() if isinstance(k, np.generic) else k): _finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_json(v) for v in obj]
    if isinstance(obj, (np.ndarray, np.generic)):
        return _finite_json(obj.tolist())
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json_atomic(path: Path, obj: Any, force: bool = False) -> Path:
    """Write ``obj`` as strict JSON (indent 2, key order kept, trailing newline) atomically.

    numpy scalars/arrays become numbers/lists and non-finite floats (NaN, inf) become
    ``null`` so that any JSON reader accepts the file. Raises :class:`ArtifactError` if
    ``obj`` is not serialisable."""
    try:
        text = json.dumps(_finite_json(obj), indent=2, ensure_ascii=False, allow_nan=False) + "\n"
    except (TypeError, ValueError) as exc:
        raise ArtifactError(f"cannot write {path}: value is not JSON-serialisable ({exc})") from None
    return write_text_atomic(path, text, force)
