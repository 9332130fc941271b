"""Checks shared by the report tests: every image of the page decodes, nothing is fetched."""

from __future__ import annotations

import base64
import re
import shutil
import subprocess
from pathlib import Path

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
    assert not re.search(r"(src|href)=['\"]?(https?:)?//", page)  # no network
    assert page.count("<script") <= 1  # only the inline broken-image counter
    md = (index.parent / "report.md").read_text()
    for name in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (index.parent / name).read_bytes().startswith(PNG)
    return [t for t, _ in srcs]


def chromium() -> str | None:
    return next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)


def render_in_chromium(index: Path, out_png: Path) -> subprocess.CompletedProcess:
    exe = chromium()
    assert exe is not None
    return subprocess.run([exe, "--headless", "--disable-gpu", "--no-sandbox", "--enable-logging=stderr", "--v=0",
                           f"--screenshot={out_png}", "--window-size=1300,3000", index.as_uri()],
                          capture_output=True, text=True, timeout=120)


def dump_dom(index: Path) -> subprocess.CompletedProcess:
    """The DOM after load (scripts run) and the browser's log on stderr."""
    exe = chromium()
    assert exe is not None
    return subprocess.run([exe, "--headless", "--disable-gpu", "--no-sandbox", "--enable-logging=stderr", "--v=0",
                           "--virtual-time-budget=10000", "--dump-dom", index.as_uri()],
                          capture_output=True, text=True, timeout=120)
