"""The franka benchmark's report: the variant table, the seed-variation table and the target verdicts."""

from rmpcli.bench.franka import _variant, markdown

POINTS = ("gripper", "finger_left", "finger_right")


def _result(dtw_mm: float, n_success: int = 6, overrides=()) -> dict:
    per = {p: {"mean_final_distance": 5e-4, "dtw_per_point": dtw_mm * 1e-3 + i * 1e-4,
               "dtw_aligned_per_point": dtw_mm * 0.8e-3} for i, p in enumerate(POINTS)}
    agg = {"n_success": n_success, "n_rollouts": 6, "success_rate": n_success / 6, "min_joint_margin": 0.15,
           "n_limit_violations": 0, "n_collisions": 0, "min_clearance": None, "mean_orientation_error_deg": 0.3,
           "max_orientation_error_deg": 0.6, "stop_reasons": {"settled": n_success}}
    return {"aggregate": agg, "per_subtask": per, "wall_s": 30.0, "overrides": list(overrides)}


META = {"machine": "x86_64", "python": "3.11", "torch": "2.13.0", "threads": 1}


def _verdict(md: str, target: str) -> str:
    row = next(ln for ln in md.splitlines() if target in ln)
    return row.rsplit("|", 2)[-2].strip()


def test_seed_variants_are_refits_of_nominal():
    assert _variant("drawer_closing", "seed_3") == (["seed=3"], "fit_potential")
    assert _variant("door_reaching", "moved") == (["scenario=door_moved"], "simulate")


def test_the_dtw_target_is_judged_on_every_seed():
    ok = {"drawer_closing": {"nominal": _result(8.0), "seed_1": _result(9.0, overrides=["seed=1"])}}
    md = markdown(ok, META)
    assert _verdict(md, "mean DTW per point") == "met"
    assert "over 2 seeds 0.82–0.92 cm" in md  # worst point: finger_right, +0.2 mm
    # the seed runs have their own table, not rows of the variant table
    assert "| seed_1 |" not in md and "| 1 | 6/6 | 9.0 / 9.1 / 9.2 |" in md
    assert "range 8.2–9.2 mm" in md
    bad = {"drawer_closing": {"nominal": _result(8.0), "seed_1": _result(12.0, 5, ["seed=1"])}}
    md = markdown(bad, META)
    assert _verdict(md, "mean DTW per point") == "**not met**"  # seed 0 alone would pass
    assert _verdict(md, "success 6/6 with every seed") == "**not met**"
    assert _verdict(md, "demo starts: success 6/6 |") == "met"  # seed 0's row


def test_without_seed_runs_there_is_no_variation_table():
    md = markdown({"door_reaching": {"nominal": _result(20.0)}}, META)
    assert "Run-to-run variation" not in md and "with every seed" not in md
    assert _verdict(md, "mean DTW per point") == "**not met**"
