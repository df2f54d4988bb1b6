"""Speed against accuracy: ``python -m rebar_synth bench --suite tradeoffs --out DIR [--quick]``.

On the same seeded scenes it runs ``sample`` for a grid of configurations (reconstruction mode and
pose source x render preset x view count, geometry level of detail, the stability cases where
SfM fails), each in its own process into ``DIR/runs/<id>/<seed>`` (finished runs are reused), then
measures every cloud the same way: accuracy and bar completeness against the true surfaces, label
agreement, the baseline segmenter's AP and the inspection's spacing and diameter errors.  It also
measures the inspection methods (Hough against least squares, spacing) on one exact cloud under
added noise and thinning, and the build cost of each level of detail.

The grid holds a run for every ``--quality`` preset that does what the preset does (its mode,
views and beauty images) on the grid's scene, so each preset row of the report is measured.

Writes ``runs.csv``, ``inspection.csv``, ``lod.csv``, four charts and ``tradeoffs.md`` to DIR.
Every number in a table of the report is a cell of the CSV row its ``run`` column names.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ..common.errors import UserError
from ..formats.csv_table import write_rows
from ..formats.staged import write_text
from ..pipeline.executors import ExecutorOptions, run_samples
from . import tradeoff_charts, tradeoff_report
from .sections import Stamp, stamp_now
from .tradeoff_rows import inspection_rows, lod_rows, run_row


@dataclass(frozen=True)
class Run:
    id: str
    group: str  # reconstruction | lod | stability
    mode: str
    views: int
    preset: str = "auto"
    pose_source: str = "gt-align"
    lod: str = "auto"
    ground: str | None = None  # None: drawn from the seed
    images: bool = False  # depth's beauty renders: off measures the mode's own cost; on, what `balanced` does

    def arguments(self) -> list[str]:
        args = ["--mode", self.mode, "--views", str(self.views), "--preset", self.preset,
                "--level-of-detail", self.lod]
        if self.mode == "sfm-mvs":
            args += ["--pose-source", self.pose_source]
        if self.mode == "depth":
            args.append("--images" if self.images else "--no-images")
        if self.ground:
            args += ["--ground", self.ground]
        return args


@dataclass(frozen=True)
class Size:
    scene: tuple  # sample arguments shared by every run
    layout_params: dict  # the same scene for the level-of-detail build measurement
    runs: tuple
    seeds: tuple
    noise_mm: tuple  # inspection methods: added noise
    keep_shares: tuple  # and thinning


_SMALL_PARAMS = {"bars_x": 4, "bars_y": 4, "chairs": False, "spacing_x_m": 0.12, "spacing_y_m": 0.12}
_SMALL_SCENE = ("--layout", "slab", *[a for k, v in _SMALL_PARAMS.items() for a in ("--param", f"{k}={json.dumps(v)}")],
                "--sampler", "walk", "--distance", "0.5-0.6", "--resolution", "320x240", "--ground", "concrete")


def _sfm(views, preset="auto", pose_source="gt-align", group="reconstruction", lod="auto", ground=None, tag=""):
    name = f"sfm-mvs-{pose_source}-{preset}-v{views}" + (f"-{lod}" if lod != "auto" else "") + tag
    return Run(name, group, "sfm-mvs", views, preset, pose_source, lod, ground)


# What `balanced` does: depth with the beauty renders, on 48 views (pipeline/quality_presets.py).
_BALANCED = Run("depth-v48-images", "reconstruction", "depth", 48, images=True)

SIZES = {
    # The tests' configuration: every chart and table, the fewest runs.
    "tiny": Size(_SMALL_SCENE, _SMALL_PARAMS, (
        Run("mesh-v8", "reconstruction", "mesh", 8),
        Run("depth-v8", "reconstruction", "depth", 8),
        Run("depth-v8-coarse", "lod", "depth", 8, preset="draft", lod="coarse"),
        _sfm(8),
        _sfm(4, group="stability"),
    ), (0,), (0.0, 1.0), (1.0,)),
    # --quick: the small scene, every group of the grid and every --quality preset.
    "quick": Size(_SMALL_SCENE, _SMALL_PARAMS, (
        Run("mesh-v12", "reconstruction", "mesh", 12),
        Run("depth-v12", "reconstruction", "depth", 12),
        Run("depth-v24", "reconstruction", "depth", 24), Run("depth-v48", "reconstruction", "depth", 48),
        _sfm(8), _sfm(12), _sfm(24), _sfm(48), _sfm(12, preset="standard"), _sfm(12, pose_source="known"),
        _sfm(12, group="lod", lod="coarse", preset="draft"), _sfm(12, group="lod", lod="full", preset="draft"),
        _sfm(4, group="stability"), _sfm(12, group="stability", ground="none", tag="-no-ground"), _BALANCED,
    ), (0,), (0.0, 0.5, 1.0, 2.0), (1.0, 0.25)),
    # The default: the slab default at the paper's view counts, two seeds (hours on 2 cores).
    "full": Size(("--layout", "slab", "--param", "bars_x=10", "--param", "bars_y=10", "--resolution", "640x480"),
                 {"bars_x": 10, "bars_y": 10}, (
        Run("mesh-v48", "reconstruction", "mesh", 48),
        Run("depth-v24", "reconstruction", "depth", 24), Run("depth-v48", "reconstruction", "depth", 48),
        _sfm(24), _sfm(48), _sfm(48, preset="standard"), _sfm(48, pose_source="known"),
        _sfm(48, group="lod", lod="coarse", preset="draft"), _sfm(48, group="lod", lod="full", preset="draft"),
        _sfm(12, group="stability"), _sfm(48, group="stability", ground="none", tag="-no-ground"), _BALANCED,
    ), (0, 1), (0.0, 0.5, 1.0, 2.0), (1.0, 0.25)),
}

RUN_COLUMNS = ("run", "id", "seed", "group", "mode", "pose_source", "preset", "preset_asked", "views", "resolution",
               "beauty_images", "lod", "ground", "gsd_mm", "status", "reason", "usable", "usable_failures", "render_s",
               "reconstruction_s", "labels_s", "total_s", "peak_rss_mb", "points", "registration_ratio",
               "camera_rmse_mm", "visible_bars_pct", "accuracy_median_mm", "completeness_bars_pct",
               "label_agreement_pct", "ap50", "ap", "spacing_mae_mm", "spacings_measured", "diameter_hough_pct",
               "diameter_lsq_pct", "inspection_error")
INSPECTION_COLUMNS = ("run", "noise_mm", "keep_share", "points", "diameter_hough_pct", "diameter_lsq_pct",
                      "spacing_mae_mm", "spacings_measured", "seconds", "inspection_error")
LOD_COLUMNS = ("run", "level", "gsd_mm", "detail_chosen", "vertices", "build_cold_s", "build_warm_s")


def run_suite(out: Path, size_name: str = "full", show_progress: bool = True, stamp: Stamp | None = None,
              executor: ExecutorOptions | None = None) -> dict:
    """Run the grid into ``out`` (finished runs are reused) and write its CSVs, charts and report;
    ``stamp``: what the report says measured it (default: this commit, today, this machine);
    ``executor``: where the runs run (default: one at a time, here)."""
    if size_name not in SIZES:
        raise UserError(f"{size_name!r} is not a size; allowed: {', '.join(SIZES)}", field="--size")
    size = SIZES[size_name]
    stamp = stamp or stamp_now(f"python -m rebar_synth bench --suite tradeoffs --size {size_name}")
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(run, seed) for run in size.runs for seed in size.seeds]
    folders = [out / "runs" / run.id / f"{seed:06d}" for run, seed in jobs]
    results = run_samples([([*size.scene, *run.arguments(), "--seed", str(seed)], folder)
                           for (run, seed), folder in zip(jobs, folders)],
                          executor or ExecutorOptions(), "tradeoffs", show_progress)
    rows = [run_row(run, seed, folder, metrics) for (run, seed), folder, metrics in zip(jobs, folders, results)]
    exact = next(r for r in size.runs if r.mode == "mesh")
    inspection = inspection_rows(out / "runs" / exact.id / f"{size.seeds[0]:06d}", size, show_progress)
    lod = lod_rows(size, rows)
    write_rows(out / "runs.csv", RUN_COLUMNS, rows)
    write_rows(out / "inspection.csv", INSPECTION_COLUMNS, inspection)
    write_rows(out / "lod.csv", LOD_COLUMNS, lod)
    tradeoff_charts.write_charts(out, rows, inspection, lod)
    write_text(out / "tradeoffs.md", tradeoff_report.report(size_name, rows, inspection, lod, stamp))
    return {"runs": rows, "inspection": inspection, "lod": lod}
