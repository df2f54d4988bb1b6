"""``bench --suite inspect``: the baseline segmenter and the inspection on paper-like slabs and
columns over several seeds, beside the inspection paper's and the synthetic-data paper's figures.

Each sample is made without defects, so its spec is the design and every measured spacing and
diameter has a known true value: spacing ME / MAE / MRE over all measured spacings, diameter
accuracy at the bar level for D25-D32 and D10-D13, and AP of the baseline segmenter against the
sample's labels.  The targets are judged on every mode's own row.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..common.errors import Unusable
from ..formats import ply
from ..inspection import instance_metrics
from ..inspection.design_check import inspect, same_size
from ..inspection.segment import segment
from ..inspection.silhouette import views_of_scan
from ..model import spec as spec_mod
from ..model.rebar_tables import bar_size
from ..pipeline.runner import run_sample
from ..truth.usability import usable_of

CONFIGS = [("slab", "mesh"), ("column", "mesh"), ("slab", "depth"), ("column", "depth"), ("slab", "sfm-mvs")]
# Seeds no inspection rule was chosen on (those were 0 and 1); sfm-mvs takes five minutes a sample on 2 cores
SIZES = {"full": tuple(range(20, 28)), "quick": (20, 21), "tiny": (20,)}
SCENE = {"slab": [], "column": ["--param", "height_m=1.2"]}
# Inspection reads points only: depth renders no beauty images (they colour the points, nothing more).
MODE_ARGS = {"mesh": [], "depth": ["--no-images"], "sfm-mvs": []}
LARGE_MM, SMALL_MM = (25.0, 33.0), (9.0, 13.0)  # D25-D32 and D10-D13
SPACING_MAE_TARGET_MM = 1.0
LARGE_TARGET_PCT, SMALL_TARGET_PCT = 98.0, 90.0


def run_inspect_suite(size: str = "full") -> list[dict]:
    rows = []
    jobs = [(layout, mode, seed) for layout, mode in CONFIGS for seed in SIZES[size]]
    for layout, mode, seed in tqdm(jobs, desc="bench inspect", unit="sample", disable=None):
        with tempfile.TemporaryDirectory() as tmp:
            started = time.perf_counter()
            metrics = run_sample(["--layout", layout, "--seed", str(seed), "--mode", mode, *MODE_ARGS[mode],
                                  *SCENE[layout]], Path(tmp) / "s")
            if isinstance(metrics, str):
                raise RuntimeError(f"bench sample {layout} {mode} seed {seed} failed: {metrics}")
            row = {"layout": layout, "mode": mode, "seed": seed, "usable": usable_of(metrics),
                   "quality": metrics.get("quality") or {}}
            if metrics["status"] != "ok":  # a failed reconstruction: nothing to inspect, its reason is the row
                rows.append(row | {"failed": metrics.get("reason", "failed")})
                continue
            sample_s = time.perf_counter() - started
            design = spec_mod.check(json.loads((Path(tmp) / "s" / "spec.json").read_text()))
            data = ply.read(Path(tmp) / "s" / "points.ply")
            xyz = ply.xyz_of(data)
            try:  # as `inspect --scan` does: an sfm-mvs sample's photographs size its bars
                report = inspect(design, xyz, views=views_of_scan(Path(tmp) / "s")).report
            except Unusable as outcome:  # too little steel in the cloud to register: a result, the row says why
                rows.append(row | {"failed": str(outcome)})
                continue
        rows.append(row | {"points": len(xyz), "sample_s": sample_s, "report": report,
                           "segmentation": segmentation_ap(data, xyz)})
    return rows


def segmentation_ap(data, xyz) -> dict:
    """The baseline segmenter's AP against a sample's labels, all bars as one class."""
    result = segment(xyz)
    scores = np.array([result.scores.get(int(i), 0.0) for i in result.instance])
    prediction = instance_metrics.prediction_from_instances(result.instance, scores=scores)
    return instance_metrics.evaluate(data["instance"], data["semantic"], prediction,
                                     instance_metrics.PRODUCT_CLASSES)["all"]


def _in_range(designation: str, low_mm: float, high_mm: float) -> bool:
    return low_mm <= bar_size(designation).diameter_mm <= high_mm


def diameter_accuracy(rows, low_mm, high_mm, method: str = "designation") -> tuple[float | None, int]:
    """Share (%) of inspected bars sized low..high mm whose class is the design's: the one the report judged
    (``designation``: from the silhouettes where the scan has its photographs), or the cloud's ``hough`` or ``lsq``."""
    hits = [same_size(_class_of(b["measured"], method), b["designation"]) for r in rows for b in r["report"]["bars"]
            if b["measured"] and b["status"] != "not_inspected" and _in_range(b["designation"], low_mm, high_mm)]
    return (100 * float(np.mean(hits)) if hits else None), len(hits)


