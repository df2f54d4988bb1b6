"""Speed against accuracy: ``python -m rebar_synth bench --suite tradeoffs --out DIR [--quick]``.

On the same seeded scenes it runs ``sample`` for a grid of configurations (reconstruction mode and
pose source x render preset x view count, geometry level of detail, the stability cases where
SfM fails), each in its own process into ``DIR/runs/<id>/<seed>`` (finished runs are reused), then
measures every cloud the same way: accuracy and bar completeness against the true surfaces, label
agreement, the baseline segmenter's AP and the inspection's spacing and diameter errors.  It also
measures the inspection methods (Hough against least squares, spacing) on one exact cloud under
added noise and thinning, and the build cost of each level of detail.

Writes ``runs.csv``, ``inspection.csv``, ``lod.csv``, four charts and ``tradeoffs.md`` to DIR.
Every number in a table of the report is a cell of the CSV row its ``run`` column names.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..common.errors import UserError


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

    def arguments(self) -> list[str]:
        args = ["--mode", self.mode, "--views", str(self.views), "--preset", self.preset,
                "--level-of-detail", self.lod]
        if self.mode == "sfm-mvs":
            args += ["--pose-source", self.pose_source]
        if self.mode == "depth":
            args.append("--no-images")  # the mode's own cost; renders are the sfm-mvs rows' cost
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


SIZES = {
    # The tests' configuration: every chart and table, in about two minutes.
    "tiny": Size(_SMALL_SCENE, _SMALL_PARAMS, (
        Run("mesh-v8", "reconstruction", "mesh", 8),
        Run("depth-v8", "reconstruction", "depth", 8),
        Run("depth-v8-coarse", "lod", "depth", 8, preset="draft", lod="coarse"),
        _sfm(8),
        _sfm(4, group="stability"),
    ), (0,), (0.0, 1.0), (1.0,)),
    # --quick: the small scene, about 10 minutes on 2 cores.
    "quick": Size(_SMALL_SCENE, _SMALL_PARAMS, (
        Run("mesh-v12", "reconstruction", "mesh", 12),
        Run("depth-v12", "reconstruction", "depth", 12),
        Run("depth-v24", "reconstruction", "depth", 24), Run("depth-v48", "reconstruction", "depth", 48),
        _sfm(8), _sfm(12), _sfm(24), _sfm(48), _sfm(12, preset="standard"), _sfm(12, pose_source="known"),
        _sfm(12, group="lod", lod="coarse", preset="draft"), _sfm(12, group="lod", lod="full", preset="draft"),
        _sfm(4, group="stability"), _sfm(12, group="stability", ground="none", tag="-no-ground"),
    ), (0,), (0.0, 0.5, 1.0, 2.0), (1.0, 0.25)),
    # The default: the slab default at the paper's view counts, two seeds (hours on 2 cores).
    "full": Size(("--layout", "slab", "--param", "bars_x=10", "--param", "bars_y=10", "--resolution", "640x480"),
                 {"bars_x": 10, "bars_y": 10}, (
        Run("mesh-v48", "reconstruction", "mesh", 48),
        Run("depth-v24", "reconstruction", "depth", 24), Run("depth-v48", "reconstruction", "depth", 48),
        _sfm(24), _sfm(48), _sfm(48, preset="standard"), _sfm(48, pose_source="known"),
        _sfm(48, group="lod", lod="coarse", preset="draft"), _sfm(48, group="lod", lod="full", preset="draft"),
        _sfm(12, group="stability"), _sfm(48, group="stability", ground="none", tag="-no-ground"),
    ), (0, 1), (0.0, 0.5, 1.0, 2.0), (1.0, 0.25)),
}

RUN_COLUMNS = ("run", "id", "seed", "group", "mode", "pose_source", "preset", "views", "lod", "ground", "gsd_mm",
               "status", "reason", "render_s", "reconstruction_s", "labels_s", "total_s", "peak_rss_mb", "points",
               "registration_ratio", "camera_rmse_mm", "accuracy_median_mm", "completeness_bars_pct",
               "label_agreement_pct", "ap50", "ap", "spacing_mae_mm", "spacings_measured", "diameter_hough_pct",
               "diameter_lsq_pct", "inspection_error")
INSPECTION_COLUMNS = ("run", "noise_mm", "keep_share", "points", "diameter_hough_pct", "diameter_lsq_pct",
                      "spacing_mae_mm", "spacings_measured", "seconds", "inspection_error")
LOD_COLUMNS = ("run", "level", "gsd_mm", "detail_chosen", "vertices", "build_cold_s", "build_warm_s")
COMPLETENESS_TOLERANCE_M = 0.002  # the tolerance of the samples' own completeness (core/quality.py)


def run_suite(out: Path, size_name: str = "full", show_progress: bool = True) -> dict:
    from tqdm import tqdm

    if size_name not in SIZES:
        raise UserError(f"{size_name!r} is not a size; allowed: {', '.join(SIZES)}", field="--size")
    size = SIZES[size_name]
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(run, seed) for run in size.runs for seed in size.seeds]
    rows = []
    for run, seed in tqdm(jobs, desc="tradeoffs", unit="run", disable=None if show_progress else True):
        folder = out / "runs" / run.id / f"{seed:06d}"
        metrics = _sample(size, run, seed, folder)
        rows.append(_run_row(run, seed, folder, metrics))
    exact = next(r for r in size.runs if r.mode == "mesh")
    inspection = _inspection_rows(out / "runs" / exact.id / f"{size.seeds[0]:06d}", size, show_progress)
    lod = _lod_rows(size, rows)
    _write_csv(out / "runs.csv", RUN_COLUMNS, rows)
    _write_csv(out / "inspection.csv", INSPECTION_COLUMNS, inspection)
    _write_csv(out / "lod.csv", LOD_COLUMNS, lod)
    from . import tradeoff_report

    tradeoff_report.write(out, size_name, rows, inspection, lod)
    return {"runs": rows, "inspection": inspection, "lod": lod}


def _sample(size: Size, run: Run, seed: int, folder: Path) -> dict | str:
    """The run's metrics (a finished folder is reused), or the error line of a run that crashed."""
    from ..pipeline.dataset import worker_command

    if not (folder / "metrics.json").is_file():
        command = [*worker_command(), "sample", *size.scene, *run.arguments(), "--seed", str(seed),
                   "--out", str(folder)]
        done = subprocess.run(command, capture_output=True, text=True, env=dict(os.environ, TQDM_DISABLE="1"))
        if done.returncode not in (0, 3):  # 3: a failed reconstruction, still a complete run
            lines = [line for line in done.stderr.splitlines() if line.strip()]
            return lines[-1] if lines else f"exit {done.returncode}"
    return json.loads((folder / "metrics.json").read_text(encoding="utf-8"))


