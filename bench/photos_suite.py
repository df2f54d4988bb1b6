"""``bench --suite photos``: from photographs alone to an inspection report, beside the inspection paper.

Each scene is rendered as a phone user captures it (the ``walk`` sampler all the way round, an 80 mm
AprilTag beside the bars), written as JPEG with phone EXIF, and its truth moved out of reach.  Then ``reconstruct``
and ``inspect`` run as a user runs them, with no truth used; only the measurement afterwards reads
the truth: scale error (the paper: 0.25 % on its column, 1.20 % on its slab), camera error in the
tag's frame, spacing ME / MAE / MRE (paper: 0.06 / 1.61 mm / 0.98 %), diameter accuracy D25-D32
and D10-D13 (paper: 95.5 % / 77.8 %), and the time of each stage.  The scenes carry no defects, so
the spec is the design and every measured value has a known true one.

Sizes: ``full`` is the issue's benchmark (slab default and a column, 60 views at 1920x1440, three
seeds); ``quick`` the same at 960x720 and one seed; ``tiny`` one small slab at 320x240, to check
that the suite runs.

A full scene takes longer on 2 cores than most sittings allow, so each scene's row is kept in
``benchmarks/photos/SIZE/`` with the commit and date that measured it, and a rerun measures only
the scenes missing there (delete a row to measure it again).  ``bench --measure-at-most N`` measures
at most N of the missing scenes in one sitting and lists the others as not measured yet (0: the
section again from the kept rows alone).  Scenes go seed by seed, every layout at each seed, so
that a part-filled table already holds both layouts.  The table names each row's commit.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..common.errors import Unusable
from ..formats import scans
from ..inspection.design_check import inspect
from ..inspection.silhouette import views_of_scan
from ..model import spec as spec_mod
from ..pipeline.photo_scan import PhotoScanOptions, reconstruct_photos
from ..pipeline.runner import run_sample
from ..pipeline.sample_photos import scan_errors, write_photos
from .inspection import LARGE_MM, SMALL_MM, diameter_accuracy, spacing_errors
from .kept_rows import keep_row, kept_row, measured_at
from .sections import Stamp, stamp_now

TRUTH_FILES = ("cameras.json", "spec.json", "gt_points.ply", "colmap", "points.ply", "metrics.json", "coco.json",
               "masks")
PHONE_35MM = 26.0
TAG_MM = 80.0
PAPER = {"scale_column_pct": 0.25, "scale_slab_pct": 1.20, "spacing": "0.06 / 1.61 mm / 0.98 %",
         "large": 95.5, "small": 77.8}


@dataclass(frozen=True)
class Size:
    scenes: tuple  # (layout, extra sample arguments)
    seeds: tuple
    views: int
    resolution: str
    tag_mm: float = TAG_MM
    walk_step_mm: str = "loop"  # all the way round; tiny's 12 views walk a stretch, too few to go round


SIZES = {
    "full": Size((("slab", ()), ("column", ("--param", "height_m=1.2"))), (0, 1, 2), 60, "1920x1440"),
    "quick": Size((("slab", ()), ("column", ("--param", "height_m=1.2"))), (0,), 60, "960x720"),
    "tiny": Size((("slab", ("--param", "bars_x=4", "--param", "bars_y=4", "--param", "chairs=false", "--param",
                            "spacing_x_m=0.12", "--param", "spacing_y_m=0.12", "--distance", "0.5-0.6")),),
                 (1,), 12, "320x240", 150.0, "75"),
}


def section_of(size_name: str) -> str:
    """BENCHMARKS.md's section for a size: the issue's benchmark is ``photos``, the smaller sizes their own."""
    return "photos" if size_name == "full" else f"photos-{size_name}"


def run_photos_suite(size_name: str = "full", rows_dir: Path | None = None, stamp: Stamp | None = None,
                     measure_at_most: int | None = None, keep_scans: Path | None = None,
                     reinspect: Path | None = None) -> dict:
    """Every scene of the size, each measured here unless ``rows_dir`` already holds its row;
    ``stamp``: the commit and date a fresh row is recorded with (default: now); ``measure_at_most``:
    how many missing scenes this run measures (None: all), the rest reported as not measured yet;
    ``keep_scans``: a folder that keeps each measured scene's capture, truth, photographs and scan
    (default: they are deleted); ``reinspect``: a folder of scenes an earlier run kept, whose kept rows
    are inspected again on their kept scans (the reconstruction's figures and commit stay)."""
    size = SIZES[size_name]
    stamp = stamp or stamp_now(f"python -m rebar_synth bench --suite photos --size {size_name}")
    rows, measured = [], 0
    jobs = [(layout, extra, seed) for seed in size.seeds for layout, extra in size.scenes]
    for layout, extra, seed in tqdm(jobs, desc="bench photos", unit="scene", disable=None):
        name = f"{layout}-{seed:06d}"
        path = rows_dir / f"{name}.json" if rows_dir else None
        row = kept_row(path)
        scene = _kept_scene(reinspect, name)
        if row is not None and "reconstruct_s" in row and scene is not None:
            row = _inspected_again(row, scene, stamp)
            keep_row(path, row)
        elif row is None and measure_at_most is not None and measured >= measure_at_most:
            row = {"layout": layout, "seed": seed, "not_measured": True}
        elif row is None:
            with _scene_folder(keep_scans, name) as root:
                row = _one_scene(root, layout, list(extra), seed, size) | {"commit": stamp.commit, "date": stamp.date}
            keep_row(path, row)  # the report and scan errors are JSON's own types
            measured += 1
        rows.append(row)
    return {"size": size_name, "views": size.views, "resolution": size.resolution, "rows": rows}


@contextlib.contextmanager
def _scene_folder(keep_scans: Path | None, name: str):
    """A fresh folder for one scene: under ``keep_scans`` when given, else one deleted afterwards."""
    if keep_scans is None:
        with tempfile.TemporaryDirectory() as tmp:
            yield Path(tmp)
        return
    root = keep_scans / name
    root.mkdir(parents=True)  # the command refuses a folder that holds anything already
    yield root


def _one_scene(root: Path, layout: str, extra: list, seed: int, size: Size) -> dict:
    row = {"layout": layout, "seed": seed}
    capture = root / "capture"
    metrics = run_sample(["--layout", layout, "--seed", str(seed), "--mode", "depth", "--images", "--views",
                          str(size.views), "--sampler", "walk", "--walk-step-mm", size.walk_step_mm,
                          "--resolution", size.resolution, "--apriltag-mm", f"{size.tag_mm:g}", *extra], capture)
    if isinstance(metrics, str):
        return row | {"failed": f"render: {metrics}"}
    truth = root / "truth"
    truth.mkdir()
    design = spec_mod.check(json.loads((capture / "spec.json").read_text(encoding="utf-8")))
    for name in TRUTH_FILES:
        if (capture / name).exists():
            shutil.move(str(capture / name), str(truth / name))
    photos = write_photos(capture / "images", root / "photos", PHONE_35MM)
    started = time.perf_counter()
    try:
        details = reconstruct_photos(photos, root / "scan", PhotoScanOptions(apriltag_mm={None: size.tag_mm}))
    except Unusable as outcome:
        return row | {"failed": str(outcome)}
    row |= {"reconstruct_s": time.perf_counter() - started, "stages": details["seconds"],
            "registered": details["sfm"]["registered"], "images": len(details["images"]), "points": details["points"]}
    return row | _inspected(root, design)


def _inspected(root: Path, design: dict) -> dict:
    """The report of a scene's scan against its design, as `inspect --scan SCAN` makes it, and the scan's
    errors against the hidden truth."""
    started = time.perf_counter()
    errors = scan_errors(root / "truth", root / "scan")
    try:
        report = inspect(design, scans.read_scan(root / "scan" / "points.ply").points,
                         views=views_of_scan(root / "scan")).report
    except Unusable as outcome:
        return {"failed": f"inspect: {outcome}"} | errors
    return {"inspect_s": time.perf_counter() - started, "report": report} | errors


def _kept_scene(reinspect: Path | None, name: str) -> Path | None:
    """The scene folder an earlier --keep-scans run left under ``reinspect``, where it holds a scan."""
    scene = reinspect / name if reinspect else None
    return scene if scene is not None and (scene / "scan" / "points.ply").is_file() else None


def _inspected_again(row: dict, scene: Path, stamp: Stamp) -> dict:
    """A kept row with its reconstruction's figures and commit, and its scene's scan inspected at ``stamp``."""
    design = spec_mod.check(json.loads((scene / "truth" / "spec.json").read_text(encoding="utf-8")))
    reconstruction = {k: v for k, v in row.items() if k not in ("inspect_s", "report")
                      and not (k == "failed" and str(v).startswith("inspect: "))}
    return reconstruction | _inspected(scene, design) | {"inspected_commit": stamp.commit, "inspected_date": stamp.date}


def photos_report(result: dict) -> str:
    rows = result["rows"]
    lines = ["", f"## From photographs to a report: reconstruct, then inspect, no truth used (photos, size "
                 f"{result['size']}: walk, {result['views']} views, {result['resolution']} JPEG)", "",
             "| layout | seed | registered | scale error | camera error (median / max) | frame off: tilt / turn / origin "
             "| camera error in the best fit (median / max) | spacing ME / MAE / MRE "
             "| spacings measured | D25-D32 | D10-D13 | points | bars sized | issues (each false: no defects) "
             "| reconstruct / inspect | measured at |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        if row.get("not_measured"):
            lines.append(f"| {row['layout']} | {row['seed']} | not measured yet | | | | | | | | | | | | | |")
            continue
        if "failed" in row and "report" not in row:
            lines.append(f"| {row['layout']} | {row['seed']} | no scan: {row['failed']} | | | | | | | | | | | | | "
                         f"{measured_at(row)} |")
            continue
        group = [row]
        sp = spacing_errors(group)
        large, n_large = diameter_accuracy(group, *LARGE_MM)
        small, n_small = diameter_accuracy(group, *SMALL_MM)
        lines.append(f"| {row['layout']} | {row['seed']} | {row['registered']} of {row['images']} | "
                     f"{row['scale_error_pct']:+.2f} % | {row['camera_median_mm']:.1f} / {row['camera_max_mm']:.1f} mm | "
                     f"{_frame_cell(row)} | "
                     + (f"{sp['me']:.2f} / {sp['mae']:.2f} mm / {sp['mre']:.2f} %" if sp["n"] else "-")
                     + f" | {sp['n']} of {sp['designed']} | "
                     + (f"{large:.1f} % ({n_large})" if large is not None else "-") + " | "
                     + (f"{small:.1f} % ({n_small})" if small is not None else "-")
                     + f" | {row['points']:,} | {sized_cell(row['report'])} | {issues_cell(row['report'])}"
                     + f" | {row['reconstruct_s']:.0f} / {row['inspect_s']:.0f} s | {measured_at(row)} |")
    lines += ["", *_findings(rows), *_still_to_measure(rows)]
    return "\n".join(lines) + "\n"


def sized_cell(report: dict) -> str:
    return _sized(report["bars"])


def _sized(bars: list[dict]) -> str:
    return f"{sum(bar['measured'] is not None for bar in bars)} of {len(bars)}"


def issues_cell(report: dict) -> str:
    """The scenes carry no defects, so each issue the report raises is a false alarm."""
    kinds = [issue["kind"] for issue in report["issues"]]
    return f"{len(kinds)} ({', '.join(sorted(kinds))})" if kinds else "0"


def _still_to_measure(rows: list[dict]) -> list[str]:
    missing = [f"{r['layout']} {r['seed']}" for r in rows if r.get("not_measured")]
    if not missing:
        return []
    return [f"- not measured yet: {', '.join(missing)} ({len(rows) - len(missing)} of {len(rows)} scenes measured; "
            f"each later run measures the missing ones)."]


def _frame_cell(row: dict) -> str:
    """The frame's error and the cameras' error once it is fitted away: which of the two the camera error is."""
    if "frame_tilt_deg" not in row:  # measured before scan_errors split them
        return "- | -"
    return (f"{row['frame_tilt_deg']:.2f}° / {row['frame_turn_deg']:.2f}° / {row['frame_origin_mm']:.1f} mm | "
            f"{row['camera_fitted_median_mm']:.1f} / {row['camera_fitted_max_mm']:.1f} mm")


def _findings(rows: list[dict]) -> list[str]:
    done = [r for r in rows if "report" in r]
    if not done:
        return [] if all(r.get("not_measured") for r in rows) else ["No scene gave a scan."]
    out = []
    for layout, paper_key in (("slab", "scale_slab_pct"), ("column", "scale_column_pct")):
        group = [r for r in done if r["layout"] == layout]
        if group:
            errors = np.abs([r["scale_error_pct"] for r in group])
            issues = [len(r["report"]["issues"]) for r in group]
            bars = [bar for r in group for bar in r["report"]["bars"]]
            out.append(f"- {layout}: scale error {errors.mean():.2f} % mean, {errors.max():.2f} % worst over "
                       f"{len(group)} seed{'s' if len(group) > 1 else ''} (the paper: {PAPER[paper_key]:g} %); "
                       f"{sum(issues)} false issue{'' if sum(issues) == 1 else 's'} ({max(issues)} on the worst seed); "
                       f"{_sized(bars)} bars sized.")
    stages = {}
    for row in done:
        for stage, seconds in row["stages"].items():
            stages.setdefault(stage, []).append(seconds)
    out.append("- time per stage (mean s): " + ", ".join(f"{k} {np.mean(v):.1f}" for k, v in stages.items()) + ".")
    out.append(f"- the paper's spacing ME / MAE / MRE: {PAPER['spacing']}; diameter accuracy D25-D32 "
               f"{PAPER['large']:g} %, D10-D13 {PAPER['small']:g} %.")
    return out