def _class_of(measured: dict, method: str) -> str:
    # a report made before the silhouettes judged every size by the Hough class: that was its designation
    return measured.get("designation", measured["hough"]) if method == "designation" else measured[method]


def design_bars(rows, low_mm, high_mm) -> int:
    """Bars of the designs sized low..high mm, measured or not."""
    return sum(_in_range(b["designation"], low_mm, high_mm) for r in rows for b in r["report"]["bars"])


def spacing_errors(rows) -> dict:
    designed = sum(len(r["report"]["spacings"]) for r in rows)
    items = [s for r in rows for s in r["report"]["spacings"] if s["measured_mm"] is not None]
    if not items:
        return {"n": 0, "designed": designed}
    error = np.array([s["error_mm"] for s in items])
    relative = np.abs(error) / np.array([s["design_mm"] for s in items]) * 100
    return {"n": len(items), "me": float(error.mean()), "mae": float(np.abs(error).mean()),
            "mre": float(relative.mean()), "designed": designed}


def _inspected(rows: list[dict], layout: str, mode: str) -> list[dict]:
    return [r for r in rows if r["layout"] == layout and r["mode"] == mode and "failed" not in r]


def _target_rows(layout: str, mode: str, group: list[dict]) -> list[str]:
    """The targets on one layout and mode's own samples; a target whose bars the design has but the
    inspection measured none of is not met."""
    sp = spacing_errors(group)
    out = []
    if sp["designed"]:
        mae = sp.get("mae")
        out.append(f"| {layout}, {mode}: spacing MAE <= {SPACING_MAE_TARGET_MM:g} mm | "
                   + (f"{mae:.2f} mm" if mae is not None else "none measured")
                   + f" over {sp['n']} of {sp['designed']} design spacings | "
                   f"{'yes' if mae is not None and mae <= SPACING_MAE_TARGET_MM else 'no'} |")
    for (low, high), name, goal in ((LARGE_MM, "D25-D32", LARGE_TARGET_PCT), (SMALL_MM, "D10-D13", SMALL_TARGET_PCT)):
        designed = design_bars(group, low, high)
        if not designed:
            continue  # the layout has no bars of these sizes
        value, n = diameter_accuracy(group, low, high)
        met = value is not None and value >= goal
        out.append(f"| {layout}, {mode}: diameter accuracy {name} >= {goal:g} % | "
                   + (f"{value:.2f} %" if value is not None else "none measured")
                   + f" over {n} of {designed} design bars | {'yes' if met else 'no'} |")
    return out


def _targets(rows: list[dict]) -> list[str]:
    """The project's targets, judged on every layout and mode's own samples."""
    out = ["", "| target (per layout and mode) | measured | met |", "|---|---|---|"]
    for layout, mode in CONFIGS:
        group = _inspected(rows, layout, mode)
        if group:
            out += _target_rows(layout, mode, group)
    return out


def _mean_score(rows: list[dict], key: str) -> float:
    """Mean of one segmentation score over the samples; a sample without it counts 0."""
    return float(np.mean([r["segmentation"][key] if r["segmentation"][key] is not None else 0.0 for r in rows]))


def _mean_quality(rows: list[dict], key: str) -> float | None:
    values = [r["quality"].get(key) for r in rows if r["quality"].get(key) is not None]
    return float(np.mean(values)) if values else None


