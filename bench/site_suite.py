"""``bench --suite site``: inspection at site size, without false alarms, over seeds, slab sizes and
column heights.

Each seed's scene (pipeline/site_scenes.py: a slab's 150 mm D13 grid or a column's D25 cage with D13
ties, with realistic as-built deviations, a cheap cloud as a capture sees it, drifted 45 mm and 0.8
degrees off the design) is inspected twice: clean, and with a moved, a resized and a missing bar.
Each report is judged against the case's truth (expected_issues): the defects, and any spacing the
as-built itself holds out of tolerance, must be flagged, and nothing else.  Time and peak memory of
each inspection; the scenes run one per core at once.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context

import numpy as np
from tqdm import tqdm

from ..common.memory import peak_rss_mb
from ..inspection import spacing
from ..inspection.design_check import design_pieces, designed_spacings, inspect
from ..model import defects
from ..model.spec import bar_models
from ..pipeline import site_scenes


@dataclass(frozen=True)
class Size:
    scenes: tuple  # (layout, size in m: a slab's side or a column's height, seeds)


# Eight seeds per layout; the 6 m slab, at about five times the 3 m slab's time, on two for its time
# and memory.  Not the seeds the inspection's rules were found on (3 m slab and column 0-7, 6 m
# slab 0-1): what a new user's scenes give.
SIZES = {"full": Size((("slab", 3.0, tuple(range(8, 16))), ("slab", 6.0, (2, 3)),
                       ("column", 3.0, tuple(range(8, 16))))),
         "quick": Size((("slab", 3.0, (0, 1, 2)), ("column", 3.0, (0, 1, 2)))),
         "tiny": Size((("slab", 0.9, (0,)),))}
TIE_MOVE_M = 0.07
SCENES = {"slab": (site_scenes.site_slab, site_scenes.cloud_from_above),
          "column": (site_scenes.site_column, site_scenes.cloud_from_around)}


def _defects(design: dict) -> list[dict]:
    """Three defects on inner bars: one moved (a slab's bar 40 mm sideways, a column's tie 70 mm along
    it: its spacings' tolerance is wider, and ties sit up to 10 mm off as built), one resized, one
    missing."""
    mains = sorted(b["id"] for b in design["bars"] if b["role"] == "main")
    if design["layout"]["rule"] == "column":
        ties = sorted((b for b in design["bars"] if b["role"] == "tie"), key=lambda b: np.mean(b["centerline_m"], 0)[2])
        moved = {"type": "tie", "bar": ties[len(ties) // 2]["id"], "by_m": TIE_MOVE_M}
    else:
        moved = {"type": "shift", "bar": mains[len(mains) // 2], "by_m": 0.04}
    return [moved, {"type": "diameter", "bar": mains[1]}, {"type": "missing", "bar": mains[-2]}]


def expected_issues(requests: list[dict], case_spec: dict, report: dict,
                    truth: list[tuple[dict, float]] | None = None) -> tuple[set[str], set[str]]:
    """(the issues the scene truly has, those it may be given), from its truth: the resized and the
    missing bar, and every designed spacing whose as-built value (the case's own bars, defects and
    deviations included) is out of its tolerance.  A spacing within JUDGEMENT_MM of its limit is
    open either way: a measurement a millimetre off cannot be held to it.  ``truth``: as_built_spacings
    of the case, where the caller has them."""
    required = {f"diameter:{requests[1]['bar']}", f"missing:{requests[2]['bar']}"} if requests else set()
    allowed = set(required)
    for item, true_mm in truth if truth is not None else as_built_spacings(case_spec, report):
        error_mm = abs(true_mm - item["design_mm"])
        a, b = item["bars"]
        if error_mm > item["tolerance_mm"] + JUDGEMENT_MM:
            required.add(f"spacing:{a}-{b}")
        if error_mm > item["tolerance_mm"] - JUDGEMENT_MM:
            allowed.add(f"spacing:{a}-{b}")
    return required, allowed


def as_built_spacings(case_spec: dict, report: dict) -> list[tuple[dict, float]]:
    """(the report's spacing record, its true as-built value in mm) for each designed pair still built."""
    models = bar_models(case_spec)
    truth = designed_spacings(models)
    built = {m.id: m for m in models}
    out = []
    for item in report["spacings"]:
        a, b = item["bars"]
        if a not in built or b not in built:
            continue
        # A pair the as-built's own neighbour graph does not hold (a tie moved past its neighbour's
        # neighbour) is measured between the two bars directly.
        true_m = truth[(a, b)][1] if (a, b) in truth else spacing.mean_spacing(*(design_pieces([built[k]]) for k in (a, b)))
        if true_m is not None:
            out.append((item, true_m * 1000))
    return out


JUDGEMENT_MM = 2.0


def run_site_suite(size_name: str = "full", workers: int | None = None) -> dict:
    """Every (layout, size, seed), clean and with defects; ``workers`` inspections at once (one per core)."""
    jobs = [(layout, size_m, seed) for layout, size_m, seeds in SIZES[size_name].scenes for seed in seeds]
    workers = workers or min(len(jobs), os.cpu_count() or 1)
    rows = []
    # A fresh process per scene, so each row's peak memory is its own.
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn"), max_tasks_per_child=1) as pool:
        futures = [pool.submit(_one_scene, *job) for job in jobs]
        for future in tqdm(as_completed(futures), total=len(futures), desc="bench site", unit="scene", disable=None):
            rows += future.result()
    order = {job: k for k, job in enumerate(jobs)}
    rows.sort(key=lambda r: (order[(r["layout"], r["size_m"], r["seed"])], r["case"]))
    return {"size": size_name, "workers": workers, "rows": rows}


def _one_scene(layout: str, size_m: float, seed: int) -> list[dict]:
    make, capture = SCENES[layout]
    design, built = make(size_m, seed)
    requests = _defects(design)
    rows = []
    for case, spec in (("clean", built), ("defects", defects.apply(built, requests))):
        started = time.perf_counter()
        report = inspect(design, site_scenes.drifted(capture(spec, seed))).report
        seconds = time.perf_counter() - started
        truth = as_built_spacings(spec, report)
        required, allowed = expected_issues(requests if case == "defects" else [], spec, report, truth)
        found = {issue["key"] for issue in report["issues"]}
        against_truth = {f"spacing:{item['bars'][0]}-{item['bars'][1]}": round(item["measured_mm"] - true_mm, 2)
                         for item, true_mm in truth if item["measured_mm"] is not None}
        rows.append({"layout": layout, "size_m": size_m, "seed": seed, "case": case, "bars": len(design["bars"]),
                     "spacing_error_mm": against_truth,
                     "false": sorted(found - allowed), "missed": sorted(required - found),
                     "as_built_out_of_tolerance": sorted(k for k in required if k.startswith("spacing")),
                     "spacings_measured": sum(s["measured_mm"] is not None for s in report["spacings"]),
                     "spacings": len(report["spacings"]), "registered": report["registration"]["registered"],
                     "warnings": report["warnings"], "seconds": seconds, "peak_mb": peak_rss_mb()})
    return rows


def site_report(result: dict) -> str:
    rows = result["rows"]
    lines = ["", f"## Inspection at site size: false alarms and missed defects (site, size {result['size']})", "",
             (f"Scenes inspected {result['workers']} at once, one per core: the seconds are each inspection's own "
              "wall time with the others running." if result["workers"] > 1 else "Scenes inspected one at a time."), "",
             "A false issue is one the scene's truth does not hold; a missed one, a true issue not reported: the "
             "injected defects, and any spacing the as-built itself holds out of tolerance (the deviations of "
             f"neighbouring bars add up), each by over {JUDGEMENT_MM:g} mm (nearer the limit, either verdict stands).",
             "",
             "Spacing error: the measured spacing less the as-built's own, over every measured spacing.",
             "",
             "| scene | case | seeds | bars | true issues | false issues (worst seed) | missed issues | spacings measured "
             "| spacing error median / p95 / max mm | warnings | seconds (mean / worst) | peak memory |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for layout, size_m in dict.fromkeys((r["layout"], r["size_m"]) for r in rows):
        for case in ("clean", "defects"):
            group = [r for r in rows if (r["layout"], r["size_m"], r["case"]) == (layout, size_m, case)]
            if not group:
                continue
            false = [len(r["false"]) for r in group]
            true = sum(len(r["as_built_out_of_tolerance"]) + 2 * (case == "defects") for r in group)
            errors = np.abs([e for r in group for e in r["spacing_error_mm"].values()])
            lines.append(f"| {_scene_name(layout, size_m)} | {case} | {len(group)} | {group[0]['bars']} | {true} | "
                         f"{sum(false)} ({max(false)}) | {sum(len(r['missed']) for r in group)} | "
                         f"{sum(r['spacings_measured'] for r in group)} of {sum(r['spacings'] for r in group)} | "
                         + (f"{np.median(errors):.1f} / {np.percentile(errors, 95):.1f} / {errors.max():.1f} | "
                            if len(errors) else "- | ")
                         + f"{sum(len(r['warnings']) for r in group)} | "
                         f"{np.mean([r['seconds'] for r in group]):.0f} / {max(r['seconds'] for r in group):.0f} | "
                         f"{max(r['peak_mb'] for r in group):,.0f} MiB |")
    wrong = [r for r in rows if r["false"] or r["missed"]]
    lines += [""] + ([f"- {_scene_name(r['layout'], r['size_m'])}, seed {r['seed']}, {r['case']}: false "
                      f"{', '.join(_with_error(k, r) for k in r['false']) or '-'}; missed "
                      f"{', '.join(_with_error(k, r) for k in r['missed']) or '-'}." for r in wrong]
                     or [f"Every scene gave exactly its true issues: none false and none missed in {len(rows)} inspections."])
    return "\n".join(lines) + "\n"


def _with_error(key: str, row: dict) -> str:
    """An issue key, and for a measured spacing how far the measurement lies from the as-built's own."""
    error = row["spacing_error_mm"].get(key)
    return key if error is None else f"{key} ({error:+.1f} mm against the as-built)"


def _scene_name(layout: str, size_m: float) -> str:
    return f"slab {size_m:g} m x {size_m:g} m" if layout == "slab" else f"column {size_m:g} m tall"
