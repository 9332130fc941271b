"""The Docker image builds and its default command is the README's main job (skipped where no Docker
daemon runs, as on this project's CI machines; slow: the build installs every dependency)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _docker_ok() -> bool:
    if shutil.which("docker") is None:
        return False
    return subprocess.run(["docker", "info"], capture_output=True, timeout=30).returncode == 0


@pytest.mark.slow
@pytest.mark.skipif(not _docker_ok(), reason="no Docker daemon")
def test_image_builds_and_defaults_to_the_main_job():
    build = subprocess.run(["docker", "build", "-t", "rmp-test", "--build-arg",
                            "TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu", str(ROOT)],
                           capture_output=True, text=True, timeout=3600)
    assert build.returncode == 0, build.stderr[-3000:]
    cmd = subprocess.run(["docker", "image", "inspect", "-f", "{{json .Config.Cmd}}", "rmp-test"],
                         capture_output=True, text=True, timeout=60)
    assert cmd.stdout.strip() == '["run","task=drawer_closing"]'
    smoke = subprocess.run(["docker", "run", "--rm", "rmp-test", "run", "task=drawer_closing", "profile=smoke",
                            "-q"], capture_output=True, text=True, timeout=1200)
    assert smoke.returncode == 0, smoke.stderr[-3000:]
