"""Segmentation, inspection against the design, tracking and their command line, on real samples.

The samples are `mesh` mode (exact surface sampling, no render), so each runs in seconds; the
photogrammetric numbers are in BENCHMARKS.md (bench --suite inspect).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import run_cli
from rebar_synth.model import defects, layouts
from rebar_synth.inspection import instance_metrics, segment
from rebar_synth.formats import ply
from rebar_synth.model.spec import dumps

SLAB = ["--layout", "slab", "--seed", "3", "--mode", "mesh", "--param", "bars_x=6", "--param", "bars_y=6",
        "--param", "spacing_x_m=0.15", "--param", "spacing_y_m=0.15", "--param", "chairs=false"]
COLUMN = ["--layout", "column", "--seed", "3", "--mode", "mesh", "--param", "height_m=1.0"]
SLAB_DEFECTS = [{"type": "shift", "bar": 3, "by_m": 0.04}, {"type": "diameter", "bar": 5},
                {"type": "missing", "bar": 10}]


@pytest.fixture(scope="module")
def slab_with_defects(tmp_path_factory):
    out = tmp_path_factory.mktemp("slab") / "sample"
    result = run_cli("sample", *SLAB, "--defects", json.dumps(SLAB_DEFECTS), "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def column_checkpoints(tmp_path_factory):
    """Checkpoint 1: the top tie 60 mm down (the inspection paper's defect); checkpoint 2: fixed."""
    root = tmp_path_factory.mktemp("column")
    for name, extra in (("checkpoint1", ["--defects", '[{"type": "tie"}]']), ("checkpoint2", [])):
        result = run_cli("sample", *COLUMN, *extra, "--out", str(root / name))
        assert result.returncode == 0, result.stderr
    return root


def _xyz(path):
    data = ply.read(path / "points.ply")
    return data, np.column_stack([data["x"], data["y"], data["z"]]).astype(float)


def test_baseline_segmenter_reaches_ap50_95_on_a_mesh_slab(tmp_path):
    out = tmp_path / "slab"
    assert run_cli("sample", "--layout", "slab", "--seed", "0", "--mode", "mesh", "--out", str(out)).returncode == 0
    data, xyz = _xyz(out)
    result = segment.segment(xyz)
    scores = np.array([result.scores.get(int(i), 0.0) for i in result.instance])
    prediction = instance_metrics.prediction_from_instances(result.instance, scores=scores)
    metrics = instance_metrics.evaluate(data["instance"], data["semantic"], prediction, instance_metrics.PRODUCT_CLASSES)
    assert metrics["all"]["ap50"] >= 95.0, metrics["all"]
    assert metrics["all"]["recall50"] >= 95.0


def test_segment_and_evaluate_commands_agree_with_the_library(tmp_path, slab_with_defects):
    pred = tmp_path / "pred.npz"
    result = run_cli("segment", "--sample", str(slab_with_defects), "--out", str(pred))
    assert result.returncode == 0, result.stderr
    saved = np.load(pred)
    assert set(saved.files) == {"instance", "line", "score_ids", "score_values"}
    metrics_file = tmp_path / "metrics.json"
    result = run_cli("evaluate", "--sample", str(slab_with_defects), "--pred", str(pred), "--out", str(metrics_file))
    assert result.returncode == 0, result.stderr
    metrics = json.loads(metrics_file.read_text())
    assert metrics["all"]["ap50"] >= 95.0
    assert "ap_coco" in result.stdout and "ap_scannet" in result.stdout


def test_defects_are_recorded_and_the_design_is_written_beside_them(slab_with_defects):
    built = json.loads((slab_with_defects / "spec.json").read_text())
    design = json.loads((slab_with_defects / "design.json").read_text())
    assert [d["type"] for d in built["defects"]] == ["shift", "diameter", "missing"]
    assert design["defects"] == [] and len(design["bars"]) == len(built["bars"]) + 1
    undone = defects.design_of(built)
    assert [b["id"] for b in undone["bars"]] == [b["id"] for b in design["bars"]]
    for ours, written in zip(undone["bars"], design["bars"]):
        assert ours["designation"] == written["designation"]
        np.testing.assert_allclose(ours["centerline_m"], written["centerline_m"], atol=2e-9)  # files round to 1e-9


def test_report_flags_exactly_the_injected_bars_and_spacings(tmp_path, slab_with_defects):
    out = tmp_path / "report"
    result = run_cli("inspect", "--design", str(slab_with_defects / "design.json"), "--scan",
                     str(slab_with_defects), "--out", str(out))
    assert result.returncode == 0, result.stderr
    report = json.loads((out / "report.json").read_text())
    # bar 3 moved 40 mm towards bar 2: both of its spacings; bar 5 one size smaller; bar 10 left out
    assert sorted(i["key"] for i in report["issues"]) == ["diameter:5", "missing:10", "spacing:2-3", "spacing:3-4"]
    within = [s["error_mm"] for s in report["spacings"] if s["status"] == "ok"]
    assert len(within) >= 6 and max(abs(e) for e in within) < 2.0  # mesh points: the measurement is exact
    assert (out / "plan.png").stat().st_size > 10_000
    status = np.load(out / "point_status.npy")
    data, _ = _xyz(slab_with_defects)
    assert len(status) == len(data)
    assert (status[data["instance"] == 5] == 2).mean() > 0.8  # the wrong-diameter bar's points: an issue
    assert (status[data["instance"] == 1] == 1).mean() > 0.8


def test_tracking_reports_the_checkpoint_1_tie_resolved_at_checkpoint_2(tmp_path, column_checkpoints):
    design = column_checkpoints / "checkpoint1" / "design.json"
    for name in ("checkpoint1", "checkpoint2"):
        result = run_cli("inspect", "--design", str(design), "--scan", str(column_checkpoints / name),
                         "--out", str(tmp_path / name))
        assert result.returncode == 0, result.stderr
    first = json.loads((tmp_path / "checkpoint1" / "report.json").read_text())
    displaced = json.loads((column_checkpoints / "checkpoint1" / "spec.json").read_text())["defects"][0]["bar"]
    assert [i["kind"] for i in first["issues"]] == ["tie_spacing"]
    assert displaced in first["issues"][0]["bars"]
    result = run_cli("track", "--reports", str(tmp_path / "checkpoint1"), str(tmp_path / "checkpoint2"),
                     "--out", str(tmp_path / "track.json"))
    assert result.returncode == 0, result.stderr
    step = json.loads((tmp_path / "track.json").read_text())["steps"][0]
    assert step["resolved"] == [first["issues"][0]["key"]] and step["new"] == [] and step["persisting"] == []
    assert step["not_checked"] == []
    # A visit whose scan did not measure that spacing (the tie out of view) cannot say it was fixed.
    unseen = json.loads((tmp_path / "checkpoint2" / "report.json").read_text())
    for item in unseen["spacings"]:
        if item["bars"] == first["issues"][0]["bars"]:
            item.update(measured_mm=None, error_mm=None, status="not_measured")
    (tmp_path / "unseen").mkdir()
    (tmp_path / "unseen" / "report.json").write_text(json.dumps(unseen))
    result = run_cli("track", "--reports", str(tmp_path / "checkpoint1"), str(tmp_path / "unseen"),
                     "--out", str(tmp_path / "track_unseen.json"))
    assert result.returncode == 0 and "1 not checked" in result.stdout, result.stdout + result.stderr
    tracked = json.loads((tmp_path / "track_unseen.json").read_text())
    assert tracked["steps"][0]["not_checked"] == [first["issues"][0]["key"]] and tracked["steps"][0]["resolved"] == []
    assert tracked["issues"][0]["states"] == ["open", "not_checked"]


def test_a_scan_outside_the_design_frame_is_registered_first(tmp_path, slab_with_defects):
    from rebar_synth.inspection import design_check as inspection

    design = json.loads((slab_with_defects / "design.json").read_text())
    _, xyz = _xyz(slab_with_defects)
    angle = np.radians(20)
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    moved = xyz @ rotation.T + [0.3, -0.2, 0.05]
    report = inspection.inspect(design, moved).report
    registration = report["registration"]
    assert registration["registered"] and registration["fine_rmse_mm"] < registration["coarse_rmse_mm"]
    back = np.array(registration["scan_to_design"])
    np.testing.assert_allclose(moved @ back[:, :3].T + back[:, 3], xyz, atol=0.002)
    assert sorted(i["key"] for i in report["issues"]) == ["diameter:5", "missing:10", "spacing:2-3", "spacing:3-4"]


def test_an_ifc_design_inspects_like_the_spec(tmp_path, slab_with_defects):
    ifc = tmp_path / "design.ifc"
    assert run_cli("export-ifc", "--spec", str(slab_with_defects / "design.json"), "--out", str(ifc)).returncode == 0
    result = run_cli("inspect", "--design", str(ifc), "--scan", str(slab_with_defects), "--out", str(tmp_path / "r"))
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "r" / "report.json").read_text())
    assert sorted(i["key"] for i in report["issues"]) == ["diameter:5", "missing:10", "spacing:2-3", "spacing:3-4"]


