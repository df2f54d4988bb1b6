"""``bench --suite front``: pixels, render samples and views of the photogrammetric sample against each other.

Every run is the sfm suite's slab (bench/photogrammetry.py: 10 x 10 bars, an AprilTag, camera-centre
alignment) at one capture, a resolution, a Cycles sample count and a view count, in its own process.
Each capture is judged on the bars (completeness at 2 mm, fattening, the rebar-to-bar median) against
its whole time; the front holds the captures no other beats on both time and bar completeness.
The seeds are not seed 0, on which the dense stereo's settings were chosen.

Sizes: ``full`` spans 480x360 to 1280x960, 2 to 8 samples and 32 to 64 views on one seed; ``seeds``
repeats the default capture at the draft preset's 4 samples and at the 8 it had before, on three
more seeds, its own section; ``tiny`` is the tests' small scene at two captures.  Each run's row is kept in
``benchmarks/front/SIZE/`` with the commit and date that measured it (bench/kept_rows.py), so a
size can be filled over several sittings.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from ..common.errors import UserError
from ..pipeline.runner import run_sample
from ..truth.usability import usable_of
from . import tradeoff_charts
from .kept_rows import keep_row, kept_row, measured_at
from .photogrammetry import SFM_BASE, SWEEP_SCENE
from .sections import Stamp, stamp_now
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
    section: str = "front"  # BENCHMARKS.md's section for this size
    chart: str = "front_bars.png"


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
        Capture("640x480", 8, 48),  # the draft preset's samples before the seeds size
        Capture("640x480", 4, 48), Capture("640x480", 2, 48), Capture("640x480", 4, 64),
        Capture("480x360", 8, 64), Capture("960x720", 4, 32), Capture("960x720", 2, 48), Capture("1280x960", 2, 24),
    ), (1,)),
    # seeds 2-4: none of them a seed a setting was chosen on (the dense stereo's seed 0, the full front's 1)
    "seeds": Size(_scene_of(SFM_BASE), (Capture("640x480", 8, 48), Capture("640x480", 4, 48)), (2, 3, 4),
                  "front-seeds", "front_seeds_bars.png"),
}


def run_front_suite(size_name: str = "full", charts: Path | None = None, rows_dir: Path | None = None,
                    stamp: Stamp | None = None) -> dict:
    """Every capture and seed of the size, each measured here unless ``rows_dir`` holds its row;
    ``stamp``: the commit and date a fresh row is recorded with (default: now)."""
    if size_name not in SIZES:
        raise UserError(f"{size_name!r} is not a size; allowed: {', '.join(SIZES)}", field="--size")
    size = SIZES[size_name]
    stamp = stamp or stamp_now(f"python -m rebar_synth bench --suite front --size {size_name}")
    rows = []
    jobs = [(capture, seed) for capture in size.captures for seed in size.seeds]
    for capture, seed in tqdm(jobs, desc="bench front", unit="sample", disable=None):
        path = rows_dir / f"{capture.resolution}-{capture.samples}spp-{capture.views}views-{seed:06d}.json" \
            if rows_dir else None
        row = kept_row(path)
        if row is None:
            with tempfile.TemporaryDirectory() as tmp:
                metrics = run_sample([*size.scene, *capture.arguments(), "--seed", str(seed)], Path(tmp) / "s")
            row = _row(capture, seed, metrics) | {"commit": stamp.commit, "date": stamp.date}
            keep_row(path, row | {"capture": vars(capture)})
        rows.append(row | {"capture": capture})  # a kept row holds its capture as JSON: the file is this one's
    mark_fronts(rows)
    if charts is not None:
        front_chart(charts / size.chart, rows)
    return {"size": size_name, "scene": size.scene, "rows": rows, "section": size.section, "chart": size.chart}


def mark_fronts(rows: list[dict]) -> None:
    """``on_front`` for each run: no other usable run of its seed is both as fast and as complete on the
    bars, and better on one (a front compares captures of one scene)."""
    fronts = set()
    for seed in {r["seed"] for r in rows}:
        fronts |= set(pareto([r for r in rows if r["usable"] and r["seed"] == seed], "total_s", "bars_pct"))
    for r in rows:
        r["on_front"] = r["run"] in fronts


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
    seeds = sorted({r["seed"] for r in rows})
    title = ("Photogrammetry at equal time: pixels, render samples and views (front)" if len(seeds) == 1 else
             f"Photogrammetry at equal time, seed by seed: {len(seeds)} seeds a capture (front, size {result['size']})")
    lines = ["", f"## {title}", "",
             f"`sample {' '.join(result['scene'])} --resolution R --samples S --views V --seed K`, one process a run "
             f"(bench/front_suite.py, size {result['size']}). Bar completeness, fattening and rebar to bar as in the "
             "sfm section; on the front: no other usable run is both as fast and as complete on the bars, and "
             "better on one (with several seeds: on that seed's scene).", "",
             f"![front](benchmarks/{result.get('chart', 'front_bars.png')})", "",
             "| capture | seed | status | usable | total s | render s | SfM s | dense + fusion s | points | "
             "camera RMSE mm | bar completeness % | fattened % | rebar to bar mm | on the front | measured at |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['capture'].name} | {r['seed']} | {r['status']} | {'yes' if r['usable'] else 'no'} | "
                     f"{_cell(r.get('total_s'), '{:.0f}')} | {_cell(r.get('render_s'), '{:.0f}')} | "
                     f"{_cell(r.get('sfm_s'), '{:.0f}')} | {_cell(r.get('dense_s'), '{:.0f}')} | "
                     f"{r.get('points', 0):,} | {_cell(r.get('camera_rmse_mm'), '{:.2f}')} | {_cell(r.get('bars_pct'))} | "
                     f"{_cell(r.get('fattened_pct'))} | {_cell(r.get('rebar_mm'), '{:.2f}')} | "
                     f"{'yes' if r.get('on_front') else ''} | {measured_at(r)} |")
    unusable = [r for r in rows if not r["usable"]]
    lines += [""] + [f"- {r['capture'].name}, seed {r['seed']}: not usable: {_unusable_reason(r)}." for r in unusable]
    if len(seeds) > 1:  # runs of different scenes: compared seed by seed, not with each other
        lines += ([""] if unusable else []) + [*_capture_means(rows), "", f"Finding: {seeds_finding(rows)}.", ""]
    else:
        lines += ["", f"Finding: {front_finding(rows)}.", ""]
    return "\n".join(lines)


def _by_capture(rows: list[dict]) -> dict:
    """Each capture's usable runs, in the size's order."""
    groups = {}
    for r in rows:
        groups.setdefault(r["capture"].name, [])
        if r["usable"]:
            groups[r["capture"].name].append(r)
    return groups


def _mean(runs: list[dict], key: str) -> float | None:
    values = [r[key] for r in runs if r.get(key) is not None]
    return sum(values) / len(values) if values else None


def _capture_means(rows: list[dict]) -> list[str]:
    """Per capture, the means over its usable runs, and the seed that kept the least of the bars."""
    lines = ["| capture | usable | bar completeness % mean (worst seed) | fattened % | rebar to bar mm | total s "
             "| render s |",
             "|---|---|---|---|---|---|---|"]
    for name, runs in _by_capture(rows).items():
        count = sum(r["capture"].name == name for r in rows)
        if not runs:
            lines.append(f"| {name} | 0 of {count} | - | - | - | - | - |")
            continue
        worst = min(runs, key=lambda r: r["bars_pct"])
        lines.append(f"| {name} | {len(runs)} of {count} | {_cell(_mean(runs, 'bars_pct'))} (seed {worst['seed']}: "
                     f"{worst['bars_pct']:.1f}) | {_cell(_mean(runs, 'fattened_pct'))} | "
                     f"{_cell(_mean(runs, 'rebar_mm'), '{:.2f}')} | {_cell(_mean(runs, 'total_s'), '{:.0f}')} | "
                     f"{_cell(_mean(runs, 'render_s'), '{:.0f}')} |")
    return lines


def seeds_finding(rows: list[dict]) -> str:
    """Each capture against the one with the most of the bars on average, seed by seed."""
    groups = {name: runs for name, runs in _by_capture(rows).items() if runs}
    if not groups:
        return f"none of the {len(rows)} runs was usable"
    best_name = max(groups, key=lambda name: _mean(groups[name], "bars_pct"))
    best = {r["seed"]: r for r in groups[best_name]}
    parts = [f"{best_name} kept the most of the bars, {_mean(groups[best_name], 'bars_pct'):.1f} % on average in "
             f"{_mean(groups[best_name], 'total_s'):.0f} s"]
    for name, runs in groups.items():
        paired = [(r, best[r["seed"]]) for r in runs if r["seed"] in best and name != best_name]
        if not paired:
            continue
        bars = [r["bars_pct"] - b["bars_pct"] for r, b in paired]
        seconds = [r["total_s"] - b["total_s"] for r, b in paired]
        parts.append(f"{name}, on the {len(paired)} seeds both made usable, {min(bars):+.1f} to {max(bars):+.1f} "
                     f"points of the bars and {sum(seconds) / len(seconds):+.0f} s a sample on average "
                     f"(fattened {_cell(_mean([r for r, _ in paired], 'fattened_pct'))} % against "
                     f"{_cell(_mean([b for _, b in paired], 'fattened_pct'))} %)")
    return "; ".join(parts)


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
    several = len({r["seed"] for r in done}) > 1
    for ax, key, label in ((axes[0], "bars_pct", "bar completeness at 2 mm (%)"),
                           (axes[1], "fattened_pct", "fattened points near bars (%)")):
        for r in done:
            ax.scatter(r["total_s"], r[key], s=40, color="#c0392b" if r.get("on_front") else "#7f8c8d", zorder=3)
            run = f"{r['capture'].name}, seed {r['seed']}" if several else r["capture"].name
            ax.annotate(run, (r["total_s"], r[key]), fontsize=6, xytext=(3, 3), textcoords="offset points")
        ax.set_xlabel("seconds per sample (2 cores)")
        ax.set_ylabel(label)
    axes[0].set_title("time against bar completeness (red: the front)")
    axes[1].set_title("time against fattening")
    path.parent.mkdir(parents=True, exist_ok=True)
    tradeoff_charts._save(fig, path)