def _coverage_sentence(group: list[dict]) -> str:
    """How much of the bars the photogrammetric clouds keep against the whole visible surface."""
    bars, everything = _mean_quality(group, "completeness_bars"), _mean_quality(group, "completeness")
    if bars is None or everything is None:
        return ""
    relation = "less" if bars < everything else "more" if bars > everything else "as much"
    return (f" Its clouds cover {bars:.1%} of the visible bar surface and {everything:.1%} of all the visible "
            f"surface: the dense stereo keeps {relation} of the bars than of the whole scene.")


def _photogrammetry_finding(rows: list[dict]) -> list[str]:
    """What the photogrammetric row says beside the simulated-depth slab, in the rows' own numbers."""
    group = _inspected(rows, "slab", "sfm-mvs")
    if not group:
        return []
    depth = _inspected(rows, "slab", "depth")
    sp = spacing_errors(group)
    points = int(np.mean([r["points"] for r in group]))
    against = f" against {_mean_score(depth, 'ap50'):.1f} on the `depth` slab" if depth else ""
    unmeasured = sp["designed"] - sp["n"]
    coverage = (f"{unmeasured} of its {sp['designed']} design spacings are not measured: the targets above are "
                "judged on what was." if unmeasured else "Every design spacing is measured.")
    return ["", f"The `sfm-mvs` slab ({points:,} points) has {sp['n']} of {sp['designed']} spacings measured and "
                f"AP50 {_mean_score(group, 'ap50'):.1f}{against}.{_coverage_sentence(group)} {coverage}"
                f"{_silhouette_sentence(group)}"]


def _silhouette_sentence(group: list[dict]) -> str:
    """What sizing by the photographs' outlines changed, against the cloud's Hough classes on the same bars."""
    sources = [r["report"].get("diameters_from", {}) for r in group]
    by_outline = sum(s.get("silhouettes", 0) for s in sources)
    if not by_outline:
        return ""
    sized = by_outline + sum(s.get("cloud", 0) for s in sources)
    judged, n = diameter_accuracy(group, *SMALL_MM)
    cloud, _ = diameter_accuracy(group, *SMALL_MM, "hough")
    seconds = np.mean([r["report"]["seconds"].get("silhouettes", 0.0) for r in group])
    comparison = (f" D10-D13 accuracy is {judged:.1f} % of {n} bars; by the cloud's Hough classes alone the same bars "
                  f"give {cloud:.1f} %." if judged is not None and cloud is not None else "")
    return (f" Its photographs sized {by_outline} of the {sized} bars measured by their outlines "
            f"({seconds:.1f} s a sample), the cloud the rest.{comparison}")


def _failures(rows: list[dict]) -> list[str]:
    failed = [r for r in rows if "failed" in r]
    return ["", *[f"- {r['layout']}, {r['mode']}, seed {r['seed']}: no cloud ({r['failed']})." for r in failed]] \
        if failed else []


def _table_row(layout: str, mode: str, group: list[dict], samples: int) -> str:
    sp = spacing_errors(group)
    large, n_large = diameter_accuracy(group, *LARGE_MM)
    small, n_small = diameter_accuracy(group, *SMALL_MM)
    mean = lambda key: _mean_score(group, key)
    secs = lambda key: float(np.mean([r["report"]["seconds"][key] for r in group]))
    spacing_cell = f"{sp['me']:.2f} / {sp['mae']:.2f} mm / {sp['mre']:.2f} %" if sp["n"] else "-"
    usable = sum(r["usable"]["ok"] for r in group)
    return (f"| {layout} | {mode} | {len(group)} of {samples} | {usable} of {samples} | "
            f"{int(np.mean([r['points'] for r in group])):,} | {spacing_cell} | {sp['n']} of {sp['designed']} | "
            + (f"{large:.1f} % ({n_large})" if large is not None else "-") + " | "
            + (f"{small:.1f} % ({n_small})" if small is not None else "-") + " | "
            f"{mean('ap50'):.1f} | {mean('ap_coco'):.1f} | {mean('precision50'):.1f} / {mean('recall50'):.1f} | "
            f"{np.mean([r['sample_s'] for r in group]):.0f} / {secs('segmentation'):.1f} / {secs('diameters'):.1f} | "
            f"{_worst_seeds(group)} |")


