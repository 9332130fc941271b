"""The newcomer's pages stay short: the README reaches its set-up commands within 300 words, and
docs/own-demos.md is a how-to of at most 800 words."""

from __future__ import annotations

import re
from pathlib import Path

README = (Path(__file__).resolve().parents[2] / "README.md").read_text()


def test_the_set_up_commands_come_within_the_first_300_words():
    install = README.index("pip install --extra-index-url https://download.pytorch.org/whl/cpu -e")  # CPU torch
    tests = README.index("python -m pytest -q")
    assert len(re.findall(r"\S+", README[:install])) <= 300
    assert len(re.findall(r"\S+", README[:tests])) <= 300 + 20  # the test command right below it


def test_the_own_demos_how_to_stays_a_how_to():
    """docs/own-demos.md is the how-to (at most 800 words); its measurements live in docs/benchmarks/."""
    text = (Path(__file__).resolve().parents[2] / "docs" / "own-demos.md").read_text()
    assert len(re.findall(r"\S+", text)) <= 800
