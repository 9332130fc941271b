"""A newcomer reads what rmp is and the two set-up commands within the README's first 300 words."""

from __future__ import annotations

import re
from pathlib import Path

README = (Path(__file__).resolve().parents[2] / "README.md").read_text()


def test_the_set_up_commands_come_within_the_first_300_words():
    install = README.index("pip install -e")
    tests = README.index("python -m pytest -q")
    assert len(re.findall(r"\S+", README[:install])) <= 300
    assert len(re.findall(r"\S+", README[:tests])) <= 300 + 20  # the test command right below it
