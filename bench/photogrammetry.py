"""``bench --suite sfm`` and ``--suite sweep``: the photogrammetric sample and where it fails.

sfm: the slab default (10 x 10 bars, 48 views at 640 x 480, an AprilTag beside the bars) through
``sample --mode sfm-mvs``, once with camera-centre alignment and once with the exact poses
(``--pose-source known``: MVS error without pose error); time and peak memory per stage beside
accuracy, completeness and the tag's scale error, against the targets and the papers.

sweep: the small scene of the tests (4 x 4 bars, a 12-view walk at 320 x 240) swept over view
count and ground texture, two seeds per value; the CSVs and charts land in ``benchmarks/``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

from tqdm import tqdm

SFM_BASE = ["--layout", "slab", "--param", "bars_x=10", "--param", "bars_y=10", "--seed", "0", "--mode", "sfm-mvs",
            "--views", "48", "--resolution", "640x480", "--apriltag-mm", "80"]
SFM_CONFIGS = [("gt-align", []), ("known", ["--pose-source", "known"])]
SWEEP_SCENE = ["--mode", "sfm-mvs", "--layout", "slab", "--param", "bars_x=4", "--param", "bars_y=4", "--param", "chairs=false",
               "--param", "spacing_x_m=0.12", "--param", "spacing_y_m=0.12", "--sampler", "walk",
               "--distance", "0.5-0.6", "--resolution", "320x240", "--views", "12"]
SWEEPS = [("views", "4,8,12,24"), ("ground", "none,soil,concrete")]
SWEEP_SEEDS = 2
STAGES = ("features", "matching", "mapping", "alignment", "dense", "fusion")


def _package() -> str:
    return __package__.rsplit(".", 1)[0]


def run_sfm_suite() -> list[dict]:
    runs = []
    for name, extra in tqdm(SFM_CONFIGS, desc="bench sfm-mvs", unit="sample", disable=None):
        with tempfile.TemporaryDirectory() as tmp:
            done = subprocess.run([sys.executable, "-m", _package(), "sample", *SFM_BASE, *extra, "--out", f"{tmp}/s"],
                                  capture_output=True, text=True)
            if done.returncode not in (0, 3):
                raise RuntimeError(f"bench sample failed: {done.stderr.strip().splitlines()[-1:]}")
            runs.append({"name": name, "metrics": json.loads(Path(f"{tmp}/s/metrics.json").read_text())})
    return runs


def _cell(value, fmt="{:.2f}") -> str:
    return "-" if value is None else fmt.format(value)


def sfm_report(runs: list[dict]) -> str:
    head = ("| pose source | status | render s | data pass s | " + " | ".join(f"{s} s" for s in STAGES)
            + " | labels s | total s | peak RSS MB | registered | camera RMSE mm | points | accuracy median / p95 mm "
            "| completeness (bars) | F-score | AprilTag scale error |")
    lines = ["", "## Photogrammetry (sfm-mvs): seconds, memory and accuracy per stage", "",
             f"`sample {' '.join(SFM_BASE)}` (+ `--pose-source known` for the second row), CPU: SIFT, exhaustive "
             "matching and incremental mapping in pycolmap, the CPU plane-sweep depth maps (core/dense_cpu.py), "
             "pycolmap's stereo fusion. Accuracy is the distance of the fused points to the true surfaces "
             "(bars or ground); completeness the share of the visible true surface inside the sample's crop "
             "(the bars and 0.25 m around them) with a point within 2 mm.", "",
             head, "|" + "---|" * (head.count("|") - 1)]
    for run in runs:
        m = run["metrics"]
        photo = m.get("photogrammetry", {})
        seconds = photo.get("seconds", {})
        quality = m.get("quality") or {}
        render = m.get("render_seconds") or {}
        peak = max(v["peak_rss_mb"] for v in m["stages"].values())
        tag = photo.get("apriltag", {})
        tag_text = _cell(tag.get("scale_error"), "{:+.3%}") if "scale_error" in tag else tag.get("error", "-")
        sfm = photo.get("sfm", {})
        lines.append(
            f"| {run['name']} | {m['status']} | {_cell(render.get('beauty'), '{:.0f}')} | "
            f"{_cell(render.get('data_pass'), '{:.0f}')} | "
            + " | ".join(_cell(seconds.get(s), "{:.1f}") for s in STAGES)
            + f" | {_cell(m['stages'].get('labels', {}).get('seconds'), '{:.1f}')} | {m['total_seconds']:.0f} | "
              f"{peak:.0f} | {sfm.get('registered', '-')}/{sfm.get('images', '-')} | "
              f"{_cell(photo.get('alignment', {}).get('camera_rmse_mm'))} | {m.get('points', 0):,} | "
              f"{_cell(quality.get('accuracy_median_mm'))} / {_cell(quality.get('accuracy_p95_mm'))} | "
              f"{_cell(quality.get('completeness'), '{:.1%}')} ({_cell(quality.get('completeness_bars'), '{:.1%}')}) | "
              f"{_cell(quality.get('f_score'))} | {tag_text} |")
    main = runs[0]["metrics"]
    quality = main.get("quality") or {}
    tag = main.get("photogrammetry", {}).get("apriltag", {})
    met = (lambda ok: "yes" if ok else "no")
    lines += ["", "| target (2 cores) | measured | met |", "|---|---|---|",
              f"| a whole sfm-mvs sample under 10 minutes | {main['total_seconds'] / 60:.1f} min | "
              f"{met(main['total_seconds'] < 600)} |",
              f"| median accuracy <= 1 mm | {_cell(quality.get('accuracy_median_mm'))} mm | "
              f"{met((quality.get('accuracy_median_mm') or 99) <= 1.0)} |",
              f"| completeness >= 70 % at 2 mm | {_cell(quality.get('completeness'), '{:.1%}')} | "
              f"{met((quality.get('completeness') or 0) >= 0.7)} |",
              f"| AprilTag scale error <= 0.25 % (inspection paper: 0.25 % on a column) | "
              f"{_cell(tag.get('scale_error'), '{:+.3%}') if 'scale_error' in tag else tag.get('error', '-')} | "
              f"{met(abs(tag.get('scale_error', 1.0)) <= 0.0025)} |",
              "", "Beside the papers: the synthetic-data paper reconstructs 48-79 phone views at 4032 x 3024 "
              "with COLMAP (SfM + MVS, GPU); the inspection paper registered 100 % of 273 and 205 images "
              "around a column and calibrated the scale with one AprilTag to 0.25 %.", ""]
    return "\n".join(lines)


def run_sweep_suite(folder: Path) -> str:
    from ..pipeline.sweep import run_sweep, summary

    lines = ["", "## Stability: where sfm-mvs fails (small scene, two seeds per value)", "",
             f"`sweep --factor F {' '.join(SWEEP_SCENE)} --seeds {SWEEP_SEEDS} --out benchmarks/` "
             "(the tests' scene). A run fails when SfM registers under half the images, the aligned cameras are "
             "over 20 mm RMS from the truth, or fusion keeps under 1000 points; the sample then has "
             "status `failed`, its reason, and no points.", ""]
    for factor, values in SWEEPS:
        rows = run_sweep(folder, factor, values.split(","), SWEEP_SEEDS, 0, SWEEP_SCENE)
        lines += [f"### {factor}", "", f"![{factor}](benchmarks/sweep_{factor}.png)", "",
                  "| value | success | median accuracy mm | completeness | camera RMSE mm | failures |",
                  "|---|---|---|---|---|---|"]
        table = summary(values.split(","), rows)
        for line in table:
            lines.append(f"| {line['value']} | {line['success_rate']:.0%} of {line['runs']} | "
                         f"{_cell(line['accuracy_median_mm'])} | {_cell(line['completeness'], '{:.1%}')} | "
                         f"{_cell(line['camera_rmse_mm'])} | {'; '.join(line['reasons']) or '-'} |")
        failing = [line["value"] for line in table if line["success_rate"] < 1]
        finding = (f"runs failed at {', '.join(failing)}; there the sample holds the capture and the reason, "
                   "no points, and `sample` exits 3" if failing else
                   f"every run succeeded, down to {table[0]['value']}; accuracy is the price of the low values")
        lines += ["", f"Finding: {finding}.", ""]
    return "\n".join(lines)
