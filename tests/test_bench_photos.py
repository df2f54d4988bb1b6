"""bench --suite photos keeps each scene's row with the commit that measured it, a rerun reports a
kept row without measuring its scene again, and a sitting can measure only some of the missing scenes.
The kept row here is the tiny size's, as the suite wrote it."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

from rebar_synth.bench import photos_suite

KEPT_ROW = Path(__file__).parent / "data" / "photos_tiny_slab-000001.json"


def _table(report: str) -> list[list[str]]:
    return [[c.strip() for c in line.strip().strip("|").split("|")] for line in report.splitlines()
            if line.startswith("| ")]


def test_a_kept_row_is_reported_with_its_commit_and_its_scene_is_not_measured_again(tmp_path):
    rows = tmp_path / "benchmarks" / "photos" / "tiny"
    rows.mkdir(parents=True)
    kept = rows / "slab-000001.json"
    shutil.copy(KEPT_ROW, kept)
    before = kept.stat().st_mtime_ns
    result = photos_suite.run_photos_suite("tiny", rows)  # measuring the scene renders and reconstructs for minutes
    row = json.loads(KEPT_ROW.read_text(encoding="utf-8"))
    assert result["rows"] == [row] and kept.stat().st_mtime_ns == before
    header, *body = _table(photos_suite.photos_report(result))
    assert len(body) == 1 and len(body[0]) == len(header)
    cells = dict(zip(header, body[0]))
    assert cells["measured at"] == f"`{row['commit']}`, {row['date']}"
    assert cells["registered"] == f"{row['registered']} of {row['images']}"
    assert cells["scale error"] == f"{row['scale_error_pct']:+.2f} %"
    assert cells["reconstruct / inspect"] == f"{row['reconstruct_s']:.0f} / {row['inspect_s']:.0f} s"


def test_a_scene_that_gave_no_scan_keeps_the_table_whole():
    failed = {"layout": "column", "seed": 0, "failed": "sfm: 3 of 60 images registered", "commit": "abc1234",
              "date": "2026-12-24"}
    header, *body = _table(photos_suite.photos_report({"size": "full", "views": 60, "resolution": "1920x1440",
                                                       "rows": [failed]}))
    assert len(body[0]) == len(header)
    assert body[0][2] == "no scan: sfm: 3 of 60 images registered" and body[0][-1] == "`abc1234`, 2026-12-24"


def test_a_sitting_measures_at_most_its_count_and_lists_the_rest_as_not_measured(tmp_path, monkeypatch):
    rows = tmp_path / "photos" / "tiny"
    rows.mkdir(parents=True)
    shutil.copy(KEPT_ROW, rows / "slab-000001.json")
    two_seeds = dataclasses.replace(photos_suite.SIZES["tiny"], seeds=(1, 2))
    monkeypatch.setitem(photos_suite.SIZES, "tiny", two_seeds)
    result = photos_suite.run_photos_suite("tiny", rows, measure_at_most=0)  # seed 2 would take minutes
    assert [r.get("not_measured", False) for r in result["rows"]] == [False, True]
    assert sorted(p.name for p in rows.iterdir()) == ["slab-000001.json"]
    report = photos_suite.photos_report(result)
    header, *body = _table(report)
    assert [len(b) for b in body] == [len(header)] * 2 and body[1][2] == "not measured yet"
    assert "- not measured yet: slab 2 (1 of 2 scenes measured" in report


def test_each_size_writes_its_own_section_so_a_part_filled_full_run_keeps_the_quick_one():
    from rebar_synth.bench.sections import SUITES

    names = [photos_suite.section_of(size) for size in photos_suite.SIZES]
    assert names[0] == "photos" and len(set(names)) == len(names) and set(names) <= set(SUITES)
