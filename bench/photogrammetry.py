"""``bench --suite sfm`` and ``--suite sweep``: the photogrammetric sample and where it fails.

sfm: the slab default (10 x 10 bars, 48 views at 640 x 480, an AprilTag beside the bars) through
``sample --mode sfm-mvs``, once with camera-centre alignment and once with the exact poses
(``--pose-source known``: MVS error without pose error); time and peak memory per stage beside
accuracy, completeness and the tag's scale error, against the targets and the papers.

sweep: the small scene of the tests (4 x 4 bars, a 12-view walk at 320 x 240) swept over view
count and ground texture, two seeds per value; the CSVs and charts land in ``benchmarks/``.
A run succeeds when its output is usable (truth/usability.py), not when SfM merely registered.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from tqdm import tqdm

from ..pipeline.runner import run_sample
from ..pipeline.sweep import run_sweep, summary
from ..recon.photogrammetry import MAX_CAMERA_RMSE_MM, MIN_DENSE_POINTS, PhotogrammetryOptions
from ..truth import usability
from ..truth.usability import usable_of

SFM_BASE = ["--layout", "slab", "--param", "bars_x=10", "--param", "bars_y=10", "--seed", "0", "--mode", "sfm-mvs",
            "--views", "48", "--resolution", "640x480", "--apriltag-mm", "80"]
SFM_CONFIGS = [("gt-align", []), ("known", ["--pose-source", "known"])]
# A small mat captured as the default captures a slab (lanes from above, 640x480, the views that cover
# it): each value of a factor changes only that factor, and the capture follows it (a farther camera
# takes other views, as it would for a user).
SWEEP_SCENE = ["--mode", "sfm-mvs", "--layout", "slab", "--param", "bars_x=4", "--param", "bars_y=4",
               "--param", "spacing_x_m=0.15", "--param", "spacing_y_m=0.15", "--resolution", "640x480"]
SWEEP_MAT_M = 0.45  # the spacing rows keep the mat this wide: the bar count follows the spacing, the capture does not
# Where the bars stop being reconstructed (issue 15): bar size, pixels, bar spacing, camera distance, and
# the ground SfM registers against (the mat's crossings repeat).  `sweep` also varies views, preset and
# render samples; `bench --suite front` charts pixels, samples and views against time.  The scene's own
# 640x480 is the diameter rows'.
SWEEPS = {"diameter": "D10,D16,D32", "resolution": "320x240,480x360", "spacing": "0.05,0.15,0.25",
          "distance": "0.4,1.0", "ground": "none,soil,concrete,plywood", "steel": "rusty,mixed,bright",
          "lighting": "hdri,sky"}
SWEEP_SEEDS = 2
SWEEP_FIRST_SEED = 30  # seeds no setting was chosen on
STAGES = ("features", "matching", "mapping", "alignment", "dense", "fusion")
SAMPLE_MINUTES_TARGET = 6.0  # issue 15's targets, from here to FATTENED_TARGET
ACCURACY_TARGET_MM = 1.0
COMPLETENESS_TARGET = 0.7
BAR_COMPLETENESS_TARGET = 0.8
REBAR_MEDIAN_TARGET_MM = 0.5
FATTENED_TARGET = 0.02
TAG_SCALE_TARGET = 0.0025  # the inspection paper's 0.25 % on a column
USABLE_RULE = (f"a cloud covering at least {usability.MIN_BAR_COMPLETENESS * 100:g} % of the "
               f"visible bar surface, cameras under {usability.MAX_CAMERA_RMSE_MM:g} mm RMS from the truth and every "
               "bar the cameras see in the cloud (truth/usability.py)")


def run_sfm_suite() -> list[dict]:
    runs = []
    for name, extra in tqdm(SFM_CONFIGS, desc="bench sfm-mvs", unit="sample", disable=None):
        with tempfile.TemporaryDirectory() as tmp:
            metrics = run_sample([*SFM_BASE, *extra], Path(tmp) / "s")
        if isinstance(metrics, str):
            raise RuntimeError(f"bench sample sfm-mvs {name} failed: {metrics}")
        runs.append({"name": name, "metrics": metrics})
    return runs


def _cell(value, fmt="{:.2f}") -> str:
    return "-" if value is None else fmt.format(value)


def _yes(ok: bool) -> str:
    return "yes" if ok else "no"


def _tag_text(tag: dict) -> str:
    return _cell(tag.get("scale_error"), "{:+.3%}") if "scale_error" in tag else tag.get("error", "-")


def _method(runs: list[dict]) -> str:
    """How the rows were reconstructed, read from their own metrics."""
    photo = runs[0]["metrics"].get("photogrammetry", {})
    sfm, dense = photo.get("sfm", {}), photo.get("dense", {})
    backend = {"cpu": "the CPU plane-sweep depth maps (recon/dense_cpu.py)",
               "cuda": "pycolmap's CUDA PatchMatch depth maps"}.get(dense.get("backend"), "dense stereo")
    return (f"SIFT features, {sfm.get('matcher', '?')} matching and {sfm.get('mapper', '?')} mapping in pycolmap "
            f"({sfm.get('device', '?')}), {backend}, pycolmap's stereo fusion")


def _run_row(run: dict) -> str:
    m = run["metrics"]
    photo = m.get("photogrammetry", {})
    seconds, quality, render = photo.get("seconds", {}), m.get("quality") or {}, m.get("render_seconds") or {}
    sfm = photo.get("sfm", {})
    return (f"| {run['name']} | {m['status']} | {_cell(render.get('beauty'), '{:.0f}')} | "
            f"{_cell(render.get('data_pass'), '{:.0f}')} | "
            + " | ".join(_cell(seconds.get(s), "{:.1f}") for s in STAGES)
            + f" | {_cell(m['stages'].get('labels', {}).get('seconds'), '{:.1f}')} | {m['total_seconds']:.0f} | "
              f"{max(v['peak_rss_mb'] for v in m['stages'].values()):.0f} | "
              f"{sfm.get('registered', '-')}/{sfm.get('images', '-')} | "
              f"{_cell(photo.get('alignment', {}).get('camera_rmse_mm'))} | {m.get('points', 0):,} | "
              f"{_cell(quality.get('accuracy_median_mm'))} / {_cell(quality.get('accuracy_p95_mm'))} | "
              f"{_cell(quality.get('completeness'), '{:.1%}')} ({_cell(quality.get('completeness_bars'), '{:.1%}')}) | "
              f"{_fattened_text(quality)} | {_cell(quality.get('rebar_median_mm'))} | "
              f"{_cell(quality.get('f_score'))} | {_tag_text(photo.get('apriltag', {}))} | "
              f"{_yes(usable_of(m)['ok'])} |")


def _fattened_text(quality: dict) -> str:
    split = [quality.get(k) for k in ("fattened_in_air_share", "fattened_in_steel_share")]
    whole = _cell(quality.get("fattened_share"), "{:.1%}")
    return whole if None in split else f"{whole} ({split[0]:.1%} / {split[1]:.1%})"


def _targets(run: dict) -> list[str]:
    """The targets, judged on one run's own numbers."""
    m, name = run["metrics"], run["name"]
    quality = m.get("quality") or {}
    tag = m.get("photogrammetry", {}).get("apriltag", {})
    usable = usable_of(m)
    accuracy, completeness = quality.get("accuracy_median_mm"), quality.get("completeness")
    bars, rebar, fattened = (quality.get(k) for k in ("completeness_bars", "rebar_median_mm", "fattened_share"))
    lines = [f"| {name}: a whole sfm-mvs sample under {SAMPLE_MINUTES_TARGET:g} minutes | "
             f"{m['total_seconds'] / 60:.1f} min | {_yes(m['total_seconds'] < SAMPLE_MINUTES_TARGET * 60)} |",
             f"| {name}: median accuracy <= {ACCURACY_TARGET_MM:g} mm | {_cell(accuracy)} mm | "
             f"{_yes(accuracy is not None and accuracy <= ACCURACY_TARGET_MM)} |",
             f"| {name}: completeness >= {COMPLETENESS_TARGET * 100:g} % at 2 mm | {_cell(completeness, '{:.1%}')} | "
             f"{_yes(completeness is not None and completeness >= COMPLETENESS_TARGET)} |",
             f"| {name}: bar completeness >= {BAR_COMPLETENESS_TARGET * 100:g} % at 2 mm | "
             f"{_cell(bars, '{:.1%}')} | {_yes(bars is not None and bars >= BAR_COMPLETENESS_TARGET)} |",
             f"| {name}: rebar-labelled points a median <= {REBAR_MEDIAN_TARGET_MM:g} mm from their bar | "
             f"{_cell(rebar)} mm | {_yes(rebar is not None and rebar <= REBAR_MEDIAN_TARGET_MM)} |",
             f"| {name}: fattened points <= {FATTENED_TARGET * 100:g} % of the points near bars | "
             f"{_cell(fattened, '{:.1%}')} | {_yes(fattened is not None and fattened <= FATTENED_TARGET)} |",
             f"| {name}: usable output | {'; '.join(usable['failures']) or 'every check passed'} | "
             f"{_yes(usable['ok'])} |"]
    if tag:
        lines.append(f"| {name}: AprilTag scale error <= {TAG_SCALE_TARGET * 100:g} % (inspection paper: 0.25 % on a "
                     f"column) | {_tag_text(tag)} | {_yes(abs(tag.get('scale_error', 1.0)) <= TAG_SCALE_TARGET)} |")
    return lines


