"""The trade-off suite's measurements (bench/tradeoffs.py): one CSV row per run, the inspection
methods under noise and thinning, and the build cost of each level of detail.

Every cloud is measured the same way whatever made it: accuracy and bar completeness against the
true surfaces, label agreement, the baseline segmenter's AP and the inspection's errors.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

from ..common.errors import Unusable, UserError
from ..common.rng import stream
from ..formats import ply
from ..formats.staged import write_text
from ..inspection.design_check import inspect
from ..model import spec as spec_mod
from ..truth.quality import TOLERANCE_M
from ..truth.usability import usable_of
from .build_suite import measure_build
from .inspection import diameter_accuracy, segmentation_ap, spacing_errors


def rounded(value, digits: int):
    if value is None:
        return None
    return round(float(value), digits) if digits else int(round(float(value)))


def _resolution(metrics: dict) -> str | None:
    size = metrics.get("capture", {}).get("resolution")
    return f"{size[0]}x{size[1]}" if size else None


def _beauty_images(metrics: dict) -> str:
    """Whether the run rendered its beauty images: measured, from the seconds it spent on them."""
    return "yes" if (metrics.get("render_seconds") or {}).get("beauty", 0.0) > 0 else "no"


def run_row(run, seed: int, folder: Path, metrics: dict | str) -> dict:
    """The CSV row of one run (``metrics``: its metrics.json, or the line saying why it made none)."""
    row = {"run": f"{run.id}/{seed}", "id": run.id, "seed": seed, "group": run.group, "mode": run.mode,
           "pose_source": run.pose_source if run.mode == "sfm-mvs" else "", "preset": run.preset,
           "preset_asked": run.preset, "views": run.views, "lod": run.lod, "ground": run.ground or "seeded"}
    if isinstance(metrics, str):
        return row | {"status": "error", "reason": metrics, "usable": "no", "usable_failures": metrics}
    spec = json.loads((folder / "spec.json").read_text(encoding="utf-8"))
    stages = metrics["stages"]
    photo = metrics.get("photogrammetry", {})
    usable = usable_of(metrics)
    row |= {"gsd_mm": spec["geometry"]["target_gsd_mm"], "status": metrics["status"],
            "reason": metrics.get("reason", ""), "preset": metrics.get("capture", {}).get("preset", run.preset),
            "resolution": _resolution(metrics), "beauty_images": _beauty_images(metrics),
            "render_s": rounded(stages.get("render", {}).get("seconds"), 1),
            "reconstruction_s": rounded(stages.get("reconstruction", {}).get("seconds"), 1),
            "labels_s": rounded(stages.get("labels", {}).get("seconds"), 2),
            "total_s": rounded(metrics.get("total_seconds"), 1),
            "peak_rss_mb": rounded(max(s["peak_rss_mb"] for s in stages.values()), 0), "points": metrics.get("points"),
            "registration_ratio": rounded(photo.get("sfm", {}).get("registration_ratio"), 3),
            "camera_rmse_mm": rounded(photo.get("alignment", {}).get("camera_rmse_mm"), 2),
            "visible_bars_pct": rounded(_times_100(usable.get("completeness_bars")), 1),
            "usable": "yes" if usable["ok"] else "no", "usable_failures": "; ".join(usable["failures"])}
    if metrics["status"] != "ok":
        return row
    return row | downstream(folder, metrics)


def _times_100(share: float | None) -> float | None:
    return None if share is None else 100 * share


def downstream(folder: Path, metrics: dict) -> dict:
    """The same measurements on every cloud, cached beside it (downstream.json)."""
    cache = folder / "downstream.json"
    if cache.is_file():
        return json.loads(cache.read_text(encoding="utf-8"))
    data = ply.read(folder / "points.ply")
    xyz = ply.xyz_of(data)
    design = spec_mod.check(json.loads((folder / "spec.json").read_text(encoding="utf-8")))
    ap = segmentation_ap(data, xyz)
    result = {**fidelity(folder, data, xyz),
              "label_agreement_pct": rounded(100 * metrics["label_agreement_nearest_neighbour"], 2),
              "ap50": rounded(ap["ap50"], 1), "ap": rounded(ap["ap_coco"], 1)}
    try:
        result |= inspection_errors(inspect(design, xyz).report)
    except (Unusable, UserError) as exc:  # a cloud too thin to inspect is a result of its configuration
        result["inspection_error"] = str(exc)
    write_text(cache, json.dumps(result, indent=1) + "\n")
    return result


def inspection_errors(report: dict) -> dict:
    spacing = spacing_errors([{"report": report}])
    return {"spacing_mae_mm": rounded(spacing.get("mae"), 2), "spacings_measured": spacing["n"],
            "diameter_hough_pct": rounded(diameter_accuracy([{"report": report}], 0, 99, "hough")[0], 1),
            "diameter_lsq_pct": rounded(diameter_accuracy([{"report": report}], 0, 99, "lsq")[0], 1)}


def fidelity(folder: Path, data, xyz) -> dict:
    """Accuracy: median distance of the points to the nearest true surface (a bar, or the ground plane
    z = 0); bar completeness: share of the whole true bar surface (gt_points.ply, a uniform sampling,
    seen or not) with a point within the samples' tolerance.  One definition for every mode, so the
    modes compare."""
    to_surface = np.minimum(data["distance"], np.abs(xyz[:, 2]))
    true_xyz = ply.read_xyz(folder / "gt_points.ply")
    gap = cKDTree(xyz).query(true_xyz, distance_upper_bound=TOLERANCE_M, workers=-1)[0]
    return {"accuracy_median_mm": rounded(float(np.median(to_surface)) * 1000, 3),
            "completeness_bars_pct": rounded(100 * float(np.mean(gap <= TOLERANCE_M)), 1)}


def inspection_rows(folder: Path, size, show_progress: bool) -> list[dict]:
    """Hough against least squares and the spacings, on the exact cloud under noise and thinning."""
    xyz = ply.read_xyz(folder / "points.ply")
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
            row |= inspection_errors(inspect(design, points).report)
        except (Unusable, UserError) as exc:
            row["inspection_error"] = str(exc)
        rows.append(row | {"seconds": rounded(time.perf_counter() - started, 1)})
    return rows


def lod_rows(size, rows: list[dict]) -> list[dict]:
    """Vertices and build time per level, at the capture's GSD (the runs' own target)."""
    gsd_mm = capture_gsd_mm(rows)
    out = []
    for level in ("auto", "plain", "coarse", "full"):
        result = measure_build({"layout": "slab", "params": size.layout_params, "level": level, "gsd_mm": gsd_mm,
                                "repeats": 2})
        out.append({"run": f"build-{level}", "level": level, "gsd_mm": gsd_mm,
                    "detail_chosen": "/".join(result["levels"]),
                    "vertices": result["vertices"], "build_cold_s": rounded(result["cold_s"], 3),
                    "build_warm_s": rounded(result["warm_s"], 3)})
    return out


def capture_gsd_mm(rows: list[dict]) -> float:
    finished = [r for r in rows if r.get("gsd_mm") is not None]
    if not finished:
        raise UserError("no run of the suite finished; see the errors in runs.csv", field="bench")
    return finished[0]["gsd_mm"]
