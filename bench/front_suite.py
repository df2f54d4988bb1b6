"""``bench --suite front``: pixels, render samples and views of the photogrammetric sample against each other.

Every run is the sfm suite's slab (bench/photogrammetry.py: 10 x 10 bars, an AprilTag, camera-centre
alignment) at one capture, a resolution, a Cycles sample count and a view count, in its own process.
Each capture is judged on the bars (completeness at 2 mm, fattening, the rebar-to-bar median) against
its whole time; the front holds the captures no other beats on both time and bar completeness.
The seeds are not seed 0, on which the dense stereo's settings were chosen.

Sizes: ``full`` spans 480x360 to 1280x960, 2 to 8 samples and 32 to 64 views; ``tiny`` is the
tests' small scene at two captures.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from ..common.errors import UserError
from ..pipeline.runner import run_sample
from ..truth.usability import usable_of
from .photogrammetry import SFM_BASE, SWEEP_SCENE
from . import tradeoff_charts
from .tradeoff_report import pareto


@dataclass(frozen=True)
class Capture:
    resolution: str
    samples: int
    views: int

    @property
    def name(self) -> str:
        return f"{self.resolution} {self.samples} spp {self.views} views"

    def arguments(self) -> list[str]:
        return ["--resolution", self.resolution, "--samples", str(self.samples), "--views", str(self.views)]


@dataclass(frozen=True)
class Size:
    scene: list
    captures: tuple
    seeds: tuple


def _scene_of(base: list[str]) -> list[str]:
    """``base`` without the arguments each capture or seed sets."""
    scene, skip = [], False
    for arg in base:
        if skip:
            skip = False
        elif arg in ("--resolution", "--views", "--seed", "--samples"):
            skip = True
        else:
            scene.append(arg)
    return scene


SIZES = {
    "tiny": Size(_scene_of(SWEEP_SCENE), (Capture("320x240", 4, 12), Capture("320x240", 8, 12)), (1,)),
    "full": Size(_scene_of(SFM_BASE), (
        Capture("640x480", 8, 48),  # the default before this suite
        Capture("640x480", 4, 48), Capture("640x480", 2, 48), Capture("640x480", 4, 64),
        Capture("480x360", 8, 64), Capture("960x720", 4, 32), Capture("960x720", 2, 48), Capture("1280x960", 2, 24),
    ), (1,)),
}


def run_front_suite(size_name: str = "full", charts: Path | None = None) -> dict:
    if size_name not in SIZES:
        raise UserError(f"{size_name!r} is not a size; allowed: {', '.join(SIZES)}", field="--size")
    size = SIZES[size_name]
    rows = []
    jobs = [(capture, seed) for capture in size.captures for seed in size.seeds]
    for capture, seed in tqdm(jobs, desc="bench front", unit="sample", disable=None):
        with tempfile.TemporaryDirectory() as tmp:
            metrics = run_sample([*size.scene, *capture.arguments(), "--seed", str(seed)], Path(tmp) / "s")
        rows.append(_row(capture, seed, metrics))
    front = pareto([r for r in rows if r["usable"]], "total_s", "bars_pct")
    for r in rows:
        r["on_front"] = r["run"] in front
    if charts is not None:
        front_chart(charts / "front_bars.png", rows)
    return {"size": size_name, "scene": size.scene, "rows": rows}


def _row(capture: Capture, seed: int, metrics: dict | str) -> dict:
    row = {"run": f"{capture.name} / {seed}", "capture": capture, "seed": seed}
    if isinstance(metrics, str):
        return row | {"status": "error", "reason": metrics, "usable": False}
    photo = metrics.get("photogrammetry", {})
    quality = metrics.get("quality") or {}
    seconds = photo.get("seconds", {})
    share = (lambda key: None if quality.get(key) is None else round(100 * quality[key], 1))
    usable = usable_of(metrics)
    return row | {"status": metrics["status"], "reason": metrics.get("reason", ""), "usable": usable["ok"],
                  "unusable_reason": "; ".join(usable.get("failures", [])),
                  "total_s": metrics["total_seconds"], "render_s": (metrics.get("render_seconds") or {}).get("beauty"),
                  "sfm_s": sum(seconds.get(k, 0) for k in ("features", "matching", "mapping")) or None,
                  "dense_s": (seconds.get("dense", 0) + seconds.get("fusion", 0)) or None,
                  "bars_pct": share("completeness_bars"), "fattened_pct": share("fattened_share"),
                  "rebar_mm": quality.get("rebar_median_mm"), "points": metrics.get("points", 0),
                  "camera_rmse_mm": photo.get("alignment", {}).get("camera_rmse_mm")}


def _cell(value, fmt="{:.1f}") -> str:
    return "-" if value is None else fmt.format(value)


def front_report(result: dict) -> str:
    rows = result["rows"]
    lines = ["", "## Photogrammetry at equal time: pixels, render samples and views (front)", "",
             f"`sample {' '.join(result['scene'])} --resolution R --samples S --views V --seed K`, one process a run "
             f"(bench/front_suite.py, size {result['size']}). Bar completeness, fattening and rebar to bar as in the "
             "sfm section; on the front: no other usable run is both as fast and as complete on the bars, and "
             "better on one.", "",
             "![front](benchmarks/front_bars.png)", "",
             "| capture | seed | status | usable | total s | render s | SfM s | dense + fusion s | points | "
             "camera RMSE mm | bar completeness % | fattened % | rebar to bar mm | on the front |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['capture'].name} | {r['seed']} | {r['status']} | {'yes' if r['usable'] else 'no'} | "
                     f"{_cell(r.get('total_s'), '{:.0f}')} | {_cell(r.get('render_s'), '{:.0f}')} | "
                     f"{_cell(r.get('sfm_s'), '{:.0f}')} | {_cell(r.get('dense_s'), '{:.0f}')} | "
                     f"{r.get('points', 0):,} | {_cell(r.get('camera_rmse_mm'), '{:.2f}')} | {_cell(r.get('bars_pct'))} | "
                     f"{_cell(r.get('fattened_pct'))} | {_cell(r.get('rebar_mm'), '{:.2f}')} | "
                     f"{'yes' if r.get('on_front') else ''} |")
    unusable = [r for r in rows if not r["usable"]]
    lines += [""] + [f"- {r['capture'].name}, seed {r['seed']}: not usable: {_unusable_reason(r)}." for r in unusable]
    lines += ["", f"Finding: {front_finding(rows)}.", ""]
    return "\n".join(lines)


def _unusable_reason(row: dict) -> str:
    """A run that failed says its error; one that ran, what the usable-output rule found wanting."""
    if row["status"] != "ok":
        return row.get("reason") or row["status"]
    return row.get("unusable_reason") or "no reason recorded"


def front_finding(rows: list[dict]) -> str:
    """What the rows show, in their own numbers: the fastest and the most complete, and what the front holds."""
    usable = [r for r in rows if r["usable"]]
    if not usable:
        return f"none of the {len(rows)} runs was usable"
    fastest = min(usable, key=lambda r: r["total_s"])
    best = max(usable, key=lambda r: r["bars_pct"])
    near_best = min((r for r in usable if r["bars_pct"] >= best["bars_pct"] - 1.0), key=lambda r: r["total_s"])
    front = sorted((r for r in usable if r["on_front"]), key=lambda r: r["total_s"])
    return (f"{len(usable)} of {len(rows)} runs usable; the fastest, {fastest['capture'].name}, took "
            f"{fastest['total_s']:.0f} s for {fastest['bars_pct']:.1f} % of the bars; the most complete, "
            f"{best['capture'].name}, {best['total_s']:.0f} s for {best['bars_pct']:.1f} %; the cheapest within one point "
            f"of it is {near_best['capture'].name} ({near_best['total_s']:.0f} s, {near_best['bars_pct']:.1f} %, "
            f"fattened {_cell(near_best['fattened_pct'])} %); the front holds "
            + ", ".join(f"{r['capture'].name} ({r['total_s']:.0f} s, {r['bars_pct']:.1f} %)" for r in front))


def front_chart(path: Path, rows: list[dict]) -> None:
    plt = tradeoff_charts._plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    done = [r for r in rows if r.get("bars_pct") is not None]
    for ax, key, label in ((axes[0], "bars_pct", "bar completeness at 2 mm (%)"),
                           (axes[1], "fattened_pct", "fattened points near bars (%)")):
        for r in done:
            ax.scatter(r["total_s"], r[key], s=40, color="#c0392b" if r.get("on_front") else "#7f8c8d", zorder=3)
            ax.annotate(r["capture"].name, (r["total_s"], r[key]), fontsize=6, xytext=(3, 3), textcoords="offset points")
        ax.set_xlabel("seconds per sample (2 cores)")
        ax.set_ylabel(label)
    axes[0].set_title("time against bar completeness (red: the front)")
    axes[1].set_title("time against fattening")
    path.parent.mkdir(parents=True, exist_ok=True)
    tradeoff_charts._save(fig, path)
