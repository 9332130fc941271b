"""Checks shared by the report tests: every image of the page decodes, nothing is fetched."""

from __future__ import annotations

import base64
import os
import re
import shutil
from pathlib import Path

import pytest

PNG = b"\x89PNG\r\n\x1a\n"


def check_report(index: Path, min_images: int) -> list[str]:
    """Assert that index.html is self-contained: returns the image titles."""
    page = index.read_text()
    srcs = re.findall(r"<img alt='([^']*)' src='([^']*)'>", page)
    assert len(srcs) >= min_images, [t for t, _ in srcs]
    assert page.count("<img") == len(srcs)
    for _, src in srcs:
        assert src.startswith("data:image/png;base64,")
        data = base64.b64decode(src.split(",", 1)[1], validate=True)
        assert data.startswith(PNG) and len(data) > 1000
    markup = re.sub(r"<script>.*?</script>", "", page, flags=re.S)  # plotly's code names URLs it never fetches
    assert not re.search(r"(src|href)=['\"]?(https?:)?//", markup)  # no network (the browser test checks fetches)
    assert not re.search(r"<script[^>]*\bsrc=", page)  # every script inline (plotly's bundle included)
    md = (index.parent / "report.md").read_text()
    for name in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (index.parent / name).read_bytes().startswith(PNG)
    return [t for t, _ in srcs]


def chromium() -> str | None:
    return next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)


def need_chromium() -> str:
    """The browser's path; skips where none is installed, except where ``RMP_REQUIRE_CHROMIUM=1``
    (``.ci/run`` sets it after installing chromium): there a missing browser fails the test."""
    exe = chromium()
    if exe is None:
        if os.environ.get("RMP_REQUIRE_CHROMIUM") == "1":
            pytest.fail("RMP_REQUIRE_CHROMIUM=1 and no chromium on this machine (apt-get install chromium)")
        pytest.skip("no chromium on this machine")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        pytest.fail("the browser tests drive chromium with playwright: pip install -e '.[dev]'")
    return exe
