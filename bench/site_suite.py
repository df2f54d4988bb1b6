"""``bench --suite site``: inspection at site size, without false alarms, over seeds, slab sizes and
column heights.

Each seed's scene (pipeline/site_scenes.py: a slab's 150 mm D13 grid or a column's D25 cage with D13
ties, with realistic as-built deviations, a cheap cloud as a capture sees it, drifted 45 mm and 0.8
degrees off the design) is inspected twice: clean, where every issue is a false alarm, and with a
moved, a resized and a missing bar, where each of the issues they cause must be flagged and nothing
else.  Time and peak memory of each inspection; the scenes run one per core at once.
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
from ..inspection.design_check import inspect
from ..model import defects
from ..pipeline import site_scenes


@dataclass(frozen=True)
class Size:
    scenes: tuple  # (layout, size in m: a slab's side or a column's height, seeds)


# Eight seeds per layout; the 6 m slab, at about five times the 3 m slab's time, on two for its time
# and memory.
SIZES = {"full": Size((("slab", 3.0, tuple(range(8))), ("slab", 6.0, (0, 1)), ("column", 3.0, tuple(range(8))))),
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


def _expected(requests: list[dict], report: dict) -> set[str]:
    """The issues the defects cause: the resized and the missing bar, and every designed spacing of the
    moved bar (the design's pairs, which the report lists whether measured or not)."""
    moved, resized, missing = (r["bar"] for r in requests)
    pairs = {f"spacing:{a}-{b}" for a, b in (s["bars"] for s in report["spacings"]) if moved in (a, b) and missing not in (a, b)}
    return {f"diameter:{resized}", f"missing:{missing}"} | pairs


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
        wanted = _expected(requests, report) if case == "defects" else set()
        found = {issue["key"] for issue in report["issues"]}
        rows.append({"layout": layout, "size_m": size_m, "seed": seed, "case": case, "bars": len(design["bars"]),
                     "false": sorted(found - wanted), "missed": sorted(wanted - found),
                     "spacings_measured": sum(s["measured_mm"] is not None for s in report["spacings"]),
                     "spacings": len(report["spacings"]), "registered": report["registration"]["registered"],
                     "warnings": report["warnings"], "seconds": seconds, "peak_mb": peak_rss_mb()})
    return rows


def site_report(result: dict) -> str:
    rows = result["rows"]
    lines = ["", f"## Inspection at site size: false alarms and missed defects (site, size {result['size']})", "",
             (f"Scenes inspected {result['workers']} at once, one per core: the seconds are each inspection's own "
              "wall time with the others running." if result["workers"] > 1 else "Scenes inspected one at a time."), "",
             "| scene | case | seeds | bars | false issues (worst seed) | missed defects | spacings measured "
             "| warnings | seconds (mean / worst) | peak memory |", "|---|---|---|---|---|---|---|---|---|---|"]
    for layout, size_m in dict.fromkeys((r["layout"], r["size_m"]) for r in rows):
        for case in ("clean", "defects"):
            group = [r for r in rows if (r["layout"], r["size_m"], r["case"]) == (layout, size_m, case)]
            if not group:
                continue
            false = [len(r["false"]) for r in group]
            lines.append(f"| {_scene_name(layout, size_m)} | {case} | {len(group)} | {group[0]['bars']} | "
                         f"{sum(false)} ({max(false)}) | {sum(len(r['missed']) for r in group)} | "
                         f"{sum(r['spacings_measured'] for r in group)} of {sum(r['spacings'] for r in group)} | "
                         f"{sum(len(r['warnings']) for r in group)} | "
                         f"{np.mean([r['seconds'] for r in group]):.0f} / {max(r['seconds'] for r in group):.0f} | "
                         f"{max(r['peak_mb'] for r in group):,.0f} MiB |")
    wrong = [r for r in rows if r["false"] or r["missed"]]
    lines += [""] + ([f"- {_scene_name(r['layout'], r['size_m'])}, seed {r['seed']}, {r['case']}: false "
                      f"{', '.join(r['false']) or '-'}; missed {', '.join(r['missed']) or '-'}." for r in wrong]
                     or [f"Every scene gave exactly its injected defects: no false issue in {len(rows)} inspections."])
    return "\n".join(lines) + "\n"


def _scene_name(layout: str, size_m: float) -> str:
    return f"slab {size_m:g} m x {size_m:g} m" if layout == "slab" else f"column {size_m:g} m tall"
