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

from ..capture.cameras import phone_intrinsics
from ..model.lod import gsd_m

PHONE_FOCAL_PX_AT_1024 = phone_intrinsics(1024, 768).fx  # 26 mm-equivalent lens, 1024 x 768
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


def measure_build(config: dict) -> dict:
    """Build time and vertices of one layout and level of detail, in a fresh Blender process (cold and warm)."""
    package = __package__.rsplit(".", 1)[0]
    done = subprocess.run([sys.executable, "-m", f"{package}.bench.build", json.dumps(config)],
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


SAMPLE_BASE = ["--layout", "slab", "--param", "bars_x=10", "--param", "bars_y=10", "--seed", "0",
               "--resolution", "640x480"]
SAMPLE_VIEWS = 48
BEAUTY_VIEWS = 6  # Cycles per view is measured on this many views and scaled to 48


def _sample(args: list[str]) -> dict:
    import tempfile

    package = __package__.rsplit(".", 1)[0]
    with tempfile.TemporaryDirectory() as tmp:
        done = subprocess.run([sys.executable, "-m", package, "sample", *args, "--out", f"{tmp}/s"],
                              capture_output=True, text=True)
        if done.returncode:
            raise RuntimeError(f"bench sample failed: {done.stderr.strip().splitlines()[-1:]}")
        return json.loads(Path(f"{tmp}/s/metrics.json").read_text())


def run_sample_suite() -> list[dict]:
    """Per stage and per sample: mesh, depth (data pass only) at 48 views; Cycles beauty per preset."""
    rows = []
    configs = [("mesh", "-", ["--mode", "mesh", "--views", str(SAMPLE_VIEWS)]),
               ("depth", "- (no beauty images)", ["--mode", "depth", "--no-images", "--views", str(SAMPLE_VIEWS)])]
    configs += [("depth", preset, ["--mode", "depth", "--images", "--preset", preset, "--views", str(BEAUTY_VIEWS)])
                for preset in ("draft", "standard", "final")]
    for mode, preset, args in tqdm(configs, desc="bench samples", unit="config", disable=None):
        metrics = _sample(SAMPLE_BASE + args)
        rows.append({"mode": mode, "preset": preset, "metrics": metrics})
    return rows


SUITES = ("build", "sample", "sfm", "sweep", "inspect", "tradeoffs")
ALL = SUITES[:-1]  # `--suite all`: the trade-off grid is its own, longer run


def run(out: Path, repeats: int = 3, command: str = "python -m rebar_synth bench", suites=ALL,
        tradeoffs_dir: Path | None = None, tradeoffs_size: str = "full") -> None:
    """Rerun the chosen suites; the other suites' sections of ``out`` are kept as they were."""
    phone_gsd_mm = gsd_m(0.7, PHONE_FOCAL_PX_AT_1024) * 1000
    sections = {}
    blender = None
    if "build" in suites:
        jobs = [(name, layout, params, level, gsd) for name, (layout, params) in SCENES.items() for level, gsd in LEVELS]
        rows = []
        for name, layout, params, level, gsd in tqdm(jobs, desc="bench", unit="config", disable=None):
            gsd_mm = phone_gsd_mm if gsd == "phone" else gsd
            result = measure_build({"layout": layout, "params": params, "level": level, "gsd_mm": gsd_mm,
                               "repeats": repeats})
            rows.append({"scene": name, "level": level, "gsd_mm": gsd_mm} | result)
        sections["build"] = build_report(rows, phone_gsd_mm)
        blender = rows[0]["blender"]
    if "sample" in suites:
        samples = run_sample_suite()
        sections["sample"] = sample_report(samples)
        blender = blender or next((r["metrics"]["software"].get("blender") for r in samples
                                   if r["metrics"]["software"].get("blender")), None)
    if "sfm" in suites:
        from .photogrammetry import run_sfm_suite, sfm_report

        runs = run_sfm_suite()
        sections["sfm"] = sfm_report(runs)
        blender = blender or runs[0]["metrics"]["software"].get("blender")
    if "sweep" in suites:
        from .photogrammetry import run_sweep_suite

        sections["sweep"] = run_sweep_suite(out.parent / "benchmarks")
    if "inspect" in suites:
        from .inspection import inspect_report, run_inspect_suite

        sections["inspect"] = inspect_report(run_inspect_suite())
    if "tradeoffs" in suites:
        sections["tradeoffs"] = tradeoffs_section(out, tradeoffs_dir, tradeoffs_size)
    if blender is None:
        blender = _blender_version()
    sections = _kept_sections(out) | sections  # read last: what changed in the file meanwhile is kept
    body = "".join(f"\n<!-- section:{name} -->{sections[name]}<!-- /section:{name} -->\n"
                   for name in SUITES if name in sections)
    out.write_text(header(command, blender or "?", [n for n in SUITES if n in suites]) + body, encoding="utf-8")


def tradeoffs_section(benchmarks: Path, folder: Path, size: str) -> str:
    """Run the trade-off suite into ``folder``; its report, charts linked from BENCHMARKS.md's folder."""
    import os

    from .tradeoffs import run_suite

    run_suite(folder, size)
    text = (folder / "tradeoffs.md").read_text(encoding="utf-8")
    prefix = Path(os.path.relpath(folder, benchmarks.resolve().parent)).as_posix()
    text = text.replace("](", f"]({prefix}/").replace("# Speed against accuracy", "## Speed against accuracy", 1)
    body = "\n".join("#" + line if line.startswith("## ") and not line.startswith("## Speed") else line
                     for line in text.splitlines())
    return "\n" + body.replace("beside this file", f"in {prefix}/") + "\n"


def _blender_version() -> str:
    import bpy

    return bpy.app.version_string


def _kept_sections(out: Path) -> dict[str, str]:
    """Each suite's section of an earlier report, between its markers."""
    if not out.is_file():
        return {}
    text = out.read_text(encoding="utf-8")
    kept = {}
    for name in SUITES:
        begin, end = f"<!-- section:{name} -->", f"<!-- /section:{name} -->"
        if begin in text and end in text:
            kept[name] = text[text.index(begin) + len(begin):text.index(end)]
    return kept


def header(command: str, blender: str, suites: list[str]) -> str:
    return "\n".join(["# Benchmarks", "", f"- Date: {datetime.date.today().isoformat()}", f"- Machine: {machine()}",
                      f"- Blender: bpy {blender}", f"- Command: `{command}` (suites rerun: {', '.join(suites)};",
                      "  each section below names what it measured; sections of suites not rerun are kept)", ""])


def build_report(rows: list[dict], phone_gsd_mm: float) -> str:
    lines = [
        "",
        "## Scene build: time, memory and vertices per level of detail",
        "",
        "Build = spec to evaluated geometry-node meshes (objects, materials, world, depsgraph update).",
        "Cold is the first build in a fresh process (node groups created); warm is the median of the rebuilds.",
        f"`auto` at {phone_gsd_mm:.2f} mm/px is a 26 mm-equivalent phone camera 0.7 m away at 1024 x 768;",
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



def sample_report(rows: list[dict]) -> str:
    if not rows:
        return ""
    lines = ["", "## Samples: seconds and peak memory per stage (slab 10x10 bars, 640x480, seed 0)", "",
             f"Mesh and depth run all {SAMPLE_VIEWS} views; the beauty rows render {BEAUTY_VIEWS} views with Cycles "
             f"and scale the render time to {SAMPLE_VIEWS} (the other stages do not depend on the view count much).",
             "Peak memory is the process's peak RSS at the end of the stage (Blender's own baseline included).", "",
             "| mode | render preset | views run | cameras s | render s (beauty / data pass) | reconstruction s | "
             "labels s | label rate M pts/s | points | total s | s per sample at 48 views | peak RSS MB |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        m = r["metrics"]
        st = m["stages"]
        views = m["capture"]["views"]
        render = m.get("render_seconds") or {"beauty": 0.0, "data_pass": 0.0}
        per_48 = m["total_seconds"] + render["beauty"] * (SAMPLE_VIEWS / views - 1)
        rate = m["points"] / st["labels"]["seconds"] / 1e6 if st["labels"]["seconds"] else float("inf")
        peak = max(v["peak_rss_mb"] for v in st.values())
        lines.append(f"| {r['mode']} | {r['preset']} | {views} | {st['cameras']['seconds']:.2f} | "
                     f"{render['beauty']:.1f} / {render['data_pass']:.1f} | {st['reconstruction']['seconds']:.2f} | "
                     f"{st['labels']['seconds']:.2f} | {rate:.2f} | {m['points']:,} | {m['total_seconds']:.1f} | "
                     f"{per_48:.1f} | {peak:.0f} |")
    mesh = next(r["metrics"] for r in rows if r["mode"] == "mesh")
    depth = next(r["metrics"] for r in rows if r["preset"].startswith("- (no"))
    draft = next(r["metrics"] for r in rows if r["preset"] == "draft")
    rate = depth["points"] / depth["stages"]["labels"]["seconds"] / 1e6
    cycles_48 = draft["render_seconds"]["beauty"] * SAMPLE_VIEWS / draft["capture"]["views"]
    lines += ["", "| target (2 cores) | measured | met |", "|---|---|---|",
              f"| mesh under 2 s per sample | {mesh['total_seconds']:.1f} s | {'yes' if mesh['total_seconds'] < 2 else 'no'} |",
              f"| depth under 15 s per sample | {depth['total_seconds']:.1f} s (Cycles draft beauty alone on the same "
              f"48 views: {cycles_48:.0f} s) | {'yes' if depth['total_seconds'] < 15 else 'no'} |",
              f"| label baking over 1 M points per second | {rate:.2f} M/s ({depth['points']:,} points) | "
              f"{'yes' if rate > 1 else 'no'} |", ""]
    return "\n".join(lines)

