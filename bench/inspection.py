"""``bench --suite inspect``: the baseline segmenter and the inspection on paper-like slabs and
columns over several seeds, beside the inspection paper's and the synthetic-data paper's figures.

Each sample is made without defects, so its spec is the design and every measured spacing and
diameter has a known true value: spacing ME / MAE / MRE over all measured spacings, diameter
accuracy at the bar level for D25-D32 and D10-D13, and AP of the baseline segmenter against the
sample's labels.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

CONFIGS = [("slab", "mesh"), ("column", "mesh"), ("slab", "depth"), ("column", "depth"), ("slab", "sfm-mvs")]
SEEDS = (0, 1)
SEEDS_OF = {"sfm-mvs": (0,)}  # ten minutes a sample on 2 cores
SCENE = {"slab": [], "column": ["--param", "height_m=1.2"]}
# Inspection reads points only: depth renders no beauty images (they colour the points, nothing more).
MODE_ARGS = {"mesh": [], "depth": ["--no-images"], "sfm-mvs": []}


def _package() -> str:
    return __package__.rsplit(".", 1)[0]


def run_inspect_suite() -> list[dict]:
    from ..formats import ply
    from ..model import spec as spec_mod
    from ..inspection.design_check import inspect

    rows = []
    jobs = [(layout, mode, seed) for layout, mode in CONFIGS for seed in SEEDS_OF.get(mode, SEEDS)]
    for layout, mode, seed in tqdm(jobs, desc="bench inspect", unit="sample", disable=None):
        with tempfile.TemporaryDirectory() as tmp:
            started = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", _package(), "sample", "--layout", layout, "--seed", str(seed),
                                   "--mode", mode, *MODE_ARGS[mode], *SCENE[layout], "--out", f"{tmp}/s"],
                                  capture_output=True, text=True)
            if done.returncode == 3:  # a failed reconstruction: nothing to inspect (its reason is in metrics.json)
                continue
            if done.returncode != 0:
                raise RuntimeError(f"bench sample failed: {done.stderr.strip().splitlines()[-1:]}")
            sample_s = time.perf_counter() - started
            design = spec_mod.check(json.loads(Path(f"{tmp}/s/spec.json").read_text()))
            data = ply.read(Path(f"{tmp}/s/points.ply"))
        xyz = np.column_stack([data["x"], data["y"], data["z"]]).astype(float)
        result = inspect(design, xyz)
        report = result.report
        rows.append({"layout": layout, "mode": mode, "seed": seed, "points": len(xyz), "sample_s": sample_s,
                     "report": report, "segmentation": segmentation_ap(data, xyz)})
    return rows


def segmentation_ap(data, xyz) -> dict:
    """The baseline segmenter's AP against a sample's labels, all bars as one class."""
    from ..inspection import instance_metrics
    from ..inspection.segment import segment

    result = segment(xyz)
    scores = np.array([result.scores.get(int(i), 0.0) for i in result.instance])
    prediction = instance_metrics.prediction_from_instances(result.instance, scores=scores)
    return instance_metrics.evaluate(data["instance"], data["semantic"], prediction,
                                     instance_metrics.PRODUCT_CLASSES)["all"]


def diameter_accuracy(rows, low_mm, high_mm, method: str = "hough") -> tuple[float | None, int]:
    """Share (%) of inspected bars sized low..high mm whose class (``hough`` or ``lsq``) is the design's."""
    from ..model.rebar_tables import bar_size
    from ..inspection.design_check import same_size

    hits = [same_size(b["measured"][method], b["designation"]) for r in rows for b in r["report"]["bars"]
            if b["measured"] and b["status"] != "not_inspected" and low_mm <= bar_size(b["designation"]).diameter_mm <= high_mm]
    return (100 * float(np.mean(hits)) if hits else None), len(hits)


def spacing_errors(rows) -> dict:
    items = [s for r in rows for s in r["report"]["spacings"] if s["measured_mm"] is not None]
    if not items:
        return {"n": 0}
    error = np.array([s["error_mm"] for s in items])
    relative = np.abs(error) / np.array([s["design_mm"] for s in items]) * 100
    return {"n": len(items), "me": float(error.mean()), "mae": float(np.abs(error).mean()), "mre": float(relative.mean()),
            "designed": sum(len(r["report"]["spacings"]) for r in rows)}


def _targets(rows: list[dict]) -> list[str]:
    """The issue's targets, judged on the depth-mode clouds (what the cameras see, with MVS-like errors)."""
    out = ["", "| target (depth mode, per layout) | measured | met |", "|---|---|---|"]
    for layout in ("slab", "column"):
        group = [r for r in rows if r["layout"] == layout and r["mode"] == "depth"]
        if not group:
            continue
        sp = spacing_errors(group)
        large, _ = diameter_accuracy(group, 25.0, 33.0)
        small, _ = diameter_accuracy(group, 9.0, 13.0)
        for name, value, goal, unit in (("spacing MAE <= 1.0 mm", sp.get("mae"), 1.0, "mm"),
                                        ("diameter accuracy D25-D32 >= 98 %", large, 98.0, "%"),
                                        ("diameter accuracy D10-D13 >= 90 %", small, 90.0, "%")):
            if value is None:
                continue
            met = value <= goal if unit == "mm" else value >= goal
            out.append(f"| {layout}: {name} | {value:.2f} {unit} | {'yes' if met else 'no'} |")
    return out


