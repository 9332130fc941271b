"""franky-sim, the libfranka-protocol simulator (MuJoCo FR3) that ``rmp bench deploy`` and the deploy
tests drive: started as a subprocess on a loopback address of its own (127.0.0.0/8, so several can
run at once), listening before it is handed out, stopped afterwards."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager

from rmpcli.errors import RmpError

PORT = 1337  # franky-sim's (libfranka's) command port


def free_loopback() -> str:
    """An address of 127.0.0.0/8 where nobody listens on the simulator's port."""
    base = os.getpid() % 200
    for i in range(200):
        ip = f"127.0.{(base + i) % 250 + 2}.{(time.monotonic_ns() // 1000 + i) % 250 + 2}"
        with socket.socket() as s:
            if s.connect_ex((ip, PORT)) != 0:
                return ip
    raise RmpError("no free loopback address for franky-sim")


@contextmanager
def franky_sim(core: int | None = None, timeout: float = 60.0) -> Iterator[tuple[str, subprocess.Popen]]:
    """(address, process) of a fresh simulator, the robot at its default joints; ``core``: pin it
    there (``taskset``, where the machine has the cores)."""
    if shutil.which("franky-sim") is None:
        raise RmpError("franky-sim is not installed: pip install -e '.[robot]'")
    ip = free_loopback()
    pin = ["taskset", "-c", str(core)] if core is not None and shutil.which("taskset") and \
        (os.cpu_count() or 1) > core else []
    proc = subprocess.Popen([*pin, "franky-sim", "-s", "mujoco", "--hostname", ip], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        t0 = time.monotonic()
        while True:
            with socket.socket() as s:
                if s.connect_ex((ip, PORT)) == 0:
                    break
            if proc.poll() is not None or time.monotonic() - t0 > timeout:
                tail = proc.stderr.read()[-2000:] if proc.stderr and proc.poll() is not None else ""
                raise RmpError(f"franky-sim did not start on {ip}: {' '.join(tail.split())}")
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
