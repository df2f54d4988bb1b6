"""Inspection at site size: a 3 m x 3 m slab of 21 x 21 D13 bars at 150 mm, built with realistic
deviations and seen from above (pipeline/site_scenes.py: a cheap cloud, no render).  The as-built,
drifted off the design's frame, must give its injected defects and nothing else; a bar that was
never in view is "not seen", not "missing".  bench --suite site runs it over seeds and sizes."""

from __future__ import annotations

import json

import pytest

from rebar_synth.inspection import design_check, report_plot
from rebar_synth.model import defects
from rebar_synth.model.spec import bar_models
from rebar_synth.pipeline import site_scenes

DEFECTS = [{"type": "shift", "bar": 3, "by_m": 0.04}, {"type": "diameter", "bar": 5}, {"type": "missing", "bar": 10}]
SEED = 1


@pytest.fixture(scope="module")
def slab() -> tuple[dict, dict]:
    return site_scenes.site_slab(3.0, SEED)


def test_a_site_slab_drifted_off_the_design_gives_exactly_its_injected_defects(slab, tmp_path):
    """Registration, no false alarm on the 42 bars and 40 spacings, every defect flagged with its evidence,
    and a bar never in view reported not seen: one inspection, as the slab's time is spent once."""
    design, as_built = slab
    built = defects.apply(as_built, DEFECTS)
    points = site_scenes.drifted(site_scenes.cloud_from_above(built, SEED))
    last_y_bar = max((m for m in bar_models(design) if m.role == "distribution"), key=lambda m: m.points[0, 0])
    # The last bar along y was never in view: the capture stopped short of it.
    points = points[points[:, 0] < last_y_bar.points[0, 0] - 0.06]
    report = design_check.inspect(design, points).report
    registration = report["registration"]
    assert registration["registered"] and registration["tilt_deg"] < 1.0 and abs(registration["turn_deg"]) < 2.0
    assert registration["fine_rmse_mm"] < 8.0 and report["warnings"] == []  # measured 5.6 (defects included)
    keys = sorted(issue["key"] for issue in report["issues"])
    assert keys == ["diameter:5", "missing:10", "spacing:2-3", "spacing:3-4"], [i["message"] for i in report["issues"]]
    states = {bar["id"]: bar["status"] for bar in report["bars"]}
    assert states.pop(last_y_bar.id) == "not_seen" and states.pop(10) == "missing" and states.pop(5) == "wrong_diameter"
    assert set(states.values()) == {"ok"}
    unmeasured = [s["bars"] for s in report["spacings"] if s["measured_mm"] is None]
    assert sorted(unmeasured) == sorted([[9, 10], [10, 11]] + [s["bars"] for s in report["spacings"]
                                                                if last_y_bar.id in s["bars"]])
    fine = [s for s in report["spacings"] if s["status"] == "ok"]
    assert len(fine) == len(report["spacings"]) - len(unmeasured) - 2 and max(abs(s["error_mm"]) for s in fine) < 15
    assert all(line["lsq_mm"] < 40 for line in report["lines"])  # no runaway circle fit reaches a bar

    by_key = {issue["key"]: issue for issue in report["issues"]}
    diameter = by_key["diameter:5"]["evidence"]
    assert diameter["points"] > 500 and diameter["lines"] and "circle" in diameter["lines"][0]
    assert by_key["missing:10"]["evidence"]["seen_share"] > 0.5
    shifted = by_key["spacing:2-3"]
    assert abs(shifted["measured"] - shifted["design"]) > 15 and shifted["evidence"]["overlap_m"] > 1
    json.dumps(report, allow_nan=False)  # a report any JSON reader takes
    report_plot.plan_view(design, report, tmp_path / "plan.png")
    assert (tmp_path / "plan.png").stat().st_size > 10_000


def test_a_plain_millimetre_tolerance_is_allowed_and_a_bad_one_names_its_flag():
    tolerance = design_check.Tolerances(spacing_mm=20.0, spacing_ratio=0.0).check()
    assert tolerance.spacing_tolerance_mm(150.0, "bar", 0.0) == 20.0
    with pytest.raises(design_check.UserError, match="--spacing-tolerance-ratio: 1.5 is not allowed"):
        design_check.Tolerances(spacing_ratio=1.5).check()
    with pytest.raises(design_check.UserError, match="--spacing-tolerance-mm"):
        design_check.Tolerances(spacing_mm=0.0, spacing_ratio=0.0).check()


def test_the_site_benchmark_report_says_what_its_rows_hold():
    from rebar_synth.bench.site_suite import site_report

    row = {"layout": "slab", "size_m": 3.0, "seed": 0, "bars": 42, "spacings_measured": 40, "spacings": 40,
           "registered": True, "warnings": [], "seconds": 60.0, "peak_mb": 900.0, "as_built_out_of_tolerance": [],
           "spacing_error_mm": {"spacing:1-2": 0.5, "spacing:7-8": -2.5}}
    clean = site_report({"size": "quick", "workers": 2, "rows": [row | {"case": "clean", "false": [], "missed": []},
                                                                   row | {"case": "defects", "false": [], "missed": []}]})
    assert "| slab 3 m x 3 m | clean | 1 | 42 | 0 | 0 (0) | 0 | 40 of 40 | 1.5 / 2.4 / 2.5 |" in clean
    assert "| slab 3 m x 3 m | defects | 1 | 42 | 2 | 0 (0) | 0 | 40 of 40 |" in clean
    assert "none false and none missed in 2 inspections" in clean and "2 at once" in clean
    column = row | {"layout": "column", "case": "clean", "false": ["missing:7", "spacing:7-8"], "missed": []}
    wrong = site_report({"size": "quick", "workers": 1, "rows": [column]})
    assert "| column 3 m tall | clean | 1 | 42 | 0 | 2 (2) |" in wrong
    assert "column 3 m tall, seed 0, clean: false missing:7, spacing:7-8 (-2.5 mm against the as-built); missed -." in wrong


