"""Progress bars (rich), silent when stderr is not a terminal (CI, pipes, tests)."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def progress_bar(description: str, total: int) -> Iterator[Callable[[int], None]]:
    """Yields ``advance(n_done)``; a no-op unless stderr is a TTY."""
    if not sys.stderr.isatty() or total <= 0:
        yield lambda _done: None
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                  TimeRemainingColumn(), transient=True) as prog:
        task = prog.add_task(description, total=total)
        last = [0]

        def advance(done: int) -> None:
            if done - last[0] >= max(total // 100, 1) or done >= total:
                prog.update(task, completed=done)
                last[0] = done

        yield advance