def sfm_report(runs: list[dict]) -> str:
    head = ("| pose source | status | render s | data pass s | " + " | ".join(f"{s} s" for s in STAGES)
            + " | labels s | total s | peak RSS MB | registered | camera RMSE mm | points | accuracy median / p95 mm "
            "| completeness (bars) | fattened (in air / in steel) | rebar to bar mm | F-score | AprilTag scale error "
            "| usable |")
    lines = ["", "## Photogrammetry (sfm-mvs): seconds, memory and accuracy per stage", "",
             f"`sample {' '.join(SFM_BASE)}` (+ `--pose-source known` for the second row): {_method(runs)}. "
             "Accuracy is the distance of the fused points to the true surfaces "
             "(bars or ground); completeness the share of the visible true surface inside the sample's crop "
             "(the bars and 0.25 m around them) with a point within 2 mm; bars: of the visible bar surface. "
             "Fattened: of the points within 10 mm of a bar, the share over 2 mm from every true surface; in air: "
             "beside the bar (ground pixels at the bar's depth), in steel: inside it (bar pixels whose depth lies "
             "behind the bar's surface); rebar to bar: the median distance of the rebar-labelled points to "
             "their bar. "
             f"Usable: {USABLE_RULE}.", "",
             head, "|" + "---|" * (head.count("|") - 1)]
    lines += [_run_row(run) for run in runs]
    lines += ["", "| target (2 cores) | measured | met |", "|---|---|---|"]
    for run in runs:
        lines += _targets(run)
    lines += ["", "Beside the papers: the synthetic-data paper reconstructs 48-79 phone views at 4032 x 3024 "
              "with COLMAP (SfM + MVS, GPU); the inspection paper registered 100 % of 273 and 205 images "
              "around a column and calibrated the scale with one AprilTag to 0.25 %.", ""]
    return "\n".join(lines)


