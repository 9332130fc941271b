"""Provenance records: what produced an artifact, from which inputs, with which code (:func:`make_provenance`).
This module never imports h5py, torch or any other heavy dependency.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import re
import subprocess
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any

from rmpcli._version import __version__
from rmpcli.errors import ArtifactError

__all__ = ["git_commit", "make_provenance", "sha256_file", "sha256_tree"]

#: bytes read per ``read`` call when hashing (1 MiB)
_CHUNK = 1 << 20

#: git environment variables that would point ``git -C <dir>`` at some other repository
_GIT_ENV_OVERRIDES = ("GIT_DIR", "GIT_WORK_TREE", "GIT_INDEX_FILE", "GIT_OBJECT_DIRECTORY", "GIT_COMMON_DIR")


def sha256_file(path: Path) -> str:
    """Hex SHA-256 (64 lowercase hex chars) of the bytes of the file at ``path``.

    Raises :class:`ArtifactError` (naming the path) if it is missing or unreadable.
    """
    path = Path(path)
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            while chunk := fh.read(_CHUNK):
                h.update(chunk)
    except FileNotFoundError:
        raise ArtifactError(f"cannot hash {path}: file does not exist") from None
    except IsADirectoryError:
        raise ArtifactError(f"cannot hash {path}: it is a directory (use sha256_tree)") from None
    except OSError as exc:
        raise ArtifactError(f"cannot hash {path}: {exc.strerror or exc}") from None
    return h.hexdigest()


def sha256_tree(path: Path) -> str:
    """Hex SHA-256 of a directory: over the sorted ``(relative posix path, sha256_file)`` of
    every regular file below it (symlinks to files are followed, hidden files included).
    Independent of file times and of the directory's absolute location."""
    root = Path(path)
    if not root.is_dir():
        raise ArtifactError(f"cannot hash {root}: not a directory")
    entries: list[tuple[str, str]] = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        for name in filenames:
            full = Path(dirpath) / name
            if full.is_file():
                entries.append((full.relative_to(root).as_posix(), sha256_file(full)))
    h = hashlib.sha256()
    for rel, digest in sorted(entries):
        h.update(rel.encode("utf-8", "surrogateescape") + b"\0" + digest.encode("ascii") + b"\n")
    return h.hexdigest()


def _run_git(args: list[str], cwd: Path, timeout: float) -> subprocess.CompletedProcess[str] | None:
    """Run ``git -C cwd *args``; ``None`` if git is missing, times out or cannot start."""
    env = {k: v for k, v in os.environ.items() if k not in _GIT_ENV_OVERRIDES}
    env["GIT_OPTIONAL_LOCKS"] = "0"  # `git status` must not take the index lock of a live repo
    try:
        return subprocess.run(
            ["git", "-C", str(cwd), *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
            stdin=subprocess.DEVNULL,
            env=env,
        )
    except (OSError, subprocess.SubprocessError, ValueError):
        return None


def git_commit() -> str:
    """Commit of the git checkout that contains the imported ``rmpcli`` package.

    Returns the full hash of ``HEAD``, with ``"-dirty"`` appended if ``git status --porcelain``
    prints anything (or cannot be run: a state that cannot be shown clean counts as dirty).
    Returns ``"unknown"`` if git is missing, the package is not inside a git work tree, the
    package files are not tracked by that repository (e.g. ``rmpcli`` installed into a venv
    that lives inside some unrelated repository), or ``HEAD`` has no commit yet. Never raises.
    """
    try:
        pkg_dir = Path(__file__).resolve().parents[1]  # the rmpcli package folder
        head = _run_git(["rev-parse", "--verify", "--quiet", "HEAD"], pkg_dir, timeout=5)
        if head is None or head.returncode != 0:
            return "unknown"
        commit = head.stdout.strip()
        if not re.fullmatch(r"[0-9a-f]{40}|[0-9a-f]{64}", commit):
            return "unknown"
        tracked = _run_git(["ls-files", "--error-unmatch", "__init__.py"], pkg_dir, timeout=5)
        if tracked is None or tracked.returncode != 0:
            return "unknown"
        status = _run_git(["status", "--porcelain"], pkg_dir, timeout=20)
        if status is None or status.returncode != 0 or status.stdout.strip():
            return commit + "-dirty"
        return commit
    except Exception:  # provenance must never break a run
        return "unknown"


@functools.cache
def code_sha256() -> str:
    """SHA-256 of the rmpcli code that runs: every ``.py`` file of the package, in sorted path order,
    each as its relative path and its bytes (~90 files, a few ms; computed once per process). An
    output made by other code has another digest, so ``rmp run`` remakes it even when its inputs and
    settings are the same (:func:`rmpcli.stages.staleness.rerun_reason`)."""
    pkg = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for f in sorted(pkg.rglob("*.py")):
        h.update(f.relative_to(pkg).as_posix().encode() + b"\0")
        h.update(f.read_bytes() + b"\0")
    return h.hexdigest()


def _dist_version(name: str) -> str | None:
    """Installed version of distribution ``name`` (without importing it), or ``None``."""
    try:
        return metadata.version(name)
    except Exception:
        return None


def make_provenance(config_yaml: str, inputs: list[Path], seed: int | None) -> dict[str, Any]:
    """Build the provenance record of one stage run.

    Args:
        config_yaml: the fully resolved stage configuration, as YAML text (any size).
        inputs: files (or directories, hashed with :func:`sha256_tree`) the stage read.
        seed: the random seed used, or ``None`` for a deterministic stage.

    Returns a dict with keys ``config_yaml`` (str), ``inputs`` (``{str(path): sha256 hex}``,
    in the given order), ``seed``, ``package_version`` (``rmpcli.__version__``), ``code_sha256``
    (:func:`code_sha256`),
    ``git_commit`` (see :func:`git_commit`), ``created_utc`` (ISO-8601, UTC, seconds, e.g.
    ``"2025-01-31T12:00:00+00:00"``), ``python``, ``platform``, and the installed versions
    of ``numpy``, ``h5py`` and ``torch`` (``None`` if not installed; nothing is imported).

    The record is a plain ``dict`` (JSON-serialisable except ``config_yaml``, a possibly large YAML
    string); the artifact writer stores it in the ``/provenance`` group (see ``docs/artifacts.md``).

    Raises :class:`ArtifactError` if an input cannot be read.
    """
    if not isinstance(config_yaml, str):
        raise TypeError(f"config_yaml must be a str, got {type(config_yaml).__name__}")
    hashed: dict[str, str] = {}
    for p in inputs:
        p = Path(p)
        hashed[str(p)] = sha256_tree(p) if p.is_dir() else sha256_file(p)
    return {
        "config_yaml": config_yaml,
        "inputs": hashed,
        "seed": None if seed is None else int(seed),
        "package_version": __version__,
        "code_sha256": code_sha256(),
        "git_commit": git_commit(),
        "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "numpy": _dist_version("numpy"),
        "h5py": _dist_version("h5py"),
        "torch": _dist_version("torch"),
    }