def _run_row(run: Run, seed: int, folder: Path, metrics: dict | str) -> dict:
    row = {"run": f"{run.id}/{seed}", "id": run.id, "seed": seed, "group": run.group, "mode": run.mode,
           "pose_source": run.pose_source if run.mode == "sfm-mvs" else "", "preset": run.preset,
           "views": run.views, "lod": run.lod, "ground": run.ground or "seeded"}
    if isinstance(metrics, str):
        return row | {"status": "error", "reason": metrics}
    spec = json.loads((folder / "spec.json").read_text(encoding="utf-8"))
    row["gsd_mm"] = spec["geometry"]["target_gsd_mm"]
    stages = metrics["stages"]
    photo = metrics.get("photogrammetry", {})
    row |= {"status": metrics["status"], "reason": metrics.get("reason", ""),
            "preset": metrics.get("capture", {}).get("preset", run.preset),
            "render_s": _round(stages.get("render", {}).get("seconds"), 1),
            "reconstruction_s": _round(stages.get("reconstruction", {}).get("seconds"), 1),
            "labels_s": _round(stages.get("labels", {}).get("seconds"), 2),
            "total_s": _round(metrics.get("total_seconds"), 1),
            "peak_rss_mb": _round(max(s["peak_rss_mb"] for s in stages.values()), 0), "points": metrics.get("points"),
            "registration_ratio": _round(photo.get("sfm", {}).get("registration_ratio"), 3),
            "camera_rmse_mm": _round(photo.get("alignment", {}).get("camera_rmse_mm"), 2)}
    if metrics["status"] != "ok":
        return row
    return row | _downstream(folder, metrics)


def _downstream(folder: Path, metrics: dict) -> dict:
    """The same measurements on every cloud, cached beside it (downstream.json)."""
    cache = folder / "downstream.json"
    if cache.is_file():
        return json.loads(cache.read_text(encoding="utf-8"))
    from ..formats import ply
    from ..model import spec as spec_mod
    from .inspection import segmentation_ap
    from ..inspection.design_check import inspect

    data = ply.read(folder / "points.ply")
    xyz = np.column_stack([data["x"], data["y"], data["z"]]).astype(float)
    design = spec_mod.check(json.loads((folder / "spec.json").read_text(encoding="utf-8")))
    ap = segmentation_ap(data, xyz)
    result = {**_fidelity(folder, data, xyz),
              "label_agreement_pct": _round(100 * metrics["label_agreement_nearest_neighbour"], 2),
              "ap50": _round(ap["ap50"], 1), "ap": _round(ap["ap_coco"], 1)}
    try:
        result |= _inspection_errors(inspect(design, xyz).report)
    except UserError as exc:  # a cloud too thin to inspect is a result of its configuration
        result["inspection_error"] = str(exc)
    cache.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    return result


