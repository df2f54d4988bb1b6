"""The ``bench`` command: build time, peak memory and vertices per level of detail -> BENCHMARKS.md.

Each configuration runs in its own process (memory peaks stay separate).
Targets (issue 2, 2 cores): the 14x14 slab with full ribs builds in under
5 s; at the detail a 0.7 m camera at 1024 px resolves, it needs at most
20 % of the full-rib vertices.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

from tqdm import tqdm

from .lod import gsd_m

PHONE_FOCAL_PX_AT_1024 = 1024 * 26.0 / 36.0  # 26 mm-equivalent lens: f = width * 26 / 36
SCENES = {
    "slab 14x14": ("slab", {"bars_x": 14, "bars_y": 14, "spacing_x_m": 0.15, "spacing_y_m": 0.15, "chairs": False}),
    "column, 12 bars": ("column", {"bars_per_side": 4, "lap_splices": False}),
}
LEVELS = [("plain", None), ("coarse", None), ("full", None), ("auto", "phone"), ("auto", 0.2)]


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    memory = ""
    try:
        kib = int(next(l for l in Path("/proc/meminfo").read_text().splitlines() if l.startswith("MemTotal")).split()[1])
        memory = f", {kib / 2**20:.0f} GiB RAM"
    except (OSError, StopIteration, ValueError):
        pass
    return f"{cpu}, {os.cpu_count()} cores{memory}, {platform.system()} {platform.release()}, Python {platform.python_version()}"


def _measure(config: dict) -> dict:
    package = __package__.rsplit(".", 1)[0]
    done = subprocess.run([sys.executable, "-m", f"{package}.scene.bench_build", json.dumps(config)],
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def run(out: Path, repeats: int = 3, command: str = "python -m rebar_synth bench") -> list[dict]:
    phone_gsd_mm = gsd_m(0.7, PHONE_FOCAL_PX_AT_1024) * 1000
    rows = []
    jobs = [(name, layout, params, level, gsd) for name, (layout, params) in SCENES.items() for level, gsd in LEVELS]
    for name, layout, params, level, gsd in tqdm(jobs, desc="bench", unit="config", disable=None):
        gsd_mm = phone_gsd_mm if gsd == "phone" else gsd
        result = _measure({"layout": layout, "params": params, "level": level, "gsd_mm": gsd_mm, "repeats": repeats})
        rows.append({"scene": name, "level": level, "gsd_mm": gsd_mm} | result)
    out.write_text(report(rows, command, phone_gsd_mm), encoding="utf-8")
    return rows


def report(rows: list[dict], command: str, phone_gsd_mm: float) -> str:
    date = datetime.date.today().isoformat()
    lines = [
        "# Benchmarks",
        "",
        f"- Date: {date}",
        f"- Machine: {machine()}",
        f"- Blender: bpy {rows[0]['blender']} (Cycles not involved: geometry only)",
        f"- Command: `{command}`",
        "",
        "## Scene build: time, memory and vertices per level of detail",
        "",
        "Build = spec to evaluated geometry-node meshes (objects, materials, world, depsgraph update).",
        "Cold is the first build in a fresh process (node groups created); warm is the median of the rebuilds.",
        f"`auto` at {phone_gsd_mm:.2f} mm/px is a 26 mm-equivalent phone camera 0.7 m away at 1024 px;",
        "`auto` at 0.20 mm/px is a close-up that resolves the ribs.",
        "",
        "| scene | level | GSD mm/px | detail chosen | bars | vertices | vertices/bar | cold s | warm s | peak MB |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        gsd = f"{r['gsd_mm']:.2f}" if r["gsd_mm"] is not None else "-"
        lines.append(f"| {r['scene']} | {r['level']} | {gsd} | {'/'.join(r['levels'])} | {r['bars']} | "
                     f"{r['vertices']:,} | {r['vertices_per_bar']:,.0f} | {r['cold_s']:.2f} | {r['warm_s']:.2f} | "
                     f"{r['peak_mb']:.0f} |")
    lines += ["", "## Targets (2 cores)", "", "| target | measured | met |", "|---|---|---|"]
    for scene in SCENES:
        full = next(r for r in rows if r["scene"] == scene and r["level"] == "full")
        auto = next(r for r in rows if r["scene"] == scene and r["level"] == "auto"
                    and abs(r["gsd_mm"] - phone_gsd_mm) < 1e-9)
        share = auto["vertices"] / full["vertices"]
        if scene.startswith("slab"):
            lines.append(f"| {scene}, full ribs, builds in < 5 s | {full['cold_s']:.2f} s cold, "
                         f"{full['warm_s']:.2f} s warm | {'yes' if full['cold_s'] < 5 else 'no'} |")
        lines.append(f"| {scene}, auto at {phone_gsd_mm:.2f} mm/px uses <= 20 % of full-rib vertices | "
                     f"{100 * share:.2f} % | {'yes' if share <= 0.2 else 'no'} |")
    lines += [
        "",
        "## What each level costs and buys",
        "",
        "- `plain`: nominal cylinders and true-arc bends, no ribs. Ground truth is computed on this nominal",
        "  surface, so it is exact for labels at any level; ribs stand out of it by at most `rib_tolerance`.",
        "- `coarse`: ribs as 12x3-segment rings (the rib height shows in silhouettes and shading).",
        "- `full`: ribs as 24x6-segment rings, 32-segment profiles: for close-ups where a rib spans 6+ px.",
        "- `auto`: ribs only when their height spans >= 2 px at the target GSD (never under 1 px, never",
        "  dropped at 3 px or more); profile and bend chords within half a pixel.",
        "",
    ]
    return "\n".join(lines)
