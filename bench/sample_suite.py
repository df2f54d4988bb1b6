"""``bench --suite sample``: seconds and peak memory per stage of one sample, per mode and render preset.

Mesh and depth (data pass only) run every view; Cycles beauty renders run on a few views per preset
and their render time is scaled to the full view count.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from tqdm import tqdm

from ..pipeline.runner import run_sample
from ..truth.usability import usable_of

SAMPLE_BASE = ["--layout", "slab", "--param", "bars_x=10", "--param", "bars_y=10", "--seed", "0",
               "--resolution", "640x480"]
SAMPLE_VIEWS = 48
BEAUTY_VIEWS = 6  # Cycles per view is measured on this many views and scaled to SAMPLE_VIEWS
NO_IMAGES = "- (no beauty images)"
MESH_SECONDS_TARGET = 2.0
DEPTH_SECONDS_TARGET = 15.0
LABEL_RATE_TARGET = 1.0  # M points per second


def configs() -> list[tuple[str, str, list[str]]]:
    """(mode, preset shown, sample arguments) of every row."""
    rows = [("mesh", "-", ["--mode", "mesh", "--views", str(SAMPLE_VIEWS)]),
            ("depth", NO_IMAGES, ["--mode", "depth", "--no-images", "--views", str(SAMPLE_VIEWS)])]
    return rows + [("depth", preset, ["--mode", "depth", "--images", "--preset", preset, "--views", str(BEAUTY_VIEWS)])
                   for preset in ("draft", "standard", "final")]


def run_sample_suite() -> list[dict]:
    rows = []
    for mode, preset, args in tqdm(configs(), desc="bench samples", unit="config", disable=None):
        with tempfile.TemporaryDirectory() as tmp:
            metrics = run_sample(SAMPLE_BASE + args, Path(tmp) / "s")
        if isinstance(metrics, str):
            raise RuntimeError(f"bench sample {mode} {preset} failed: {metrics}")
        rows.append({"mode": mode, "preset": preset, "metrics": metrics})
    return rows


def _per_48(m: dict) -> float:
    """Seconds a sample would take at SAMPLE_VIEWS views: the beauty render scaled, the rest as run."""
    render = m.get("render_seconds") or {"beauty": 0.0}
    return m["total_seconds"] + render["beauty"] * (SAMPLE_VIEWS / m["capture"]["views"] - 1)


def _label_rate(m: dict) -> float:
    seconds = m["stages"]["labels"]["seconds"]
    return m["points"] / seconds / 1e6 if seconds else float("inf")


def _table_row(r: dict) -> str:
    m = r["metrics"]
    st = m["stages"]
    render = m.get("render_seconds") or {"beauty": 0.0, "data_pass": 0.0}
    peak = max(v["peak_rss_mb"] for v in st.values())
    quality_s = st.get("quality", {}).get("seconds")
    return (f"| {r['mode']} | {r['preset']} | {m['capture']['views']} | {st['cameras']['seconds']:.2f} | "
            f"{render['beauty']:.1f} / {render['data_pass']:.1f} | {st['reconstruction']['seconds']:.2f} | "
            f"{st['labels']['seconds']:.2f} | {_label_rate(m):.2f} | "
            f"{'-' if quality_s is None else f'{quality_s:.2f}'} | {m['points']:,} | {m['total_seconds']:.1f} | "
            f"{_per_48(m):.1f} | {peak:.0f} | {'yes' if usable_of(m)['ok'] else 'no'} |")


def _targets(rows: list[dict]) -> list[str]:
    mesh = next((r["metrics"] for r in rows if r["mode"] == "mesh"), None)
    depth = next((r["metrics"] for r in rows if r["preset"] == NO_IMAGES), None)
    draft = next((r["metrics"] for r in rows if r["preset"] == "draft"), None)
    out = ["", "| target (2 cores) | measured | met |", "|---|---|---|"]
    if mesh:
        out.append(f"| mesh under {MESH_SECONDS_TARGET:g} s per sample | {mesh['total_seconds']:.1f} s | "
                   f"{'yes' if mesh['total_seconds'] < MESH_SECONDS_TARGET else 'no'} |")
    if depth:
        beside = ""
        if draft:
            cycles = draft["render_seconds"]["beauty"] * SAMPLE_VIEWS / draft["capture"]["views"]
            beside = f" (Cycles draft beauty alone on the same {SAMPLE_VIEWS} views: {cycles:.0f} s)"
        out += [f"| depth under {DEPTH_SECONDS_TARGET:g} s per sample | {depth['total_seconds']:.1f} s{beside} | "
                f"{'yes' if depth['total_seconds'] < DEPTH_SECONDS_TARGET else 'no'} |",
                f"| label baking over {LABEL_RATE_TARGET:g} M points per second | {_label_rate(depth):.2f} M/s "
                f"({depth['points']:,} points) | {'yes' if _label_rate(depth) > LABEL_RATE_TARGET else 'no'} |"]
    return out + [""]


def sample_report(rows: list[dict]) -> str:
    if not rows:
        return ""
    lines = ["", f"## Samples: seconds and peak memory per stage (slab 10x10 bars, "
                 f"{SAMPLE_BASE[SAMPLE_BASE.index('--resolution') + 1]}, seed 0)", "",
             f"Mesh and depth run all {SAMPLE_VIEWS} views; the beauty rows render {BEAUTY_VIEWS} views with Cycles, "
             f"and only their beauty render time is scaled to {SAMPLE_VIEWS} views (the other stages are as run). "
             "Quality is the stage that measures the cloud against what the cameras saw (for the usable-output "
             "judgement); usable is that judgement (truth/usability.py).",
             "Peak memory is the process's peak RSS at the end of the stage (Blender's own baseline included).", "",
             "| mode | render preset | views run | cameras s | render s (beauty / data pass) | reconstruction s | "
             f"labels s | label rate M pts/s | quality s | points | total s | s per sample at {SAMPLE_VIEWS} views "
             "| peak RSS MB | usable |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    lines += [_table_row(r) for r in rows]
    return "\n".join(lines + _targets(rows))