def _extremes(table: list[dict], key: str) -> tuple[dict, dict] | None:
    """The lines with the lowest and the highest ``key`` (None when under two values have it)."""
    have = [t for t in table if t.get(key) is not None]
    if len(have) < 2:
        return None
    return min(have, key=lambda t: t[key]), max(have, key=lambda t: t[key])


def sweep_finding(table: list[dict]) -> str:
    """What one factor's summary lines (pipeline/sweep.py ``summary``) show, in their own numbers."""
    sentences = []
    unusable = [t for t in table if t["success_rate"] < 1]
    if not unusable:
        sentences.append(f"every run was usable, at every value ({', '.join(t['value'] for t in table)})")
    for t in unusable:
        usable_runs = round(t["success_rate"] * t["runs"])
        sentences.append(f"at {t['value']}, {usable_runs} of {t['runs']} runs usable, {t['reconstructed']} "
                         f"reconstructed ({'; '.join(t['reasons']) or 'no reason recorded'})")
    thin = [t["value"] for t in table if t["completeness_bars"] is not None
            and t["completeness_bars"] < usability.MIN_BAR_COMPLETENESS]
    if thin:
        sentences.append(f"the bars stop being reconstructed (under {usability.MIN_BAR_COMPLETENESS:.0%} of their "
                         f"visible surface on average) at {', '.join(thin)}")
    none_made = [t["value"] for t in table if t["reconstructed"] == 0]
    if none_made:
        sentences.append(f"at {', '.join(none_made)} no run made a cloud: the sample holds the capture and the "
                         "reason, no points, and `sample` exits 3")
    for key, what, fmt in (("accuracy_median_mm", "median accuracy", "{:.2f} mm"),
                           ("completeness_bars", "bar completeness", "{:.1%}"), ("fattened_share", "fattening", "{:.1%}"),
                           ("fattened_in_steel_share", "the fattening inside the steel", "{:.1%}"),
                           ("rebar_median_mm", "rebar to bar", "{:.2f} mm")):
        ends = _extremes(table, key)
        if ends and ends[0][key] == ends[1][key]:
            sentences.append(f"{what} of the reconstructed runs is {fmt.format(ends[0][key])} at every value")
        elif ends:
            low, high = ends
            sentences.append(f"{what} of the reconstructed runs ranges from {fmt.format(low[key])} ({low['value']}) "
                             f"to {fmt.format(high[key])} ({high['value']})")
    return "; ".join(sentences)


