"""Benchmark reports on disk: generated Markdown with a hand-written tail that survives reruns, and the
machine facts the reports print."""

from __future__ import annotations

from pathlib import Path

NOTES_MARKER = "<!-- notes below this line are written by hand and kept when the benchmark reruns -->"


def write_keeping_notes(out_md: Path, generated: str) -> None:
    """Write a benchmark report, keeping a hand-written tail after :data:`NOTES_MARKER`."""
    old = out_md.read_text() if out_md.is_file() else ""
    tail = old[old.index(NOTES_MARKER):] if NOTES_MARKER in old else ""
    out_md.write_text(generated.rstrip("\n") + "\n\n" + tail if tail else generated)


def cpu_model() -> str | None:
    """The CPU's model name from /proc/cpuinfo (Linux), else None."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None
