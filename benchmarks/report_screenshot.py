"""Screenshot a run report's 3-D view at a moment of a rollout (the README's picture).

    python benchmarks/report_screenshot.py outputs/drawer_closing docs/img/report_3d.png --at 0.5

Opens ``RUN/report/index.html`` in headless Chromium (playwright, the system's chromium), picks
rollout ``--rollout``, moves the time slider to ``--at`` (a fraction of the rollout) and saves
the view. Needs ``rmp report RUN`` first."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--at", type=float, default=0.5, help="moment, fraction of the rollout (0-1)")
    ap.add_argument("--rollout", type=int, default=0)
    ap.add_argument("--size", default="1100x640", help="viewport WIDTHxHEIGHT (px)")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    exe = next(filter(None, map(shutil.which, ("chromium", "chromium-browser", "google-chrome"))), None)
    if exe is None:
        raise SystemExit("no chromium on this machine (apt-get install chromium)")
    w, h = (int(v) for v in args.size.split("x"))
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=["--no-sandbox", "--use-gl=swiftshader",
                                                               "--enable-unsafe-swiftshader"])
        page = browser.new_page(viewport={"width": w, "height": h + 400})
        page.goto((args.run / "report" / "index.html").resolve().as_uri())
        page.select_option("#view3d_ctl select", str(args.rollout))
        page.eval_on_selector("#view3d_ctl input", f"s => {{s.value = Math.round(s.max * {args.at}); "
                                                   "s.dispatchEvent(new Event('input'))}")
        page.wait_for_timeout(800)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        page.locator("#view3d").screenshot(path=str(args.out))
        browser.close()
    print(args.out)


if __name__ == "__main__":
    main()