def sweep_table(factor: str, table: list[dict]) -> list[str]:
    lines = [f"### {factor}", "", f"![{factor}](benchmarks/sweep_{factor}.png)", "",
             "| value | usable | reconstructed | median accuracy mm | completeness | bar completeness | "
             "fattened (in air / in steel) | rebar to bar mm | camera RMSE mm | worst seed: bar completeness | "
             "why not usable |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for line in table:
        lines.append(f"| {line['value']} | {line['success_rate']:.0%} of {line['runs']} | "
                     f"{line['reconstructed']} of {line['runs']} | {_cell(line['accuracy_median_mm'])} | "
                     f"{_cell(line['completeness'], '{:.1%}')} | {_cell(line['completeness_bars'], '{:.1%}')} | "
                     f"{_fattened_text(line)} | {_cell(line.get('rebar_median_mm'))} | "
                     f"{_cell(line['camera_rmse_mm'])} | {_worst_cell(line.get('worst'))} | "
                     f"{'; '.join(line['reasons']) or '-'} |")
    return lines + ["", f"Finding: {sweep_finding(table)}.", ""]


def _worst_cell(run: dict | None) -> str:
    if run is None:
        return "-"
    if run["status"] != "ok":
        return f"seed {run['seed']}: no cloud"
    return f"seed {run['seed']}: {_cell(run.get('completeness_bars'), '{:.1%}')}"


def sweep_intro() -> str:
    options = PhotogrammetryOptions()
    return "\n".join(["", f"## Stability: where sfm-mvs fails (small scene, {SWEEP_SEEDS} seeds per value)", "",
            f"`sweep --factor F {' '.join(SWEEP_SCENE)} --seeds {SWEEP_SEEDS} --seed {SWEEP_FIRST_SEED} --out benchmarks/`: "
            "a 4 x 4 mat at 150 mm, captured as `sample` captures a slab (lanes from above, the views that cover "
            f"it), one factor changed at a time; the spacing rows keep the mat {SWEEP_MAT_M:g} m wide, so the bar "
            "count follows the spacing, and the spacing row at 0.15 m is the scene as drawn, at the lanes' own "
            "0.7 m. Each factor's table below is its own section, stamped with the run that "
            "measured it (`bench --suite sweep --factor F` reruns one). A reconstruction fails when SfM registers under "
            f"{options.min_registered:.0%} of "
            f"the images, the aligned cameras are over {MAX_CAMERA_RMSE_MM:g} mm RMS from the truth, or fusion "
            f"keeps under {MIN_DENSE_POINTS} points; the sample then has status `failed`, its reason, and no "
            f"points. A run succeeds only when its output is usable: {USABLE_RULE}; means are over the runs that "
            "reconstructed, and the worst seed is the one with the least of the bars.", ""])


def bars_across(value: str) -> list[str]:
    """The bar counts that keep the spacing rows' mat ``SWEEP_MAT_M`` wide at spacing ``value`` (m)."""
    count = max(2, round(SWEEP_MAT_M / float(value)) + 1)
    return ["--param", f"bars_x={count}", "--param", f"bars_y={count}"]


def run_sweep_suite(folder: Path, factors=tuple(SWEEPS)) -> dict[str, str]:
    """The sweep's sections: its introduction and one table per factor, keyed by section name."""
    sections = {"sweep": sweep_intro()}
    for factor in factors:
        values = SWEEPS[factor].split(",")
        rows = run_sweep(folder, factor, values, SWEEP_SEEDS, SWEEP_FIRST_SEED, SWEEP_SCENE,
                         also=bars_across if factor == "spacing" else None)
        sections[f"sweep-{factor}"] = "\n".join(["", *sweep_table(factor, summary(values, rows))])
    return sections