def _inspection_errors(report: dict) -> dict:
    from .inspection import diameter_accuracy, spacing_errors

    spacing = spacing_errors([{"report": report}])
    return {"spacing_mae_mm": _round(spacing.get("mae"), 2), "spacings_measured": spacing["n"],
            "diameter_hough_pct": _round(diameter_accuracy([{"report": report}], 0, 99, "hough")[0], 1),
            "diameter_lsq_pct": _round(diameter_accuracy([{"report": report}], 0, 99, "lsq")[0], 1)}


def _fidelity(folder: Path, data, xyz) -> dict:
    """Accuracy: median distance of the points to the nearest true surface (a bar, or the ground plane
    z = 0); bar completeness: share of the true bar surface (gt_points.ply, a uniform sampling) with a
    point within 2 mm.  One definition for every mode, so the modes compare."""
    from scipy.spatial import cKDTree

    from ..formats import ply

    to_surface = np.minimum(data["distance"], np.abs(xyz[:, 2]))
    truth = ply.read(folder / "gt_points.ply")
    true_xyz = np.column_stack([truth["x"], truth["y"], truth["z"]]).astype(float)
    gap = cKDTree(xyz).query(true_xyz, distance_upper_bound=COMPLETENESS_TOLERANCE_M, workers=-1)[0]
    return {"accuracy_median_mm": _round(float(np.median(to_surface)) * 1000, 3),
            "completeness_bars_pct": _round(100 * float(np.mean(gap <= COMPLETENESS_TOLERANCE_M)), 1)}


def _inspection_rows(folder: Path, size: Size, show_progress: bool) -> list[dict]:
    """Hough against least squares and the spacings, on the exact cloud under noise and thinning."""
    import time

    from tqdm import tqdm

    from ..formats import ply
    from ..model import spec as spec_mod
    from ..inspection.design_check import inspect
    from ..common.rng import stream

    data = ply.read(folder / "points.ply")
    xyz = np.column_stack([data["x"], data["y"], data["z"]]).astype(float)
    design = spec_mod.check(json.loads((folder / "spec.json").read_text(encoding="utf-8")))
    rows = []
    cases = [(noise, share) for share in size.keep_shares for noise in size.noise_mm]
    for k, (noise, share) in enumerate(tqdm(cases, desc="inspection methods", unit="case",
                                            disable=None if show_progress else True)):
        rng = stream(design["seed"], "reconstruction", 9, k)
        keep = rng.uniform(size=len(xyz)) < share
        points = xyz[keep] + rng.normal(0.0, noise / 1000, (int(keep.sum()), 3))
        started = time.perf_counter()
        row = {"run": f"noise{noise:g}-keep{share:g}", "noise_mm": noise, "keep_share": share, "points": len(points)}
        try:
            row |= _inspection_errors(inspect(design, points).report)
        except UserError as exc:
            row["inspection_error"] = str(exc)
        rows.append(row | {"seconds": _round(time.perf_counter() - started, 1)})
    return rows


def _lod_rows(size: Size, rows: list[dict]) -> list[dict]:
    """Vertices and build time per level, at the capture's GSD (the runs' own target)."""
    from .suites import measure_build

    gsd_mm = _capture_gsd_mm(rows)
    out = []
    for level in ("auto", "plain", "coarse", "full"):
        result = measure_build({"layout": "slab", "params": size.layout_params, "level": level, "gsd_mm": gsd_mm,
                           "repeats": 2})
        out.append({"run": f"build-{level}", "level": level, "gsd_mm": gsd_mm,
                    "detail_chosen": "/".join(result["levels"]),
                    "vertices": result["vertices"], "build_cold_s": _round(result["cold_s"], 3),
                    "build_warm_s": _round(result["warm_s"], 3)})
    return out


def _capture_gsd_mm(rows: list[dict]) -> float:
    finished = [r for r in rows if r.get("gsd_mm") is not None]
    if not finished:
        raise UserError("no run of the suite finished; see the errors in runs.csv", field="bench")
    return finished[0]["gsd_mm"]


def _round(value, digits: int):
    if value is None:
        return None
    return round(float(value), digits) if digits else int(round(float(value)))


def _write_csv(path: Path, columns: tuple, rows: list[dict]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({key: ("" if row.get(key) is None else row.get(key)) for key in columns})
    os.replace(tmp, path)
