"""Benchmark report plumbing: LASA's seed-variation table and hand-written notes that survive a rerun."""

from pathlib import Path

from rmpcli.bench.lasa import _markdown
from rmpcli.bench.markdown import NOTES_MARKER, write_keeping_notes

META = {"machine": "x86_64", "python": "3.11", "torch": "2.13.0", "threads": 1}


def _rmp(dtw: float, conv: int = 7) -> dict:
    return {"dtw": dtw, "frechet": 2.0, "swept_area": 1.0, "n_converged": conv, "n_rollouts": 7,
            "max_final": 1e-6, "wall_s": 5.0, "fit_potential_s": 0.05, "fit_metric_s": 2.0}


def _base(dtw: float, conv: int = 7) -> dict:
    return {"dtw": dtw, "frechet": 3.0, "swept_area": 1.0, "n_converged": conv, "n_rollouts": 7, "max_final": 1e-3,
            "time_s": 1.0}


def test_lasa_seed_table_counts_the_bar_per_seed():
    res = {
        "Sshape": {"rmp": _rmp(250), "gmr": _base(900), "dmp": _base(300),
                   "rmp_seeds": {"1": _rmp(260), "2": _rmp(290)}},
        "WShape": {"rmp": _rmp(320), "gmr": _base(900), "dmp": _base(322),
                   "rmp_seeds": {"1": _rmp(330), "2": _rmp(6900, conv=0)}},  # above the DMP; a stall
    }
    md = _markdown(res, True, META)
    assert "| Sshape | 250 | 260 | 290 | 7/7 7/7 7/7 | 3/3 |" in md
    assert "| WShape | 320 | 330 | 6900 | 7/7 7/7 0/7 | 1/3 |" in md
    assert "on every seed: 1/2; per seed: seed 0 2/2, seed 1 1/2, seed 2 1/2." in md
    assert "| Sshape | 250 | 900 | 300 | 900 | 2.00 | 3.00 | 3.00 | 7/7 | 7/7 | 7/7 |" in md  # the main table
    assert "Seed variation" not in _markdown({k: {c: v for c, v in r.items() if c != "rmp_seeds"}
                                              for k, r in res.items()}, True, META)


def test_lasa_bar_takes_gmr_over_the_demo_duration_and_the_community_table_its_means():
    gmr = {**_base(900), "dtw_T": 240.0, "vel_rmse": 5.0}  # diverges after T, but close to the demo over T
    res = {"Sshape": {"rmp": {**_rmp(250), "dtw_T": 300.0, "vel_rmse": 12.0}, "gmr": gmr, "dmp": _base(300)},
           "Angle": {"rmp": {**_rmp(200), "dtw_T": 260.0, "vel_rmse": 8.0}, "gmr": {**gmr, "dtw_T": 500.0},
                     "dmp": _base(300)}}
    md = _markdown(res, True, META)
    assert "| Sshape | 250 | 900 | 300 | 240 |" in md and "DTW above a baseline" in md
    assert "| Angle | 200 | 900 | 300 | 500 |" in md
    assert "Shapes meeting the bar (all converge, DTW below GMR's over T and the DMP's): 1/2." in md
    assert "| rmp | 225 | 280 | 0.9 / 1.12 | 1 | 10 |" in md  # means over the two shapes, per point = / 250
    assert "| gmr | 900 | 370 | 3.6 / 1.48 | 1 | 5 |" in md
    assert "| dmp | 300 | — | 1.2 / — | 1 | — |" in md  # no over-T run, no velocity field


def test_notes_after_the_marker_survive_a_rerun(tmp_path: Path):
    out = tmp_path / "bench.md"
    write_keeping_notes(out, "# table v1\n")
    assert out.read_text() == "# table v1\n"
    out.write_text(out.read_text() + f"\n{NOTES_MARKER}\n\nwhy sigma = 2 mm\n")
    write_keeping_notes(out, "# table v2\n")
    text = out.read_text()
    assert text.startswith("# table v2\n") and "table v1" not in text
    assert text.endswith(f"{NOTES_MARKER}\n\nwhy sigma = 2 mm\n")