@pytest.mark.parametrize("case, message", [
    ("ifc_without_bars", "holds no IfcReinforcingBar"),
    ("scan_without_points", "holds no points.ply"),
    ("design_in_mm", "units: 'mm' is not allowed"),
    ("unknown_defect", "'bend' is not a defect"),
    ("unknown_size", "--diameters: 'D99' is not a known bar size; allowed: auto, cns, astm or designations"),
])
def test_bad_input_gives_one_clear_line(tmp_path, slab_with_defects, case, message):
    import ifcopenshell

    design = slab_with_defects / "design.json"
    scan = slab_with_defects
    command = "inspect"
    if case == "ifc_without_bars":
        design = tmp_path / "empty.ifc"
        model = ifcopenshell.file(schema="IFC4")
        model.createIfcProject(ifcopenshell.guid.new(), Name="empty")
        model.write(str(design))
    elif case == "scan_without_points":
        scan = tmp_path / "no_points"
        scan.mkdir()
    elif case == "design_in_mm":
        document = json.loads(design.read_text())
        document["units"] = "mm"
        design = tmp_path / "mm.json"
        design.write_text(json.dumps(document))
    if case == "unknown_defect":
        args = ["generate", "--layout", "slab", "--no-blend", "--defects", '[{"type": "bend"}]']
    else:
        args = [command, "--design", str(design), "--scan", str(scan)]
    if case == "unknown_size":
        args += ["--diameters", "D10,D99"]
    out = tmp_path / "out"
    result = run_cli(*args, "--out", str(out))
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and message in result.stderr and "Traceback" not in result.stderr
    assert not out.exists()


