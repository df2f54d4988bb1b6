"""bench --suite front and --samples: real samples of the tests' small scene, at two render sample counts."""

from __future__ import annotations

import copy
import json

import pytest

from conftest import run_cli
from rebar_synth.bench import front_suite
from rebar_synth.bench.tradeoff_report import pareto
from rebar_synth.capture import cameras as cam, render_presets


@pytest.fixture(scope="module")
def front(tmp_path_factory):
    charts = tmp_path_factory.mktemp("front")
    return front_suite.run_front_suite("tiny", charts, charts / "rows"), charts


def test_every_capture_of_the_front_is_a_real_sample(front):
    result, charts = front
    rows = result["rows"]
    assert [r["capture"].samples for r in rows] == [4, 8]
    for r in rows:
        assert r["status"] == "ok"
        assert r["points"] > 10_000
        assert 5.0 < r["bars_pct"] < 95.0  # the small scene keeps about 30 % of its bars at 320x240
        assert r["render_s"] > 0 and r["total_s"] > r["render_s"]
    assert (charts / "front_bars.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_report_prints_each_run_and_its_finding(front):
    result, _ = front
    report = front_suite.front_report(result)
    for r in result["rows"]:
        assert f"| {r['capture'].name} | {r['seed']} | ok |" in report
        assert f"| {r['bars_pct']:.1f} |" in report
    usable = sum(r["usable"] for r in result["rows"])
    assert (f"none of the 2 runs was usable" in report) == (usable == 0)


def test_the_report_says_why_a_run_was_not_usable(front):
    result = copy.deepcopy(front[0])
    failed = result["rows"][0] | {"status": "error", "reason": "sfm: 3 of 12 images registered", "usable": False}
    judged = result["rows"][1] | {"usable": False,
                                  "unusable_reason": "the cameras are 892.00 mm RMS from the true ones, over 5 mm"}
    report = front_suite.front_report(result | {"rows": [failed, judged]})
    assert f"- {failed['capture'].name}, seed 1: not usable: sfm: 3 of 12 images registered." in report
    assert f"- {judged['capture'].name}, seed 1: not usable: the cameras are 892.00 mm RMS" in report


def test_the_finding_names_the_fastest_and_the_most_complete_of_the_usable_runs(front):
    rows = copy.deepcopy(front[0]["rows"])
    for r in rows:
        r["usable"] = True
    front_set = pareto(rows, "total_s", "bars_pct")
    for r in rows:
        r["on_front"] = r["run"] in front_set
    finding = front_suite.front_finding(rows)
    fastest = min(rows, key=lambda r: r["total_s"])
    best = max(rows, key=lambda r: r["bars_pct"])
    assert finding.startswith("2 of 2 runs usable")
    assert f"the fastest, {fastest['capture'].name}, took {fastest['total_s']:.0f} s" in finding
    assert f"the most complete, {best['capture'].name}" in finding
    assert fastest["on_front"] and best["on_front"]


def test_each_run_is_kept_with_its_commit_and_a_rerun_measures_none_again(front):
    result, charts = front
    kept = sorted((charts / "rows").glob("*.json"))
    assert [p.name for p in kept] == ["320x240-4spp-12views-000001.json", "320x240-8spp-12views-000001.json"]
    before = [p.stat().st_mtime_ns for p in kept]
    again = front_suite.run_front_suite("tiny", None, charts / "rows")  # measuring would render for minutes
    assert [p.stat().st_mtime_ns for p in kept] == before
    strip = (lambda rows: [{k: v for k, v in r.items() if k != "on_front"} for r in rows])
    assert strip(again["rows"]) == strip(result["rows"])
    assert all(r["commit"] == result["rows"][0]["commit"] and r["date"] for r in again["rows"])
    report = front_suite.front_report(again)
    assert f"| `{again['rows'][0]['commit']}`, {again['rows'][0]['date']} |" in report


def _judged_run(capture, seed: int, bars_pct: float, total_s: float, fattened_pct: float) -> dict:
    return {"run": f"{capture.name} / {seed}", "capture": capture, "seed": seed, "status": "ok", "usable": True,
            "total_s": total_s, "render_s": total_s / 2, "sfm_s": 60.0, "dense_s": 90.0, "points": 1_000_000,
            "camera_rmse_mm": 0.2, "bars_pct": bars_pct, "fattened_pct": fattened_pct, "rebar_mm": 0.9,
            "on_front": False}


def test_over_several_seeds_each_capture_has_its_means_worst_seed_and_paired_difference():
    four, eight = front_suite.Capture("640x480", 4, 48), front_suite.Capture("640x480", 8, 48)
    rows = []
    for seed, (bars_4, bars_8) in zip((2, 3, 4), ((70.0, 71.0), (60.0, 58.0), (65.0, 63.0))):
        rows += [_judged_run(four, seed, bars_4, 400.0 + seed, 30.0), _judged_run(eight, seed, bars_8, 500.0 + seed, 28.0)]
    report = front_suite.front_report({"size": "seeds", "scene": [], "rows": rows, "chart": "front_seeds_bars.png"})
    assert "3 seeds a capture" in report and "benchmarks/front_seeds_bars.png" in report
    assert f"Finding: {front_suite.seeds_finding(rows)}." in report and "the fastest" not in report
    assert f"| {four.name} | 3 of 3 | 65.0 (seed 3: 60.0) | 30.0 | 0.90 | 403 | 202 |" in report
    assert f"| {eight.name} | 3 of 3 | 64.0 (seed 3: 58.0) | 28.0 | 0.90 | 503 | 252 |" in report
    finding = front_suite.seeds_finding(rows)
    assert finding.startswith(f"{four.name} kept the most of the bars, 65.0 % on average in 403 s")
    assert f"{eight.name}, on the 3 seeds both made usable, -2.0 to +1.0 points of the bars and +100 s" in finding
    assert "(fattened 28.0 % against 30.0 %)" in finding


def test_with_several_seeds_a_run_is_on_its_own_seeds_front():
    four, eight = front_suite.Capture("640x480", 4, 48), front_suite.Capture("640x480", 8, 48)
    # seed 3's scene is slower and keeps less of its bars: beside seed 2's runs it would be off any front
    rows = [_judged_run(four, 2, 80.0, 300.0, 20.0), _judged_run(eight, 2, 81.0, 500.0, 20.0),
            _judged_run(four, 3, 60.0, 600.0, 20.0), _judged_run(eight, 3, 59.0, 800.0, 20.0)]
    front_suite.mark_fronts(rows)
    assert [r["on_front"] for r in rows] == [True, True, True, False]


def test_a_size_the_suite_lacks_is_one_line_naming_the_flag():
    done = run_cli("bench", "--suite", "photos", "--size", "seeds")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "error: --size: 'seeds' is not a size of --suite photos; allowed: full, quick, tiny"]