def test_a_site_column_gives_exactly_its_injected_defects_and_no_splice_reported_missing():
    """A 3 m column (8 D25 mains, lap splices, D13 ties at 150 mm, ties up to 10 mm off as built),
    seen from around and drifted off the design.  Two things made false issues here: a tie whose
    front side went unseen paired the next tie's front with its back (about 430 mm for a 150 mm
    spacing), and lap splices that segmentation did not tell apart from their mains were called
    missing though steel lay all along them."""
    from rebar_synth.bench import site_suite

    design, as_built = site_scenes.site_column(3.0, 0)
    requests = site_suite._defects(design)
    points = site_scenes.drifted(site_scenes.cloud_from_around(defects.apply(as_built, requests), 0))
    report = design_check.inspect(design, points).report
    moved, resized, missing = (r["bar"] for r in requests)
    keys = sorted(issue["key"] for issue in report["issues"])
    required, allowed = site_suite.expected_issues(requests, defects.apply(as_built, requests), report)
    assert required <= set(keys) <= allowed, [i["message"] for i in report["issues"]]
    assert f"spacing:{moved}-{moved + 1}" in keys and f"missing:{missing}" in keys and f"diameter:{resized}" in keys
    states = {bar["id"]: bar for bar in report["bars"]}
    assert states[missing]["steel_share"] < 0.5  # measured 0.36: its splice's and ties' contact lines
    splices = [bar for bar in states.values() if bar["role"] == "splice"]
    assert {bar["status"] for bar in splices} <= {"ok", "unresolved"}
    assert all(bar["steel_share"] > 0.9 for bar in splices if bar["status"] == "unresolved")
    tie_spacings = [s for s in report["spacings"] if s["kind"] == "tie" and s["status"] == "ok"]
    assert len(tie_spacings) >= 15 and max(abs(s["error_mm"]) for s in tie_spacings) < 25


def test_a_tie_moved_past_half_its_spacing_is_found_moved_not_missing():
    """A tie slid 90 mm along a column at 150 mm lies nearer its neighbour's place than its own.  The
    neighbour's own lines hold that place, so its lines are dropped there; they then go to the one
    bar near them that no line matched, and both its spacings are reported instead of a missing tie.
    A 1.5 m column: the rule is local to the moved tie's neighbours, and it inspects in half the time."""
    design, as_built = site_scenes.site_column(1.5, 0)
    ties = sorted((b for b in design["bars"] if b["role"] == "tie"), key=lambda b: b["centerline_m"][0][2])
    moved = ties[len(ties) // 2]["id"]
    requests = [{"type": "tie", "bar": moved, "by_m": 0.09}]
    points = site_scenes.drifted(site_scenes.cloud_from_around(defects.apply(as_built, requests), 0))
    report = design_check.inspect(design, points).report
    states = {bar["id"]: bar for bar in report["bars"]}
    assert states[moved]["status"] == "ok" and states[moved]["lines"]
    pairs = {tuple(s["bars"]): s for s in report["spacings"]}
    below, above = pairs[(moved - 1, moved)], pairs[(moved, moved + 1)]
    assert below["status"] == above["status"] == "out_of_tolerance"
    assert below["error_mm"] == pytest.approx(90, abs=15) and above["error_mm"] == pytest.approx(-90, abs=15)
    keys = {issue["key"] for issue in report["issues"]}
    assert f"missing:{moved}" not in keys


def test_a_line_slanting_across_several_bars_matches_none_and_a_line_along_one_matches_it():
    """On a 6 m slab segmentation once fitted one line slanting across four bars' points; matched by
    the nearest station's vote, it was taken for a missing bar, and both its spacings went wrong."""
    from rebar_synth.inspection import spacing
    from rebar_synth.model import layouts

    design = layouts.make_spec("slab", 0, {"bars_x": 4, "bars_y": 30, "spacing_x_m": 0.15, "spacing_y_m": 0.15,
                                           "jitter_m": 0.0, "bow_m": 0.0, "rotation_deg": 0.0, "chairs": False})
    models = bar_models(design)
    pieces = design_check.design_pieces(models)
    long_bars = sorted((p for p in pieces if abs(p.direction[0]) > 0.9), key=lambda p: p.start[1])
    first, last = long_bars[0], long_bars[-1]  # 4.4 m long, 0.45 m apart: the slant is 6 degrees
    along = spacing.Piece(0, first.start + [0, 0.002, 0], first.end + [0, 0.002, 0])
    slanting = spacing.Piece(1, first.start, last.end)
    lines = [design_check.MeasuredLine(k, 1000, piece, None) for k, piece in enumerate((along, slanting))]
    design_check._match(lines, models, design_check.Tolerances().match_distance_m)
    assert lines[0].bar == first.owner and lines[0].match_distance_mm == pytest.approx(2.0, abs=0.1)
    assert lines[1].bar is None
