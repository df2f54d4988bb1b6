"""``bench --suite photos-dense --reinspect DIR``: what the dense step's image size costs and buys.

The scans that ``bench --suite photos --keep-scans DIR`` kept (photographed at a phone's 1920x1440,
dense stereo at reconstruct's default ``--max-image-size``) are made again from their own sparse
models at smaller sizes, the dense step alone (``photo_scan.dense_again``), and each cloud is inspected
as ``inspect --scan`` inspects it: the outlines are read in the full-size photographs either way, so
the size changes what the cloud gives (segmentation, spacings, the axes the outlines are read about).
Each remade scan is kept beside its scene (``scan-dense-SIZE``): a rerun inspects it again and keeps
the seconds its dense step took when it was made.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..formats import scans
from ..inspection.design_check import inspect
from ..inspection.silhouette import dense_side_px, views_of_scan
from ..model import spec as spec_mod
from ..pipeline.photo_scan import dense_again
from .inspection import LARGE_MM, SMALL_MM, diameter_accuracy, spacing_errors
from .photos_suite import issues_cell, sized_cell

SIDES_PX = (800, 1200)  # beside the kept scans' own (reconstruct's default, 1600)


def run_dense_size_suite(kept: Path, sides=SIDES_PX) -> dict:
    """Per kept scene, its own scan and one remade at each of ``sides``, each inspected."""
    scenes = sorted(p for p in Path(kept).iterdir() if (p / "scan" / "points.ply").is_file()
                    and (p / "truth" / "spec.json").is_file())
    rows = []
    for scene in tqdm(scenes, desc="bench photos-dense", unit="scene", disable=None):
        design = spec_mod.check(json.loads((scene / "truth" / "spec.json").read_text(encoding="utf-8")))
        rows.append(_inspected(scene.name, scene / "scan", design))
        for side in sides:
            remade = scene / f"scan-dense-{side}"
            if not (remade / "points.ply").is_file():
                dense_again(scene / "scan", remade, side)
            rows.append(_inspected(scene.name, remade, design))
    return {"kept": str(kept), "rows": rows}


def _inspected(scene: str, scan: Path, design: dict) -> dict:
    record = json.loads((scan / "reconstruction.json").read_text(encoding="utf-8"))
    started = time.perf_counter()
    report = inspect(design, scans.read_scan(scan / "points.ply").points, views=views_of_scan(scan)).report
    return {"scene": scene, "side_px": dense_side_px(record), "dense_s": record["seconds"]["dense"],
            "fusion_s": record["seconds"]["fusion"], "points": record["points"],
            "inspect_s": time.perf_counter() - started, "report": report}


def dense_size_report(result: dict) -> str:
    lines = ["", "## Dense image size against time and inspection (photos-dense: the kept full-size scans)", "",
             "`bench --suite photos --size full --keep-scans DIR` keeps each scene's photographs (60, 1920x1440) "
             "and scan; `bench --suite photos-dense --reinspect DIR` makes each cloud again from the scan's own "
             "sparse model with the dense step at a smaller size, and inspects every cloud with no truth used "
             "(the outlines are read in the full-size photographs either way).  The dense and fusion seconds "
             "are those of the run that made the cloud; the scenes carry no defects, so every issue is false.", "",
             "| scene | dense images (long side) | dense / fusion s | points | lines off their bars (median) "
             "| spacings measured | spacing ME / MAE / MRE | D25-D32 | D10-D13 | bars sized | issues | inspect s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in result["rows"]:
        sp = spacing_errors([row])
        large, n_large = diameter_accuracy([row], *LARGE_MM)
        small, n_small = diameter_accuracy([row], *SMALL_MM)
        lines.append(f"| {row['scene']} | {row['side_px']} px | {row['dense_s']:.0f} / {row['fusion_s']:.0f} | "
                     f"{row['points']:,} | {_line_offset_mm(row['report']):.1f} mm | {sp['n']} of {sp['designed']} | "
                     + (f"{sp['me']:.2f} / {sp['mae']:.2f} mm / {sp['mre']:.2f} %" if sp["n"] else "-") + " | "
                     + (f"{large:.1f} % ({n_large})" if large is not None else "-") + " | "
                     + (f"{small:.1f} % ({n_small})" if small is not None else "-")
                     + f" | {sized_cell(row['report'])} | {issues_cell(row['report'])} | {row['inspect_s']:.0f} |")
    return "\n".join(lines + ["", *_findings(result["rows"])]) + "\n"


def _line_offset_mm(report: dict) -> float:
    """The median distance of the measured lines from the design bars they matched: how well the cloud's
    line fits sit on the bars, which the spacings inherit."""
    return float(np.median([line["match_distance_mm"] for line in report["lines"]
                            if line["match_distance_mm"] is not None] or [np.nan]))


def _findings(rows: list[dict]) -> list[str]:
    out = []
    largest = max((row["side_px"] for row in rows), default=None)
    for side in sorted({row["side_px"] for row in rows}):
        group = [row for row in rows if row["side_px"] == side]
        seconds = np.mean([row["dense_s"] + row["fusion_s"] for row in group])
        full = [r for r in rows if r["side_px"] == largest and r["scene"] in {g["scene"] for g in group}]
        share = seconds / np.mean([r["dense_s"] + r["fusion_s"] for r in full]) if full else None
        sp = spacing_errors(group)
        issues = sum(len(row["report"]["issues"]) for row in group)
        out.append(f"- {side} px, {len(group)} scene{'s' if len(group) != 1 else ''}: dense and fusion "
                   f"{seconds:.0f} s a scene" + (f" ({share:.0%} of {largest} px's)" if side != largest and share else "")
                   + f"; lines {np.median([_line_offset_mm(row['report']) for row in group]):.1f} mm off their bars"
                   + (f"; spacing MAE {sp['mae']:.2f} mm over {sp['n']} of {sp['designed']} spacings" if sp["n"] else "")
                   + f"; {issues} false issue{'' if issues == 1 else 's'}.")
    return out
