"""``python -m rmpcli.io docs/artifacts.md``: rewrite the doc's generated layout tables from
:mod:`rmpcli.io.kind_tables` (``tests/unit/test_layouts.py`` fails while they differ)."""

from __future__ import annotations

import sys
from pathlib import Path

from rmpcli.io.kind_tables import KINDS
from rmpcli.io.kinds import rewrite_doc


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m rmpcli.io docs/artifacts.md", file=sys.stderr)
        return 2
    path = Path(argv[0])
    old = path.read_text()
    new = rewrite_doc(old, KINDS)
    if new != old:
        path.write_text(new)
    print(f"{path}: {'rewritten' if new != old else 'up to date'}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main(sys.argv[1:]))
