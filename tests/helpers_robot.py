"""A libfranka-protocol simulator for the deploy tests: franky-sim (MuJoCo FR3) on a loopback address of
its own, started as a subprocess and stopped after the test."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest


def need_robot_extra() -> None:
    pytest.importorskip("pylibfranka", reason="the robot extra (pip install -e '.[robot]')")
    if shutil.which("franky-sim") is None:
        pytest.skip("franky-sim is not installed (the robot extra)")


def _free_loopback() -> str:
    """An address of 127.0.0.0/8 where nobody listens on franky-sim's port 1337."""
    base = os.getpid() % 200
    for i in range(200):
        ip = f"127.0.{(base + i) % 250 + 2}.{(time.monotonic_ns() // 1000 + i) % 250 + 2}"
        with socket.socket() as s:
            if s.connect_ex((ip, 1337)) != 0:
                return ip
    raise RuntimeError("no free loopback address for franky-sim")


@contextmanager
def franky_sim() -> Iterator[tuple[str, subprocess.Popen]]:
    """(address, process) of a fresh simulator; the robot at its default joints, listening."""
    ip = _free_loopback()
    proc = subprocess.Popen(["franky-sim", "-s", "mujoco", "--hostname", ip], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        t0 = time.monotonic()
        while True:
            with socket.socket() as s:
                if s.connect_ex((ip, 1337)) == 0:
                    break
            if proc.poll() is not None or time.monotonic() - t0 > 60:
                tail = proc.stderr.read()[-2000:] if proc.stderr else ""
                raise RuntimeError(f"franky-sim did not start on {ip}: {tail}")
            time.sleep(0.2)
        yield ip, proc
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
