"""Every report writer of ``bench`` on rows shaped like real ones: its yes/no verdicts flip where a
number crosses its target, and its findings' sentences change with the rows.

The rows start from a real sample's metrics.json (a seconds-fast depth sample without renders, and
a mesh sample for the inspection), changed one number at a time; no benchmark is run.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from conftest import run_cli
from rebar_synth.bench import build_suite, inspection, photogrammetry, sample_suite, tradeoff_report
from rebar_synth.bench.sections import Stamp
from rebar_synth.bench.tradeoff_rows import run_row
from rebar_synth.bench.tradeoffs import Run
from rebar_synth.formats import ply
from rebar_synth.inspection.design_check import inspect
from rebar_synth.model import lod, spec as spec_mod
from rebar_synth.pipeline.sweep import _row as sweep_row, summary

PROBE = ["--layout", "slab", "--seed", "0", "--param", "bars_x=4", "--param", "bars_y=4", "--views", "6",
         "--resolution", "160x120"]
# The photogrammetry block and quality of a real sfm-mvs sample (the tests' small scene, 12 walk views).
SFM_DETAILS = {
    "pose_source": "gt-align",
    "seconds": {"features": 4.521, "matching": 2.46, "mapping": 1.039, "alignment": 0.009, "dense": 2.409,
                "fusion": 0.627},
    "sfm": {"matcher": "sequential", "mapper": "incremental", "device": "cpu", "registered": 12, "images": 12,
            "registration_ratio": 1.0, "failed_images": [], "model_sizes": [12], "sparse_points": 3048,
            "seconds": {"features": 4.521, "matching": 2.46, "mapping": 1.039}},
    "alignment": {"scale": 0.065038, "camera_rmse_mm": 0.135, "camera_median_mm": 0.123, "camera_max_mm": 0.207,
                  "rotation_median_deg": 0.0166, "rotation_max_deg": 0.0364},
    "dense": {"backend": "cpu", "points": 140719, "seconds": {"depth_maps": 2.409, "fusion": 0.627}},
    "apriltag": {"scale": 0.0651, "family": "36h11", "scale_error": 0.00012},
}
SFM_QUALITY = {"points": 120038, "tolerance_mm": 2.0, "accuracy_median_mm": 0.3239, "accuracy_p95_mm": 1.5383,
               "precision": 0.9682, "completeness": 0.7936, "completeness_bars": 0.1773, "f_score": 0.8722,
               "fattened_share": 0.181, "rebar_median_mm": 0.911}
STAMP = Stamp("abc1234", "2026-01-02", "python -m rebar_synth bench --suite tradeoffs", "a test machine", "5.0.1")


@pytest.fixture(scope="module")
def samples(tmp_path_factory) -> dict[str, Path]:
    """A real depth sample (no renders) and a real mesh sample of the same small slab."""
    root = tmp_path_factory.mktemp("probe")
    out = {}
    for mode, extra in (("depth", ["--no-images"]), ("mesh", [])):
        out[mode] = root / mode
        result = run_cli("sample", *PROBE, "--mode", mode, *extra, "--out", str(out[mode]))
        assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def depth_metrics(samples) -> dict:
    return json.loads((samples["depth"] / "metrics.json").read_text())


def changed(metrics: dict, **paths) -> dict:
    """A deep copy with values set at ``a__b__c`` paths."""
    out = copy.deepcopy(metrics)
    for path, value in paths.items():
        *parents, last = path.split("__")
        node = out
        for key in parents:
            node = node.setdefault(key, {})
        node[last] = value
    return out


def usable_block(ok: bool, failures=()) -> dict:
    return {"ok": ok, "failures": list(failures), "completeness_bars": 0.8 if ok else 0.2, "camera_rmse_mm": 0.1,
            "bars_seen": 10, "bars_missing": []}


def verdict(report: str, target: str) -> str:
    """The last cell of the table line that holds ``target``."""
    line = next(line for line in report.splitlines() if line.startswith("|") and target in line)
    return line.strip().strip("|").split("|")[-1].strip()


# ------------------------------------------------------------------ build

@pytest.fixture(scope="module")
def build_row() -> dict:
    """One real build measurement (a fresh Blender process), the shape of every build row."""
    return build_suite.measure_build({"layout": "slab", "params": {"bars_x": 2, "bars_y": 2}, "level": "plain",
                                      "gsd_mm": None, "repeats": 2})


def build_rows(row: dict, full_cold_s: float, auto_vertices: int, auto_levels=("plain",)) -> list[dict]:
    rows = []
    for scene in build_suite.SCENES:
        for level, gsd_mm, vertices, levels in (("plain", None, 1000, ["plain"]), ("coarse", None, 40_000, ["coarse"]),
                                                ("full", None, 100_000, ["full"]),
                                                ("auto", build_suite.PHONE_GSD_MM, auto_vertices, list(auto_levels)),
                                                ("auto", build_suite.CLOSE_UP_GSD_MM, 40_000, ["coarse"])):
            rows.append(row | {"scene": scene, "level": level, "gsd_mm": gsd_mm, "vertices": vertices,
                               "vertices_per_bar": vertices / row["bars"], "levels": levels,
                               "cold_s": full_cold_s if level == "full" else 0.1})
    return rows


def test_a_real_build_row_has_what_the_report_reads(build_row):
    assert {"bars", "vertices", "vertices_per_bar", "cold_s", "warm_s", "peak_mb", "levels", "ribbed_bars",
            "blender"} <= set(build_row)
    assert build_row["levels"] == ["plain"] and build_row["vertices"] > 0


@pytest.mark.parametrize("cold_s, met", [(4.9, "yes"), (5.1, "no")])
def test_the_build_time_target_flips_at_5_s(build_row, cold_s, met):
    report = build_suite.build_report(build_rows(build_row, cold_s, 1000))
    assert verdict(report, "full ribs, builds in < 5 s") == met


@pytest.mark.parametrize("auto_vertices, met", [(19_000, "yes"), (21_000, "no")])
def test_the_auto_share_target_flips_at_20_percent(build_row, auto_vertices, met):
    report = build_suite.build_report(build_rows(build_row, 0.2, auto_vertices))
    assert verdict(report, "slab 14x14, auto at") == met
    assert f"{100 * auto_vertices / 100_000:.2f} %" in report


def test_the_level_prose_follows_the_rows_and_the_level_constants(build_row):
    report = build_suite.build_report(build_rows(build_row, 0.2, 1000))
    coarse, full = lod.FIXED["coarse"], lod.FIXED["full"]
    assert f"{coarse.rib_ring_segments}x{coarse.rib_tube_segments}-segment rings, 40 times" in report
    assert f"{full.rib_ring_segments}x{full.rib_tube_segments}-segment rings, {full.profile_segments}-segment" in report
    assert f">= {lod.RIB_MIN_PIXELS:g} px" in report and f"from {lod.FULL_RIB_PIXELS:g} px" in report
    assert "it chose plain (" in report
    other = build_rows(build_row, 0.2, 1000, auto_levels=("coarse", "full"))
    for r in other:
        if r["level"] == "coarse":
            r["vertices_per_bar"] *= 2
    changed_report = build_suite.build_report(other)
    assert "rings, 80 times" in changed_report and "it chose coarse/full (" in changed_report


# ------------------------------------------------------------------ sample

def sample_rows(depth_metrics, mesh_s=1.5, depth_s=10.0, labels_s=0.01, usable=True) -> list[dict]:
    mesh = changed(depth_metrics, total_seconds=mesh_s, mode="mesh", render_seconds=None)
    depth = changed(depth_metrics, total_seconds=depth_s, stages__labels__seconds=labels_s)
    depth["usable"] = usable_block(usable, [] if usable else ["the cloud covers 22.0% of the visible bar surface"])
    draft = changed(depth_metrics, render_seconds={"beauty": 30.0, "data_pass": 1.0}, total_seconds=35.0)
    return [{"mode": "mesh", "preset": "-", "metrics": mesh},
            {"mode": "depth", "preset": sample_suite.NO_IMAGES, "metrics": depth},
            {"mode": "depth", "preset": "draft", "metrics": draft}]


def test_a_real_depth_sample_is_judged_and_has_what_the_sample_report_reads(depth_metrics):
    assert set(depth_metrics["usable"]) >= {"ok", "failures"}
    assert "quality" in depth_metrics["stages"] and depth_metrics["quality"]["completeness_bars"] is not None
    report = sample_suite.sample_report(sample_rows(depth_metrics))
    assert report.count("\n| depth |") == 2


@pytest.mark.parametrize("mesh_s, depth_s, mesh_met, depth_met", [(1.9, 14.9, "yes", "yes"), (2.1, 15.1, "no", "no")])
def test_the_sample_time_targets_flip(depth_metrics, mesh_s, depth_s, mesh_met, depth_met):
    report = sample_suite.sample_report(sample_rows(depth_metrics, mesh_s, depth_s))
    assert verdict(report, "mesh under 2 s") == mesh_met
    assert verdict(report, "depth under 15 s") == depth_met
    assert f"{depth_s:.1f} s (Cycles draft beauty alone on the same 48 views: " in report


def test_the_label_rate_target_and_the_usable_column_follow_the_rows(depth_metrics):
    points = depth_metrics["points"]
    fast = sample_suite.sample_report(sample_rows(depth_metrics, labels_s=points / 1.1e6))
    slow = sample_suite.sample_report(sample_rows(depth_metrics, labels_s=points / 0.9e6, usable=False))
    assert verdict(fast, "label baking") == "yes" and verdict(slow, "label baking") == "no"
    depth_line = lambda report: next(l for l in report.splitlines() if sample_suite.NO_IMAGES in l)
    assert depth_line(fast).rstrip(" |").endswith("yes") and depth_line(slow).rstrip(" |").endswith("no")


# ------------------------------------------------------------------ sfm

def sfm_metrics(depth_metrics, **paths) -> dict:
    base = changed(depth_metrics, mode="sfm-mvs", total_seconds=400.0, photogrammetry=copy.deepcopy(SFM_DETAILS),
                   quality=dict(SFM_QUALITY, completeness=0.8, accuracy_median_mm=0.3),
                   render_seconds={"beauty": 37.933, "data_pass": 0.791})
    base["usable"] = usable_block(True)
    return changed(base, **paths)


def sfm_runs(depth_metrics, **paths) -> list[dict]:
    known = sfm_metrics(depth_metrics)
    known["photogrammetry"].pop("alignment")
    known["photogrammetry"].pop("apriltag")
    return [{"name": "gt-align", "metrics": sfm_metrics(depth_metrics, **paths)}, {"name": "known", "metrics": known}]


@pytest.mark.parametrize("path, good, bad, target", [
    ("total_seconds", 359.0, 361.0, "gt-align: a whole sfm-mvs sample under 6 minutes"),
    ("quality__completeness_bars", 0.8, 0.79, "gt-align: bar completeness >= 80 %"),
    ("quality__rebar_median_mm", 0.5, 0.51, "gt-align: rebar-labelled points a median"),
    ("quality__fattened_share", 0.02, 0.021, "gt-align: fattened points"),
    ("quality__accuracy_median_mm", 1.0, 1.01, "gt-align: median accuracy"),
    ("quality__completeness", 0.7, 0.69, "gt-align: completeness >= 70 %"),
    ("photogrammetry__apriltag__scale_error", -0.0025, 0.0026, "gt-align: AprilTag scale error"),
])
def test_each_sfm_target_flips_on_its_own_run(depth_metrics, path, good, bad, target):
    assert verdict(photogrammetry.sfm_report(sfm_runs(depth_metrics, **{path: good})), target) == "yes"
    report = photogrammetry.sfm_report(sfm_runs(depth_metrics, **{path: bad}))
    assert verdict(report, target) == "no"
    assert verdict(report, "known: median accuracy") == "yes"  # the other run is judged on its own numbers


def test_the_sfm_usable_verdict_and_method_come_from_the_run(depth_metrics):
    runs = sfm_runs(depth_metrics)
    runs[0]["metrics"]["usable"] = usable_block(False, ["the cloud covers 17.7% of the visible bar surface, under 50%"])
    report = photogrammetry.sfm_report(runs)
    assert verdict(report, "gt-align: usable output") == "no" and "covers 17.7%" in report
    assert verdict(report, "known: usable output") == "yes"
    assert "sequential matching and incremental mapping" in report and "CPU plane-sweep" in report
    runs[0]["metrics"]["photogrammetry"]["sfm"]["matcher"] = "exhaustive"
    runs[0]["metrics"]["photogrammetry"]["dense"]["backend"] = "cuda"
    report = photogrammetry.sfm_report(runs)
    assert "exhaustive matching" in report and "CUDA PatchMatch" in report



def test_the_sfm_table_splits_fattening_into_the_air_and_the_steel(depth_metrics):
    assert "| 18.1% |" in photogrammetry.sfm_report(sfm_runs(depth_metrics))  # a run measured before the split
    runs = sfm_runs(depth_metrics, quality__fattened_in_air_share=0.066, quality__fattened_in_steel_share=0.115)
    assert "| 18.1% (6.6% / 11.5%) |" in photogrammetry.sfm_report(runs)

# ------------------------------------------------------------------ sweep

def sweep_rows(depth_metrics, accuracy: dict, usable: dict, failed=(), bars: dict | None = None) -> list[dict]:
    rows = []
    for value in accuracy:
        for seed in (0, 1):
            if value in failed:
                metrics = changed(depth_metrics, status="failed", reason="SfM made no model from 12 images")
                metrics["usable"] = {"ok": False, "failures": ["SfM made no model from 12 images"]}
                metrics.pop("quality")
            else:
                metrics = sfm_metrics(depth_metrics, quality__accuracy_median_mm=accuracy[value])
                if bars:
                    metrics["quality"]["completeness_bars"] = bars[value]
                metrics["usable"] = usable_block(usable[value], [] if usable[value] else
                                                 ["the cloud covers 0.0% of the visible bar surface, under 50%"])
            rows.append(sweep_row("views", value, seed, metrics))
    return rows


def test_a_sweep_counts_only_usable_runs_as_successes(depth_metrics):
    table = summary(["4", "8"], sweep_rows(depth_metrics, {"4": 1.3, "8": 0.4}, {"4": False, "8": True}))
    assert [(t["success_rate"], t["reconstructed"]) for t in table] == [(0.0, 2), (1.0, 2)]
    assert table[0]["reasons"] == ["the cloud covers 0.0% of the visible bar surface, under 50%"]


def test_the_sweep_finding_is_built_from_its_lines(depth_metrics):
    all_usable = photogrammetry.sweep_finding(summary(["4", "8"], sweep_rows(
        depth_metrics, {"4": 1.3, "8": 0.4}, {"4": True, "8": True})))
    assert all_usable.startswith("every run was usable, at every value (4, 8)")
    assert "median accuracy of the reconstructed runs ranges from 0.40 mm (8) to 1.30 mm (4)" in all_usable
    one_not = photogrammetry.sweep_finding(summary(["4", "8"], sweep_rows(
        depth_metrics, {"4": 0.4, "8": 1.3}, {"4": False, "8": True})))
    assert "every run" not in one_not
    assert "at 4, 0 of 2 runs usable, 2 reconstructed (the cloud covers 0.0%" in one_not
    assert "from 0.40 mm (4) to 1.30 mm (8)" in one_not
    none_made = photogrammetry.sweep_finding(summary(["none", "soil"], sweep_rows(
        depth_metrics, {"none": None, "soil": 0.4}, {"none": False, "soil": True}, failed=("none",))))
    assert "at none no run made a cloud" in none_made and "ranges" not in none_made
    thin = photogrammetry.sweep_finding(summary(["D10", "D16", "D32"], sweep_rows(
        depth_metrics, {"D10": 0.9, "D16": 0.5, "D32": 0.4}, {"D10": False, "D16": True, "D32": True},
        bars={"D10": 0.12, "D16": 0.49, "D32": 0.8})))
    assert "the bars stop being reconstructed (under 50% of their visible surface on average) at D10, D16" in thin


def test_the_sweep_table_prints_usable_and_reconstructed(depth_metrics):
    table = summary(["4"], sweep_rows(depth_metrics, {"4": 1.3}, {"4": False}))
    lines = photogrammetry.sweep_table("views", table)
    assert any(line.startswith("| 4 | 0% of 2 | 2 of 2 | 1.30 |") for line in lines)


def test_the_sweep_table_splits_fattening_and_gives_the_rebar_to_bar_median(depth_metrics):
    rows = sweep_rows(depth_metrics, {"rusty": 0.4, "bright": 0.4}, {"rusty": True, "bright": True})
    for row, steel, rebar in zip(rows, (0.10, 0.12, 0.30, 0.34), (0.8, 1.0, 1.4, 1.6)):
        row.update(fattened_share=steel + 0.05, fattened_in_air_share=0.05, fattened_in_steel_share=steel,
                   rebar_median_mm=rebar)
    table = summary(["rusty", "bright"], rows)
    text = "\n".join(photogrammetry.sweep_table("steel", table))
    assert "| 16.0% (5.0% / 11.0%) | 0.90 |" in text and "| 37.0% (5.0% / 32.0%) | 1.50 |" in text
    assert "the fattening inside the steel of the reconstructed runs ranges from 11.0% (rusty) to 32.0% (bright)" in text
    rows_before_the_split = sweep_rows(depth_metrics, {"4": 0.4}, {"4": True})
    before = "\n".join(photogrammetry.sweep_table("views", summary(["4"], rows_before_the_split)))
    assert "| 18.1% | 0.91 |" in before, before


def test_the_sweep_table_names_the_worst_seed_and_a_run_without_a_cloud_is_worst(depth_metrics):
    rows = sweep_rows(depth_metrics, {"4": 0.4}, {"4": True}, bars={"4": 0.8})
    rows[1]["completeness_bars"] = 0.61
    assert summary(["4"], rows)[0]["worst"]["seed"] == 1
    assert "| seed 1: 61.0% |" in "\n".join(photogrammetry.sweep_table("views", summary(["4"], rows)))
    failed = sweep_rows(depth_metrics, {"none": None}, {"none": False}, failed=("none",))
    assert "| seed 0: no cloud |" in "\n".join(photogrammetry.sweep_table("ground", summary(["none"], failed + rows)))


def test_the_spacing_rows_keep_the_mat_as_wide_whatever_the_spacing():
    for spacing in ("0.05", "0.1", "0.15", "0.25"):
        arguments = photogrammetry.bars_across(spacing)
        count = int(arguments[1].split("=")[1])
        assert arguments == ["--param", f"bars_x={count}", "--param", f"bars_y={count}"]
        assert abs((count - 1) * float(spacing) - photogrammetry.SWEEP_MAT_M) <= float(spacing) / 2 + 1e-9


# ------------------------------------------------------------------ inspect

@pytest.fixture(scope="module")
def inspected(samples) -> dict:
    """The inspection report and segmentation scores of the real mesh sample."""
    data = ply.read(samples["mesh"] / "points.ply")
    xyz = ply.xyz_of(data)
    design = spec_mod.check(json.loads((samples["mesh"] / "spec.json").read_text()))
    return {"report": inspect(design, xyz).report, "segmentation": inspection.segmentation_ap(data, xyz),
            "points": len(xyz)}


def inspect_row(inspected, mode: str, error_mm: float | None = None, quality=None, usable=True) -> dict:
    report = copy.deepcopy(inspected["report"])
    if error_mm is not None:
        for s in report["spacings"]:
            s["measured_mm"], s["error_mm"] = s["design_mm"] + error_mm, error_mm
    return {"layout": "slab", "mode": mode, "seed": 0, "usable": usable_block(usable), "quality": quality or {},
            "points": inspected["points"], "sample_s": 3.0, "report": report,
            "segmentation": copy.deepcopy(inspected["segmentation"])}


def test_the_real_inspection_report_measures_spacings(inspected):
    assert inspection.spacing_errors([{"report": inspected["report"]}])["n"] > 0


@pytest.mark.parametrize("error_mm, met", [(0.9, "yes"), (1.1, "no")])
def test_inspection_targets_are_judged_on_each_modes_own_rows(inspected, error_mm, met):
    rows = [inspect_row(inspected, "depth", 0.2), inspect_row(inspected, "sfm-mvs", error_mm)]
    report = inspection.inspect_report(rows)
    assert verdict(report, "slab, sfm-mvs: spacing MAE") == met
    assert verdict(report, "slab, depth: spacing MAE") == "yes"


def test_a_mode_that_measured_no_spacing_does_not_meet_the_target(inspected):
    row = inspect_row(inspected, "sfm-mvs")
    for s in row["report"]["spacings"]:
        s["measured_mm"] = s["error_mm"] = None
    report = inspection.inspect_report([row])
    assert verdict(report, "slab, sfm-mvs: spacing MAE") == "no"
    designed = len(row["report"]["spacings"])
    assert f"none measured over 0 of {designed} design spacings" in report
    assert f"has 0 of {designed} spacings measured" in report and f"{designed} of its {designed} design" in report


@pytest.mark.parametrize("bars, everything, relation", [(0.43, 0.82, "less"), (0.9, 0.8, "more")])
def test_the_photogrammetry_finding_follows_the_clouds_coverage(inspected, bars, everything, relation):
    rows = [inspect_row(inspected, "depth", 0.2),
            inspect_row(inspected, "sfm-mvs", 0.5, quality={"completeness_bars": bars, "completeness": everything})]
    report = inspection.inspect_report(rows)
    assert f"cover {bars:.1%} of the visible bar surface and {everything:.1%}" in report
    assert f"keeps {relation} of the bars than of the whole scene" in report


def test_a_failed_sample_is_listed_and_counted(inspected):
    rows = [inspect_row(inspected, "sfm-mvs", 0.5),
            {"layout": "slab", "mode": "sfm-mvs", "seed": 1, "usable": usable_block(False), "quality": {},
             "failed": "SfM made no model from 48 images"}]
    report = inspection.inspect_report(rows)
    assert "- slab, sfm-mvs, seed 1: no cloud (SfM made no model from 48 images)." in report
    assert "| slab | sfm-mvs | 1 of 2 | 1 of 2 |" in report



def test_the_inspection_table_names_each_rows_worst_seed(inspected):
    good, bad = inspect_row(inspected, "sfm-mvs", 0.5), inspect_row(inspected, "sfm-mvs", 1.5)
    good["seed"], bad["seed"] = 20, 21
    bad["segmentation"]["ap50"] = good["segmentation"]["ap50"] - 20
    for s in bad["report"]["spacings"][:2]:
        s["measured_mm"] = s["error_mm"] = None
    report = inspection.inspect_report([good, bad])
    designed = len(bad["report"]["spacings"])
    row = next(line for line in report.splitlines() if line.startswith("| slab | sfm-mvs |"))
    assert row.endswith(f"| AP50 {bad['segmentation']['ap50']:.1f} (seed 21); MAE 1.50 mm (seed 21); "
                        f"{designed - 2} of {designed} spacings (seed 21) |")
    assert f"| {good['segmentation']['ap50'] - 10:.1f} |" in row  # the AP50 column holds the mean
    assert "seeds 20, 21 (no setting of the inspection was chosen on them" in report

# ------------------------------------------------------------------ tradeoffs

@pytest.fixture(scope="module")
def grid(samples, depth_metrics) -> list[dict]:
    """Rows of a small grid, each from run_row on the real depth sample (its measurements included)."""
    sfm = sfm_metrics(depth_metrics)
    runs = [(Run("depth-v24", "reconstruction", "depth", 24), depth_metrics),
            (Run("depth-v48", "reconstruction", "depth", 48), depth_metrics),
            (Run("depth-v48-images", "reconstruction", "depth", 48, images=True),
             changed(depth_metrics, render_seconds={"beauty": 30.0, "data_pass": 1.0})),
            (Run("sfm-mvs-gt-align-auto-v48", "reconstruction", "sfm-mvs", 48), sfm)]
    return [run_row(run, 0, samples["depth"], metrics) for run, metrics in runs]


def with_changes(rows: list[dict], **by_run) -> list[dict]:
    out = copy.deepcopy(rows)
    for r in out:
        r.update(by_run.get(r["id"].replace("-", "_"), {}))
    return out


def tradeoffs(rows) -> str:
    return tradeoff_report.report("test", rows, [], [], STAMP)


def preset_line(report: str, name: str) -> list[str]:
    line = next(l for l in report.splitlines() if l.startswith("|") and f"| {name} |" in l)
    return [c.strip() for c in line.strip().strip("|").split("|")]


def test_each_preset_row_comes_from_a_run_that_does_what_the_preset_does(grid):
    report = tradeoffs(grid)
    fast, balanced, faithful = (preset_line(report, n) for n in ("fast", "balanced", "faithful"))
    assert fast[0] == "depth-v24/0" and fast[5] == "no"
    assert balanced[0] == "depth-v48-images/0" and balanced[5] == "yes"  # it renders its beauty images
    assert balanced[6] == str(next(r for r in grid if r["id"] == "depth-v48-images")["total_s"])
    assert faithful[0] == "sfm-mvs-gt-align-auto-v48/0"
    assert all(line[4] == "160x120" for line in (fast, balanced, faithful))  # the resolution run, not the preset's
    assert "The presets capture at 640x480; this grid ran them at 160x120" in report
    without = tradeoffs([r for r in grid if r["id"] != "depth-v48-images"])
    assert preset_line(without, "balanced")[0] == "-" and "not in this grid" in preset_line(without, "balanced")[6]


def test_recommendations_hold_only_usable_captures(grid):
    none_usable = tradeoffs(with_changes(grid, **{k: {"usable": "no"} for k in
                                                  ("depth_v24", "depth_v48", "depth_v48_images",
                                                   "sfm_mvs_gt_align_auto_v48")}))
    assert "No capture of this grid is usable" in none_usable
    one = with_changes(grid, depth_v24={"usable": "no"}, depth_v48={"usable": "no"},
                       depth_v48_images={"usable": "yes"}, sfm_mvs_gt_align_auto_v48={"usable": "no"})
    assert "- Cheapest usable capture on the front: `depth-v48-images/0`" in tradeoffs(one)


def test_the_mode_comparison_is_computed_from_the_rows(grid):
    rows = with_changes(grid, depth_v24={"total_s": 3.0, "completeness_bars_pct": 50.0, "usable": "yes"},
                        depth_v48={"total_s": 5.0, "completeness_bars_pct": 70.0, "usable": "yes"},
                        depth_v48_images={"total_s": 80.0, "completeness_bars_pct": 70.0, "usable": "yes"},
                        sfm_mvs_gt_align_auto_v48={"total_s": 120.0, "completeness_bars_pct": 30.0, "usable": "no"})
    text = tradeoff_report.mode_comparison(rows)
    assert "the `depth` runs take 3 to 80 s a sample and keep 50 to 70 % of the bars, 3 of 3 usable" in text
    assert "the `sfm-mvs` runs take 120 s a sample and keep 30 % of the bars, 0 of 1 usable" in text
    rows[-1]["completeness_bars_pct"] = 80.0
    assert "keep 80 % of the bars" in tradeoff_report.mode_comparison(rows)


def test_the_report_carries_its_stamp_and_the_level_verdict_follows_the_rows(grid):
    report = tradeoffs(grid)
    assert report.splitlines()[2] == STAMP.line()
    base = with_changes(grid, sfm_mvs_gt_align_auto_v48={"total_s": 100.0, "completeness_bars_pct": 30.0,
                                                         "preset": "draft"})
    sfm = next(r for r in base if r["id"] == "sfm-mvs-gt-align-auto-v48")
    coarse = dict(sfm, run="coarse/0", id="coarse", group="lod", lod="coarse")
    for cost, verdict_text in ((120.0, "lies on"), (90.0, "does not lie on")):
        text = tradeoffs(base + [dict(coarse, total_s=cost, completeness_bars_pct=30.0)])
        assert f"The automatic level (`sfm-mvs-gt-align-auto-v48/0`) {verdict_text} the front" in text


def test_a_sweep_finding_with_one_value_everywhere_says_so(depth_metrics):
    finding = photogrammetry.sweep_finding(summary(["4", "8"], sweep_rows(
        depth_metrics, {"4": 0.5, "8": 0.5}, {"4": True, "8": True})))
    assert "median accuracy of the reconstructed runs is 0.50 mm at every value" in finding


def test_a_photogrammetric_slab_with_every_spacing_measured_says_so(inspected):
    report = inspection.inspect_report([inspect_row(inspected, "sfm-mvs", 0.5)])
    assert "Every design spacing is measured." in report and "are not measured" not in report
