"""The reports of a drawer, a door (moved handle), a dynamics + push and a LASA run, opened in
headless Chromium (driven by playwright) with every network request refused: the page loads with
no console error, the 3-D view draws the arm (pixels of its colour in the view), moving the time
slider changes the picture, the 2-D view draws the rollouts, and every number of the results table
equals metrics.json's in the unit it is shown in. Screenshots are kept in ``outputs/report_screens``
(CI keeps them as artifacts)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers import cli_error
from helpers_report import check_report, need_chromium
from test_cli_lasa import rmp

from rmpcli.report.interactive import ARM_RGB

SCREENS = Path(__file__).resolve().parents[2] / "outputs" / "report_screens"
_SCALE = {"mm": 1e-3, "mm²": 1e-6, "mrad": 1e-3, "%": 1e-2, "deg": 1.0, "s": 1.0, "N": 1.0, "": 1.0}


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("browser")
    out = {}
    for name, args in (("drawer", ["task=drawer_closing"]), ("door", ["task=door_reaching", "scenario=door_moved"]),
                       ("lasa", ["task=lasa", "task.shape=Angle"])):
        out[name] = root / name
        res = rmp("run", *args, "profile=smoke", "simulate.max_starts=2", "--run-dir", str(out[name]), "-q")
        assert res.returncode == 0, res.stderr
    out["push"] = root / "push"  # the drawer's learned leaves, simulated with physics and a push
    for sub in ("01_preprocess", "02_select_nominal", "03_fit_potential", "04_fit_metric", "05_build_tree"):
        shutil.copytree(out["drawer"] / sub, out["push"] / sub)
    res = rmp("run", "task=drawer_closing", "scenario=push", "profile=smoke", "simulate.max_starts=2",
              "--run-dir", str(out["push"]), "-q")
    assert res.returncode == 0, res.stderr
    return out


def _pixels(png: bytes, rgb: tuple[int, int, int], tol: int = 40) -> int:
    import io

    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    return int((np.abs(img - np.asarray(rgb)).max(-1) <= tol).sum())


def _open(page, index: Path) -> tuple[list[str], list[str]]:
    errors, fetched = [], []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))

    def refuse(route):  # the report must need nothing beyond its own file
        if not route.request.url.startswith("file:"):
            fetched.append(route.request.url)
            return route.abort()
        return route.continue_()

    page.route("**/*", refuse)
    page.goto(index.as_uri())
    page.wait_for_function("document.body.getAttribute('data-broken-images') !== null", timeout=60000)
    return errors, fetched


def _numbers_match_metrics(page, metrics: dict) -> int:
    """Every results cell: its number, read back in its unit, equals metrics.json's value to the
    three significant digits shown. Returns the number of cells checked."""
    cells = page.eval_on_selector_all("td[data-key]", "els => els.map(e => [e.dataset.key, e.textContent])")
    checked = 0
    for key, text in cells:
        value = metrics
        for part in key.split("."):
            value = value[int(part)] if isinstance(value, list) else value[part]
        if isinstance(value, dict):  # the stop reasons: "settled 2, timeout 1"
            assert text == ", ".join(f"{k} {v}" for k, v in value.items()), (key, text)
            continue
        m = re.fullmatch(r"(-?[\d.]+(?:e[-+]?\d+)?) ?(mm²|mm|mrad|%|deg|s|N)?(?: of \d+)?", text.strip())
        if m is None:
            assert value is None and text == "—" or isinstance(value, str) and text == value, (key, text)
            continue
        unit = m.group(2) or ""
        assert unit or isinstance(value, int), (key, text)  # a bare number is a count
        scale = 1.0 if metrics["units"] == "mm" and unit in ("mm", "mm²") else _SCALE[unit]  # LASA: stored in mm
        got = float(m.group(1)) * scale
        assert got == pytest.approx(float(value), rel=6e-3, abs=1e-12), (key, text, value)
        checked += 1
    return checked


@pytest.mark.chromium
@pytest.mark.parametrize("name", ["drawer", "door", "push", "lasa"])
def test_the_report_opens_offline_draws_and_scrubs(runs: dict[str, Path], name: str):
    need_chromium()
    from helpers_report import chromium
    from playwright.sync_api import sync_playwright

    run = runs[name]
    assert rmp("report", str(run)).returncode == 0
    index = run / "report" / "index.html"
    check_report(index, min_images=2)
    assert index.stat().st_size < 15e6
    metrics = json.loads((run / "07_evaluate" / "metrics.json").read_text())
    SCREENS.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium(), args=["--no-sandbox", "--use-gl=swiftshader",
                                                                      "--enable-unsafe-swiftshader"])
        try:
            page = browser.new_page(viewport={"width": 1300, "height": 900})
            errors, fetched = _open(page, index)
            assert page.get_attribute("body", "data-broken-images") == "0"
            assert _numbers_match_metrics(page, metrics) >= 8
            if name == "lasa":
                view = page.locator("#view2d_0")
                view.scroll_into_view_if_needed()
                shot = view.screenshot(path=str(SCREENS / f"{name}_field.png"))
                assert _pixels(shot, ARM_RGB) > 200  # the rollouts, drawn in the arm's colour
            else:
                view = page.locator("#view3d")
                view.scroll_into_view_if_needed()
                page.wait_for_timeout(500)
                first = view.screenshot(path=str(SCREENS / f"{name}_3d_start.png"))
                assert _pixels(first, ARM_RGB) > 300, "no pixels of the arm's colour in the 3-D view"
                page.eval_on_selector("#view3d_ctl input", "s => {s.value = s.max; s.dispatchEvent(new "
                                                            "Event('input'))}")
                page.wait_for_timeout(500)
                last = view.screenshot(path=str(SCREENS / f"{name}_3d_end.png"))
                assert page.get_attribute("#view3d_ctl", "data-frame") != "0"
                assert first != last and _pixels(last, ARM_RGB) > 300
                if name == "push":
                    assert "push" in page.inner_text("body")  # the event is listed
            page.screenshot(path=str(SCREENS / f"{name}_page.png"), full_page=True)
            assert errors == [] and fetched == [], (errors, fetched)
        finally:
            browser.close()


def test_two_runs_of_a_task_side_by_side(runs: dict[str, Path]):
    from rmpcli.eval.words import display

    res = rmp("report", str(runs["drawer"]), str(runs["push"]))
    assert res.returncode == 0, res.stderr
    page = Path(res.stdout.strip().splitlines()[-1])
    assert page == runs["drawer"] / "report" / "compare_push.html" and "id='compare_paths'" in page.read_text()
    text = page.read_text()
    a, b = (json.loads((runs[n] / "07_evaluate/metrics.json").read_text())["aggregate"] for n in ("drawer", "push"))
    for key in ("mean_dtw_per_point", "max_final_distance"):
        label = display(key, a[key], "m")[0]
        row = re.search(rf"<td>{re.escape(label)}</td><td>([^<]*)</td><td>([^<]*)</td><td>([^<]*)</td>", text)
        assert row is not None, label
        diff = float(row.group(3).split()[0])
        assert diff == pytest.approx((b[key] - a[key]) * 1e3, rel=6e-3, abs=6e-3)  # mm, B − A
    other = rmp("report", str(runs["drawer"]), str(runs["lasa"]))
    # both runs and their tasks: two runs of one task are compared
    cli_error(other.returncode, other.stderr, runs["drawer"], runs["lasa"], "drawer_closing", "lasa_Angle")
    assert not (runs["drawer"] / "report" / "compare_lasa.html").exists()
    assert len(other.stderr.strip().splitlines()) == 1


def test_the_3d_views_points_are_where_pybullet_puts_the_gripper(runs: dict[str, Path]):
    """The view draws each control point in the base frame from rollouts.h5 (object frame, minus
    its goal, through the object pose current at that time, moved handle included); pybullet's
    forward kinematics of the recorded joints must put the gripper at the same place."""
    import yaml
    from helpers_kinematics import pybullet_gripper

    from rmpcli.report.figures import load_stage
    from rmpcli.report.scene3d import robot_view

    run = runs["door"]
    demos, ro, pol = (load_stage(run, s) for s in ("preprocess", "simulate", "build_tree"))
    _, data, names = robot_view(ro, demos, pol, yaml.safe_load(ro.provenance["config_yaml"]))
    t_all = np.asarray(ro.data["t"])
    moved = float(np.asarray(ro.data["events"]["time"])[0])  # the handle moves mid-run
    for r, one in enumerate(data["rollouts"]):
        k = np.searchsorted(t_all, np.asarray(one["t"]) - 1e-9)
        drawn = np.asarray([p[0] for p in one["points"]])  # the gripper: the first control point
        want = pybullet_gripper(np.asarray(ro.data["q"][r])[k])
        np.testing.assert_allclose(drawn, want, atol=2e-4)  # 0.1 mm rounding of the JSON aside: exact
        assert np.asarray(one["t"]).max() > moved and "object moved" in one["note"][-1]
    assert names[0].startswith("rollout 0 (demo ")
