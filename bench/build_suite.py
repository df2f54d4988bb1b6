"""``bench --suite build``: build time, peak memory and vertices per level of detail.

Each configuration runs in its own process (bench/build.py), so memory peaks stay separate.
Targets (issue 2, 2 cores): the 14x14 slab with full ribs builds in under 5 s; at the detail a
phone camera 0.7 m away at 1024 px resolves, it needs at most 20 % of the full-rib vertices.
"""

from __future__ import annotations

import json
import sys

from tqdm import tqdm

from ..capture.cameras import PHONE_EQUIVALENT_FOCAL_MM, phone_intrinsics
from ..model.lod import FIXED, FULL_RIB_PIXELS, RIB_MIN_PIXELS, gsd_m
from ..pipeline.runner import run_process

PHONE_DISTANCE_M = 0.7
PHONE_RESOLUTION = (1024, 768)
PHONE_GSD_MM = gsd_m(PHONE_DISTANCE_M, phone_intrinsics(*PHONE_RESOLUTION).fx) * 1000
CLOSE_UP_GSD_MM = 0.2
SCENES = {
    "slab 14x14": ("slab", {"bars_x": 14, "bars_y": 14, "spacing_x_m": 0.15, "spacing_y_m": 0.15, "chairs": False}),
    "column, 12 bars": ("column", {"bars_per_side": 4, "lap_splices": False}),
}
LEVELS = [("plain", None), ("coarse", None), ("full", None), ("auto", PHONE_GSD_MM), ("auto", CLOSE_UP_GSD_MM)]
BUILD_SECONDS_TARGET = 5.0
AUTO_SHARE_TARGET = 0.2


def measure_build(config: dict) -> dict:
    """Build time and vertices of one layout and level of detail, in a fresh Blender process (cold and warm)."""
    package = __package__.rsplit(".", 1)[0]
    done = run_process([sys.executable, "-m", f"{package}.bench.build", json.dumps(config)])
    if done.returncode:
        raise RuntimeError(f"bench build {config['layout']} {config['level']} failed: {done.error}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def run_build_suite(repeats: int) -> list[dict]:
    jobs = [(name, layout, params, level, gsd) for name, (layout, params) in SCENES.items() for level, gsd in LEVELS]
    rows = []
    for name, layout, params, level, gsd_mm in tqdm(jobs, desc="bench", unit="config", disable=None):
        result = measure_build({"layout": layout, "params": params, "level": level, "gsd_mm": gsd_mm,
                                "repeats": repeats})
        rows.append({"scene": name, "level": level, "gsd_mm": gsd_mm} | result)
    return rows


def _row(rows: list[dict], scene: str, level: str, gsd_mm: float | None = None) -> dict | None:
    return next((r for r in rows if r["scene"] == scene and r["level"] == level
                 and (gsd_mm is None or abs(r["gsd_mm"] - gsd_mm) < 1e-9)), None)


def _yes(ok: bool) -> str:
    return "yes" if ok else "no"


def _targets(rows: list[dict]) -> list[str]:
    lines = ["", "## Targets (2 cores)", "", "| target | measured | met |", "|---|---|---|"]
    for scene in dict.fromkeys(r["scene"] for r in rows):
        full, auto = _row(rows, scene, "full"), _row(rows, scene, "auto", PHONE_GSD_MM)
        if full and scene.startswith("slab"):
            lines.append(f"| {scene}, full ribs, builds in < {BUILD_SECONDS_TARGET:g} s | {full['cold_s']:.2f} s cold, "
                         f"{full['warm_s']:.2f} s warm | {_yes(full['cold_s'] < BUILD_SECONDS_TARGET)} |")
        if full and auto:
            share = auto["vertices"] / full["vertices"]
            lines.append(f"| {scene}, auto at {PHONE_GSD_MM:.2f} mm/px uses <= {AUTO_SHARE_TARGET * 100:g} % of full-rib "
                         f"vertices | {100 * share:.2f} % | {_yes(share <= AUTO_SHARE_TARGET)} |")
    return lines


def _levels_finding(rows: list[dict]) -> list[str]:
    """What each level models (model/lod.py's constants) and what it cost here (the rows)."""
    plain, coarse, full = FIXED["plain"], FIXED["coarse"], FIXED["full"]
    scene = rows[0]["scene"]
    per_bar = {level: (_row(rows, scene, level) or {}).get("vertices_per_bar") for level in ("plain", "coarse", "full")}
    times = (lambda level: f", {per_bar[level] / per_bar['plain']:.0f} times the vertices of `plain` on the {scene}"
             if per_bar[level] and per_bar["plain"] else "")
    lines = ["", "## What each level costs and buys", "",
             f"- `plain`: nominal cylinders of {plain.profile_segments}-segment profiles and bends within "
             f"{plain.bend_sagitta_m * 1000:g} mm of the true arc, no ribs"
             + (f"; {per_bar['plain']:,.0f} vertices a bar on the {scene}" if per_bar["plain"] else "") + ". "
             "Ground truth is computed on the nominal surface at every level; modelled ribs stand out of it by "
             "at most `rib_tolerance`.",
             f"- `coarse`: ribs as {coarse.rib_ring_segments}x{coarse.rib_tube_segments}-segment rings"
             f"{times('coarse')}.",
             f"- `full`: ribs as {full.rib_ring_segments}x{full.rib_tube_segments}-segment rings, "
             f"{full.profile_segments}-segment profiles, bends within {full.bend_sagitta_m * 1000:g} mm"
             f"{times('full')}.",
             f"- `auto`: ribs only where their height spans >= {RIB_MIN_PIXELS:g} px at the target GSD, the `full` "
             f"rings from {FULL_RIB_PIXELS:g} px; profile and bend chords within half a pixel."]
    for r in rows:
        if r["level"] == "auto":
            lines.append(f"  On the {r['scene']} at {r['gsd_mm']:.2f} mm/px it chose {'/'.join(r['levels'])} "
                         f"({r['ribbed_bars']} of {r['bars']} bars with ribs, {r['vertices']:,} vertices).")
    return lines + [""]


def build_report(rows: list[dict]) -> str:
    lines = [
        "",
        "## Scene build: time, memory and vertices per level of detail",
        "",
        "Build = spec to evaluated geometry-node meshes (objects, materials, world, depsgraph update).",
        "Cold is the first build in a fresh process (node groups created); warm is the median of the rebuilds.",
        f"`auto` at {PHONE_GSD_MM:.2f} mm/px is a {PHONE_EQUIVALENT_FOCAL_MM:g} mm-equivalent phone camera "
        f"{PHONE_DISTANCE_M:g} m away at {PHONE_RESOLUTION[0]} x {PHONE_RESOLUTION[1]}; "
        f"`auto` at {CLOSE_UP_GSD_MM:.2f} mm/px is a close-up.",
        "",
        "| scene | level | GSD mm/px | detail chosen | bars | vertices | vertices/bar | cold s | warm s | peak MB |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        gsd = f"{r['gsd_mm']:.2f}" if r["gsd_mm"] is not None else "-"
        lines.append(f"| {r['scene']} | {r['level']} | {gsd} | {'/'.join(r['levels'])} | {r['bars']} | "
                     f"{r['vertices']:,} | {r['vertices_per_bar']:,.0f} | {r['cold_s']:.2f} | {r['warm_s']:.2f} | "
                     f"{r['peak_mb']:.0f} |")
    return "\n".join(lines + _targets(rows) + _levels_finding(rows))