def _mean_score(rows: list[dict], key: str) -> float:
    """Mean of one segmentation score over the samples; a sample without it counts 0."""
    return float(np.mean([r["segmentation"][key] if r["segmentation"][key] is not None else 0.0 for r in rows]))


def _photogrammetry_finding(rows: list[dict]) -> list[str]:
    """What the photogrammetric row says beside the simulated-depth slab, in the rows' own numbers."""
    group = [r for r in rows if r["mode"] == "sfm-mvs"]
    if not group:
        return []
    depth = [r for r in rows if r["mode"] == "depth" and r["layout"] == "slab"]
    sp = spacing_errors(group)
    points = int(np.mean([r["points"] for r in group]))
    ap50 = _mean_score(group, "ap50")
    against = f" against {_mean_score(depth, 'ap50'):.1f} on the `depth` slab" if depth else ""
    return ["", f"The targets are judged on `depth` clouds (every surface the cameras see, with MVS-like noise, "
                f"holes and outliers). The `sfm-mvs` slab ({points:,} points) has {sp['n']} of "
                f"{sp.get('designed', 0)} spacings measured and AP50 {ap50:.1f}{against}. The CPU dense stereo "
                "keeps less of the thin bars than of the ground (the photogrammetry section's bar completeness), "
                "and what it misses the inspection cannot measure."]


def inspect_report(rows: list[dict]) -> str:
    lines = ["", "## Inspection: baseline segmenter, diameters and spacings against the truth", "",
             f"`sample --layout L --seed S --mode M` (column: `--param height_m=1.2`; depth: `--no-images`), seeds "
             f"{', '.join(map(str, SEEDS))} (sfm-mvs: {', '.join(map(str, SEEDS_OF['sfm-mvs']))}), "
             "then `inspect` with the sample's own spec as the design (no defects: every spacing and diameter has "
             "a known true value). Diameter accuracy is at the bar level (majority of the Hough classes of the "
             "bar's lines) over the bars found; spacing errors over every measured design spacing. Segmentation: "
             "AP of the baseline segmenter against the sample's labels, all bars as one class.", "",
             "| layout | mode | samples | points | spacing ME / MAE / MRE | spacings measured | diameter acc. D25-D32 "
             "| D10-D13 | AP50 | AP (0.50:0.95) | precision / recall @0.5 | s: sample / segment / diameters |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for layout, mode in CONFIGS:
        group = [r for r in rows if r["layout"] == layout and r["mode"] == mode]
        if not group:
            continue
        sp = spacing_errors(group)
        large, n_large = diameter_accuracy(group, 25.0, 33.0)
        small, n_small = diameter_accuracy(group, 9.0, 13.0)
        mean = lambda key: _mean_score(group, key)
        secs = lambda key: float(np.mean([r["report"]["seconds"][key] for r in group]))
        spacing_cell = (f"{sp['me']:.2f} / {sp['mae']:.2f} mm / {sp['mre']:.2f} %" if sp["n"] else "-")
        lines.append(
            f"| {layout} | {mode} | {len(group)} | {int(np.mean([r['points'] for r in group])):,} | {spacing_cell} | "
            f"{sp['n']} of {sp.get('designed', 0)} | "
            + (f"{large:.1f} % ({n_large})" if large is not None else "-") + " | "
            + (f"{small:.1f} % ({n_small})" if small is not None else "-") + " | "
            f"{mean('ap50'):.1f} | {mean('ap_coco'):.1f} | {mean('precision50'):.1f} / {mean('recall50'):.1f} | "
            f"{np.mean([r['sample_s'] for r in group]):.0f} / {secs('segmentation'):.1f} / {secs('diameters'):.1f} |")
    lines += _targets(rows)
    lines += _photogrammetry_finding(rows)
    lines += ["", "Beside the papers: inspection paper (real column, SfM): spacing ME 0.06 mm, MAE 1.61 mm, MRE 0.98 %; "
              "diameter accuracy D25-D32 95.5 %, D10-D13 77.8 % (rebar level); segmentation precision > 90 %, recall "
              "> 97 %. Synthetic-data paper: OneFormer3D 99.4 mAP on synthetic, 92.1 on real scans. Targets of this "
              "project: spacing MAE <= 1.0 mm, diameter accuracy >= 98 % (large) and >= 90 % (small).", ""]
    return "\n".join(lines)