def test_a_scan_with_too_little_steel_to_register_is_unusable_not_a_mistake(tmp_path, slab_with_defects):
    """--register always on the ground and 60 scattered bar points: a data outcome, one line and exit 3."""
    data = ply.read(slab_with_defects / "points.ply")
    bars = np.flatnonzero(data["instance"] > 0)
    keep = np.sort(np.r_[np.flatnonzero(data["instance"] == 0), bars[::len(bars) // 60][:60]])
    scan = tmp_path / "barely_any_steel.ply"
    ply.write(scan, data[keep])
    out = tmp_path / "report"
    result = run_cli("inspect", "--design", str(slab_with_defects / "design.json"), "--scan", str(scan),
                     "--register", "always", "--out", str(out))
    assert result.returncode == 3, result.stderr
    assert result.stderr.startswith("unusable: the scan holds 0 rebar points") and result.stderr.count("\n") == 1
    assert "too few to register it to the design (--register always needs 100)" in result.stderr
    assert not out.exists()


def test_random_defects_give_one_of_each_kind_and_replay():
    design = layouts.make_spec("column", 1)
    first, again = defects.apply(design, [{"type": "random"}]), defects.apply(design, [{"type": "random"}])
    assert [d["type"] for d in first["defects"]] == list(defects.KINDS)
    assert dumps(first) == dumps(again)
    assert len({d["bar"] for d in first["defects"]}) == 4


def test_the_inspect_panel_runs_inspect_and_colours_the_scan(empty_blend, tmp_path, slab_with_defects):
    import subprocess

    import rebar_synth
    from rebar_synth.operators.inspect import inspect_command
    from rebar_synth.scene.inspection_view import OBJECT_NAME, STATUS_COLOURS, show_report

    bpy = empty_blend
    rebar_synth.register()
    try:
        settings = bpy.context.scene.rebar_synth.inspect
        settings.design_path = str(slab_with_defects / "design.json")
        settings.scan_path = str(slab_with_defects)
        settings.report_dir = str(tmp_path / "report")
        progress = tmp_path / "progress.json"
        settings.silhouettes = False
        assert inspect_command(settings, progress)[-2:] == ["--silhouettes", "off"]
        settings.silhouettes = True  # a mesh sample keeps no sparse model: the cloud sizes its bars either way
        command = inspect_command(settings, progress)
        run = subprocess.run(command, capture_output=True, text=True, timeout=600)
        assert run.returncode == 0, run.stderr
        assert json.loads(progress.read_text())["stage"] == "report"
        assert len(show_report(tmp_path / "report", slab_with_defects)["issues"]) == 4
        mesh = bpy.data.objects[OBJECT_NAME].data
        colours = np.empty(len(mesh.vertices) * 4, np.float32)
        mesh.color_attributes["status"].data.foreach_get("color", colours)
        found = {tuple(c) for c in np.round(colours.reshape(-1, 4), 3)}
        assert tuple(np.round(STATUS_COLOURS[2], 3)) in found and tuple(np.round(STATUS_COLOURS[1], 3)) in found
    finally:
        rebar_synth.unregister()