def _worst_seeds(group: list[dict]) -> str:
    """The seed lowest in AP50, the one highest in spacing MAE and the one with the smallest share of its
    spacings measured, each with its value."""
    if len(group) < 2:
        return "-"
    ap = min(group, key=lambda r: r["segmentation"]["ap50"] or 0.0)
    parts = [f"AP50 {ap['segmentation']['ap50'] or 0.0:.1f} (seed {ap['seed']})"]
    spacing = {r["seed"]: spacing_errors([r]) for r in group}
    measured = [seed for seed in spacing if spacing[seed]["n"]]
    if measured:
        mae = max(measured, key=lambda seed: spacing[seed]["mae"])
        parts.append(f"MAE {spacing[mae]['mae']:.2f} mm (seed {mae})")
    if any(sp["designed"] for sp in spacing.values()):
        few = min((seed for seed in spacing if spacing[seed]["designed"]),
                  key=lambda seed: spacing[seed]["n"] / spacing[seed]["designed"])
        parts.append(f"{spacing[few]['n']} of {spacing[few]['designed']} spacings (seed {few})")
    return "; ".join(parts)


def _seeds_text(rows: list[dict]) -> str:
    seeds = sorted({r["seed"] for r in rows})
    consecutive = len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1))
    return f"{seeds[0]}-{seeds[-1]}" if consecutive else ", ".join(map(str, seeds))


def inspect_report(rows: list[dict]) -> str:
    lines = ["", "## Inspection: baseline segmenter, diameters and spacings against the truth", "",
             f"`sample --layout L --seed S --mode M` (column: `--param height_m=1.2`; depth: `--no-images`), seeds "
             f"{_seeds_text(rows)} (no setting of the inspection was chosen on them; the segmenter's own-axis and "
             "found-lines rules were made after reading how it failed on seed 23's sfm-mvs cloud), "
             "then `inspect` with the sample's own spec as the design (no defects: every spacing and diameter has "
             "a known true value). Diameter accuracy is at the bar level over the bars found: the size the report "
             "judged, from the bar's outlines in the photographs where the sample keeps them (sfm-mvs: its sparse "
             "model and renders, as `inspect --silhouettes auto` reads them) and they resolve it, else the majority "
             "of the Hough classes of the bar's lines; spacing errors over every measured design spacing. Segmentation: "
             "AP of the baseline segmenter against the sample's labels, all bars as one class. Usable: the "
             "sample's usable-output judgement (truth/usability.py). Figures are over all seeds of a row (AP: the mean); "
             "the last column names each row's worst seed.", "",
             "| layout | mode | samples inspected | usable | points | spacing ME / MAE / MRE | spacings measured "
             "| diameter acc. D25-D32 | D10-D13 | AP50 | AP (0.50:0.95) | precision / recall @0.5 "
             "| s: sample / segment / diameters | worst seed |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for layout, mode in CONFIGS:
        group = _inspected(rows, layout, mode)
        if group:
            samples = sum(r["layout"] == layout and r["mode"] == mode for r in rows)
            lines.append(_table_row(layout, mode, group, samples))
    lines += _failures(rows)
    lines += _targets(rows)
    lines += _photogrammetry_finding(rows)
    lines += ["", "Beside the papers: inspection paper (real column, SfM): spacing ME 0.06 mm, MAE 1.61 mm, MRE 0.98 %; "
              "diameter accuracy D25-D32 95.5 %, D10-D13 77.8 % (rebar level); segmentation precision > 90 %, recall "
              "> 97 %. Synthetic-data paper: OneFormer3D 99.4 mAP on synthetic, 92.1 on real scans. Targets of this "
              f"project: spacing MAE <= {SPACING_MAE_TARGET_MM:g} mm, diameter accuracy >= {LARGE_TARGET_PCT:g} % "
              f"(large) and >= {SMALL_TARGET_PCT:g} % (small).", ""]
    return "\n".join(lines)
