"""The trade-off suite (bench --suite tradeoffs) on its tiny grid, and the automatic level of detail."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from rebar_synth.model import lod, rebar_tables
from rebar_synth.model.spec import RIB_TYPES
from rebar_synth.bench.tradeoff_report import pareto

CHARTS = ("tradeoff_front.png", "stability.png", "inspection_noise.png", "lod.png")
NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d+)?(?![\w.])")


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    root = tmp_path_factory.mktemp("tradeoffs")
    benchmarks = root / "BENCHMARKS.md"
    benchmarks.write_text("# Benchmarks\n", encoding="utf-8")
    command = [sys.executable, "-m", "rebar_synth", "bench", "--suite", "tradeoffs", "--size", "tiny",
               "--out", str(root / "out"), "--benchmarks", str(benchmarks)]
    done = subprocess.run(command, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    return root / "out", benchmarks, command


def _csv_rows(folder: Path) -> dict[str, dict]:
    rows = {}
    for name in ("runs.csv", "inspection.csv", "lod.csv"):
        with open(folder / name, newline="", encoding="utf-8") as f:
            for row in csv.DictReader(f):
                rows[row["run"]] = row
    return rows


def test_every_chart_is_a_real_picture(suite):
    folder, _, _ = suite
    for name in CHARTS:
        image = cv2.imread(str(folder / name))
        assert image is not None and image.shape[0] > 200 and image.shape[1] > 400, name
        assert len(np.unique(image.reshape(-1, 3), axis=0)) > 20, f"{name} is blank"


def test_every_number_in_the_report_tables_is_a_cell_of_the_row_it_names(suite):
    folder, _, _ = suite
    rows = _csv_rows(folder)
    report = (folder / "tradeoffs.md").read_text(encoding="utf-8")
    checked = 0
    for line in report.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")] if line.startswith("| ") else None
        if cells and cells[0] in rows:
            values = set(rows[cells[0]].values())
            for cell in cells[1:]:
                if cell in values:  # a cell printed verbatim (a reason, a failure) is its CSV cell
                    checked += len(NUMBER.findall(cell))
                    continue
                for number in NUMBER.findall(cell):
                    assert number in values, f"{number} in the row of {cells[0]} is not in its CSV row"
                    checked += 1
        named = re.search(r"`([\w.\-]+/\d+)`", line)
        if line.startswith("- ") and named:  # a recommendation: its numbers come from the run it names
            values = set(rows[named.group(1)].values())
            for number in NUMBER.findall(line.replace(named.group(0), "")):
                assert number in values or number == "1", f"{number} in {line!r}"
                checked += 1
    assert checked > 100
    table_runs = {line.split("|")[1].strip() for line in report.splitlines() if line.startswith("| ")}
    assert {r for r in rows if "/" in r} <= table_runs  # every run of the grid is reported


def test_the_benchmarks_file_embeds_the_charts_and_a_rerun_reuses_the_runs(suite):
    folder, benchmarks, command = suite
    text = benchmarks.read_text(encoding="utf-8")
    for name in CHARTS:
        links = re.findall(rf"\]\(([^)]*{re.escape(name)})\)", text)
        assert links and (benchmarks.parent / links[0]).is_file(), name
    assert "## Speed against accuracy" in text and "Recommended settings" in text
    before = {p: p.stat().st_mtime_ns for p in folder.glob("runs/*/*/metrics.json")}
    assert len(before) == 5
    done = subprocess.run(command, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert {p: p.stat().st_mtime_ns for p in folder.glob("runs/*/*/metrics.json")} == before


def test_pareto_keeps_the_runs_nothing_beats():
    rows = [{"run": "a", "t": 1.0, "q": 10.0}, {"run": "b", "t": 2.0, "q": 30.0}, {"run": "c", "t": 3.0, "q": 20.0},
            {"run": "d", "t": 2.0, "q": 30.0}, {"run": "e", "t": 5.0, "q": None}]
    assert pareto(rows, "t", "q") == {"a", "b", "d"}


@pytest.mark.parametrize("rib_type", [t for t in RIB_TYPES if t != "plain"])
def test_the_automatic_level_never_models_sub_pixel_ribs_and_never_drops_three_pixel_ribs(rib_type):
    for size in rebar_tables.BAR_SIZES.values():
        designation, radius, rib = size.designation, size.diameter_mm / 2000, size.rib_height_mm / 1000
        for gsd in np.geomspace(rib / 10, rib * 10, 41):  # rib heights from 0.1 to 10 pixels
            detail = lod.resolve("auto", gsd, radius, rib, rib_type)
            rib_px = rib / gsd
            if rib_px < 1.0:
                assert not detail.ribs, (designation, rib_px)
            if rib_px >= 3.0:
                assert detail.ribs, (designation, rib_px)


@pytest.mark.parametrize("gsd_mm, expected", [(None, "draft"), (0.1, "standard")])
def test_the_automatic_render_preset_follows_the_level_of_detail(gsd_mm, expected):
    from rebar_synth.model import layouts
    from rebar_synth.pipeline.capture_plan import prepare_spec
    from rebar_synth.pipeline.sample import SampleOptions

    spec = layouts.make_spec("slab", 0, {"bars_x": 3, "bars_y": 3})
    prepared = prepare_spec(spec, SampleOptions(views=8, resolution=(320, 240), gsd_mm=gsd_mm).check())
    assert prepared["capture"]["preset"] == expected  # 2 mm/px: nominal cylinders; 0.1 mm/px: ribs
    forced = prepare_spec(spec, SampleOptions(views=8, resolution=(320, 240), gsd_mm=gsd_mm, preset="final").check())
    assert forced["capture"]["preset"] == "final"