def test_samples_are_recorded_in_the_spec_and_reach_cycles(tmp_path):
    done = run_cli("sample", "--layout", "slab", "--param", "bars_x=3", "--param", "bars_y=3", "--mode", "mesh",
                   "--views", "2", "--resolution", "64x48", "--samples", "3", "--out", str(tmp_path / "s"))
    assert done.returncode == 0, done.stderr
    capture = json.loads((tmp_path / "s" / "spec.json").read_text())["capture"]
    assert capture["samples"] == 3 and capture["preset"] == "draft"
    import bpy
    from rebar_synth.scene import render

    bpy.ops.wm.read_factory_settings(use_empty=True)
    render.configure(bpy.context.scene, cam.phone_intrinsics(64, 48), render_presets.of_capture(capture), 0)
    assert bpy.context.scene.cycles.samples == 3
    render.configure(bpy.context.scene, cam.phone_intrinsics(64, 48), render_presets.of_capture({"preset": "draft"}), 0)
    assert bpy.context.scene.cycles.samples == render_presets.PRESETS["draft"].samples


def test_the_draft_keeps_more_samples_on_small_images_and_a_given_count_wins():
    def samples(**capture):
        return render_presets.of_capture({"preset": "draft", **capture}).samples
    assert samples(resolution=[640, 480]) == 4 and samples(resolution=[1920, 1440]) == 4
    assert samples(resolution=[320, 240]) == render_presets.SMALL_DRAFT_SAMPLES == 8
    assert samples(resolution=[[1920, 1440], [480, 360]]) == 8  # views of several sizes: the smallest decides
    assert samples(resolution=[320, 240], samples=2) == 2
    assert render_presets.of_capture({"preset": "standard", "resolution": [320, 240]}).samples == 16


def test_bad_samples_are_one_line_naming_the_flag(tmp_path):
    done = run_cli("sample", "--mode", "mesh", "--samples", "0", "--out", str(tmp_path / "s"))
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "error: --samples: 0 is not allowed; allowed: 1 to 4096 samples a pixel, or leave it out for the preset's"]
    assert not (tmp_path / "s").exists()
