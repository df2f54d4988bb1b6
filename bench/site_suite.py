"""``bench --suite site``: inspection at site size, without false alarms, over seeds and slab sizes.

Each seed's slab (pipeline/site_scenes.py: 150 mm D13 grid with realistic as-built deviations, a
cheap cloud from above, drifted 45 mm and 0.8 degrees off the design) is inspected twice: clean,
where every issue is a false alarm, and with a shifted, a resized and a missing bar, where each of
the issues they cause must be flagged and nothing else.  Time and peak memory of each inspection.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from ..common.memory import peak_rss_mb
from ..inspection.design_check import inspect
from ..model import defects
from ..pipeline import site_scenes


@dataclass(frozen=True)
class Size:
    sides_m: tuple
    seeds: tuple


SIZES = {"full": Size((3.0, 6.0), tuple(range(8))), "quick": Size((3.0,), (0, 1, 2)), "tiny": Size((0.9,), (0,))}


def _defects(design: dict) -> tuple[list[dict], set[str]]:
    """An inner bar of each direction shifted 40 mm and resized, one missing; the issue keys they cause."""
    mains = sorted(b["id"] for b in design["bars"] if b["role"] == "main")
    shifted, resized, missing = mains[len(mains) // 2], mains[1], mains[-2]
    requests = [{"type": "shift", "bar": shifted, "by_m": 0.04}, {"type": "diameter", "bar": resized},
                {"type": "missing", "bar": missing}]
    keys = {f"diameter:{resized}", f"missing:{missing}", f"spacing:{shifted - 1}-{shifted}",
            f"spacing:{shifted}-{shifted + 1}"}
    return requests, keys


def run_site_suite(size_name: str = "full") -> dict:
    size = SIZES[size_name]
    rows = []
    jobs = [(side, seed) for side in size.sides_m for seed in size.seeds]
    for side, seed in tqdm(jobs, desc="bench site", unit="slab", disable=None):
        design, built = site_scenes.site_slab(side, seed)
        requests, expected = _defects(design)
        for case, spec, wanted in (("clean", built, set()), ("defects", defects.apply(built, requests), expected)):
            started = time.perf_counter()
            report = inspect(design, site_scenes.drifted(site_scenes.cloud_from_above(spec, seed))).report
            found = {issue["key"] for issue in report["issues"]}
            rows.append({"side_m": side, "seed": seed, "case": case, "bars": len(design["bars"]),
                         "false": sorted(found - wanted), "missed": sorted(wanted - found),
                         "spacings_measured": sum(s["measured_mm"] is not None for s in report["spacings"]),
                         "spacings": len(report["spacings"]), "registered": report["registration"]["registered"],
                         "warnings": report["warnings"], "seconds": time.perf_counter() - started,
                         "peak_mb": peak_rss_mb()})
    return {"size": size_name, "rows": rows}


def site_report(result: dict) -> str:
    rows = result["rows"]
    lines = ["", f"## Inspection at site size: false alarms and missed defects (site, size {result['size']})", "",
             "| slab | case | seeds | bars | false issues (worst seed) | missed defects | spacings measured "
             "| warnings | seconds (mean / worst) | peak memory |", "|---|---|---|---|---|---|---|---|---|---|"]
    for side in sorted({r["side_m"] for r in rows}):
        for case in ("clean", "defects"):
            group = [r for r in rows if r["side_m"] == side and r["case"] == case]
            if not group:
                continue
            false = [len(r["false"]) for r in group]
            lines.append(f"| {side:g} m | {case} | {len(group)} | {group[0]['bars']} | {sum(false)} ({max(false)}) | "
                         f"{sum(len(r['missed']) for r in group)} | "
                         f"{sum(r['spacings_measured'] for r in group)} of {sum(r['spacings'] for r in group)} | "
                         f"{sum(len(r['warnings']) for r in group)} | "
                         f"{np.mean([r['seconds'] for r in group]):.0f} / {max(r['seconds'] for r in group):.0f} | "
                         f"{max(r['peak_mb'] for r in group):,.0f} MiB |")
    wrong = [r for r in rows if r["false"] or r["missed"]]
    lines += [""] + ([f"- {r['side_m']:g} m, seed {r['seed']}, {r['case']}: false {', '.join(r['false']) or '-'}; "
                      f"missed {', '.join(r['missed']) or '-'}." for r in wrong]
                     or [f"Every slab gave exactly its injected defects: no false issue in {len(rows)} inspections."])
    return "\n".join(lines) + "\n"
