"""The README's "In Blender" story through the real bpy module: a column cage on a slab, one bar edited by
hand, Validate Scene, Sample Cameras, Export Labelled Sample (its modal run driven by timer and Esc
events), the labelled cloud in the viewport; and the same export from a script on the saved scene."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO
from test_blender_ui import ESC, TIMER, send, start_modal, wait_for

SLAB = {"bars_x": 4, "bars_y": 4, "chairs": False, "bow_m": 0.0}


@pytest.fixture
def ui(empty_blend):
    import rebar_synth

    rebar_synth.register()
    yield empty_blend
    rebar_synth.unregister()


def hand_edited_scene(bpy, views=2, lens_mm=None):
    """A column cage on a slab; bar 1001 lowered 5 mm, bar 1004 deleted, bar 1003 duplicated 0.5 m up; cameras."""
    assert bpy.ops.rebar_synth.add_generator(kind="slab") == {"FINISHED"}
    slab = bpy.context.active_object
    for name, value in SLAB.items():
        setattr(slab.rebar_generator, name, value)
    bpy.context.scene.cursor.location = (0.0, 0.0, 0.1)  # on the slab's top layer
    assert bpy.ops.rebar_synth.add_generator(kind="column", shape="rectangular") == {"FINISHED"}
    column = bpy.context.active_object
    column.rebar_generator.height_m = 0.4
    bars = bpy.data.objects
    bars["Bar 01001"].location.z -= 0.005  # raised, it would cut the top layer it touches
    bpy.data.objects.remove(bars["Bar 01004"])
    copy = bars["Bar 01003"].copy()
    copy.data = bars["Bar 01003"].data.copy()
    copy.location.z += 0.5
    bars["Bar 01003"].users_collection[0].objects.link(copy)
    capture = bpy.context.scene.rebar_synth.capture
    capture.views, capture.resolution_x, capture.resolution_y = views, 64, 48
    capture.views_auto = False  # the count asked for, not as many as cover the mat
    assert bpy.ops.rebar_synth.validate_scene() == {"FINISHED"}
    assert bpy.ops.rebar_synth.sample_cameras() == {"FINISHED"}
    if lens_mm:
        for camera in (o for o in bpy.context.scene.objects if o.type == "CAMERA"):
            camera.data.lens = lens_mm
    return slab, column, copy


def spec_ids(bpy):
    from rebar_synth.scene import read_back

    return {bar["id"] for bar in read_back.scene_spec(bpy.context.scene)["bars"]}


def run_to_the_end(bpy, operator, timeout_s=300):
    operator.child.process.wait(timeout=timeout_s)
    assert send(bpy, operator, TIMER) == {"FINISHED"}, operator.child.last_error_line()


def test_export_of_a_hand_edited_scene_labels_the_edited_bars_and_shows_the_cloud(ui, tmp_path):
    bpy = ui
    from rebar_synth.formats import ply
    from rebar_synth.scene import read_back
    from rebar_synth.scene.labelled_cloud import MAX_POINTS, OBJECT_NAME

    _, _, copy = hand_edited_scene(bpy)
    ids = spec_ids(bpy)
    raised = next(b for b in read_back.scene_spec(bpy.context.scene)["bars"] if b["id"] == 1001)
    settings = bpy.context.scene.rebar_synth.export
    settings.mode, settings.out_dir = "mesh", str(tmp_path / "sample")
    operator = start_modal(bpy, "rebar_synth.export_labelled_sample")
    wait_for(operator.child.progress_file.is_file, 60, "progress file")
    assert send(bpy, operator, TIMER) == {"RUNNING_MODAL"}
    assert settings.status.endswith("%)"), settings.status
    settings.out_dir = str(tmp_path / "next")  # the next export's folder, chosen while this one runs
    run_to_the_end(bpy, operator)

    points = ply.read(tmp_path / "sample" / "points.ply")
    labelled = set(np.unique(points["instance"])) - {0}
    assert labelled == ids and 1004 not in labelled and copy["rebar_id"] in labelled
    on_raised = points[points["instance"] == 1001]
    centre_z = raised["centerline_m"][0][2]  # 5 mm below where the slab rule put it
    assert np.abs(on_raised["z"] - centre_z).max() < 12.7e-3 / 2 + 1e-3
    assert json.loads((tmp_path / "sample" / "spec.json").read_text())["capture"]["cameras"] == "given"
    cloud = bpy.data.objects[OBJECT_NAME].data
    assert {"instance", "semantic", "distance"} <= set(cloud.attributes.keys())
    assert cloud.color_attributes.active_color.name == "instance_colour"
    assert len(cloud.vertices) == min(len(points), MAX_POINTS)  # a viewport's share of a big cloud
    metrics = json.loads((tmp_path / "sample" / "metrics.json").read_text())
    assert settings.status == f"{len(points):,} points, {metrics['labels']['instances']} bars, " \
                              "bar completeness 100% (true surfaces)"


def test_export_in_depth_mode_renders_with_each_cameras_own_lens(ui, tmp_path):
    bpy = ui
    import cv2

    hand_edited_scene(bpy, views=2, lens_mm=30.0)
    settings = bpy.context.scene.rebar_synth.export
    settings.mode, settings.out_dir = "depth", str(tmp_path / "sample")
    run_to_the_end(bpy, start_modal(bpy, "rebar_synth.export_labelled_sample"))
    from rebar_synth.capture import camera_files

    intrinsics, poses, _ = camera_files.read_cameras_json(tmp_path / "sample" / "cameras.json")
    assert (intrinsics.width, intrinsics.height) == (64, 48)
    assert intrinsics.fx == pytest.approx(30.0 / 36.0 * 64)  # the cameras' 30 mm lens, not the phone's
    scene_cameras = sorted((o for o in bpy.context.scene.objects if o.type == "CAMERA"), key=lambda o: o.name)
    for pose, camera in zip(poses, scene_cameras):
        assert np.allclose(pose[:3, 3], camera.matrix_world.translation, atol=1e-9)
    seen = set()
    for mask in (tmp_path / "sample" / "masks").iterdir():
        seen |= set(np.unique(cv2.imread(str(mask), cv2.IMREAD_UNCHANGED)).tolist()) - {0}
    assert seen and seen <= spec_ids(bpy) and 1004 not in seen


def test_esc_cancels_the_export_and_nothing_is_written(ui, tmp_path):
    bpy = ui
    from rebar_synth.operators import background

    hand_edited_scene(bpy)
    settings = bpy.context.scene.rebar_synth.export
    settings.mode, settings.out_dir = "depth", str(tmp_path / "sample")
    operator = start_modal(bpy, "rebar_synth.export_labelled_sample")
    wait_for(operator.child.progress_file.is_file, 60, "progress file")
    assert send(bpy, operator, ESC) == {"RUNNING_MODAL"}
    assert settings.status.startswith("cancelling")
    operator.child.process.wait(timeout=60)
    assert send(bpy, operator, TIMER) == {"CANCELLED"}
    assert settings.status == "cancelled: nothing was written"
    assert not (tmp_path / "sample").exists() and not background.is_running("export")


def test_an_invalid_scene_is_not_exported_and_says_why(ui, tmp_path):
    bpy = ui
    hand_edited_scene(bpy)
    bpy.data.objects["Bar 01005"].location.z -= 0.012  # through the bottom layer
    settings = bpy.context.scene.rebar_synth.export
    settings.out_dir = str(tmp_path / "sample")
    with pytest.raises(RuntimeError, match="interpenetrate"):
        bpy.ops.rebar_synth.export_labelled_sample()
    assert settings.status.startswith("Error: scene: 'Bar 0100") and "'Bar 01005' (id 1005)" in settings.status


def test_a_saved_hand_edited_scene_exports_from_the_script(ui, tmp_path):
    bpy = ui
    from rebar_synth.formats import ply

    hand_edited_scene(bpy)
    ids = spec_ids(bpy)
    blend = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    out = tmp_path / "sample"
    command = [sys.executable, str(REPO / "scripts" / "blender_entry.py"), "--", "export", "--blend", str(blend),
               "--out", str(out), "--mode", "mesh"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    points = ply.read(out / "points.ply")
    assert set(np.unique(points["instance"])) - {0} == ids
    assert result.stdout.strip().endswith(f"{len(ids)} bars")
    assert {p.name for p in out.iterdir()} >= {"spec.json", "cameras.json", "colmap", "points.ply", "gt_points.ply",
                                               "metrics.json"}
    missing = subprocess.run([*command[:5], str(tmp_path / "none.blend"), *command[6:]], capture_output=True,
                             text=True, timeout=120)
    assert missing.returncode == 2 and missing.stderr.strip() == f"error: --blend: no such file '{tmp_path / 'none.blend'}'"


# What `blender --background scene.blend --python scripts/blender_entry.py -- export --out DIR` does, with the
# bpy module in place of the Blender binary (none is on the test machine): open the file, then run the script
# as Blender runs it, with Blender's own argv (everything after "--" is the script's).
AS_BLENDER_RUNS_IT = """
import runpy, sys
import bpy
blend, script, out = sys.argv[1:4]
bpy.ops.wm.open_mainfile(filepath=blend)
sys.argv = ["blender", "--background", blend, "--python", script, "--", "export", "--out", out]
runpy.run_path(script, run_name="__main__")
"""


def test_blender_background_with_the_entry_script_exports_the_saved_hand_edited_scene(ui, tmp_path):
    bpy = ui
    from rebar_synth.formats import ply

    _, _, copy = hand_edited_scene(bpy)
    ids, copy_id = spec_ids(bpy), copy["rebar_id"]
    lowered = next(b for b in json.loads(json.dumps(read_spec(bpy)))["bars"] if b["id"] == 1001)
    blend = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    out = tmp_path / "sample"
    result = subprocess.run([sys.executable, "-c", AS_BLENDER_RUNS_IT, str(blend),
                             str(REPO / "scripts" / "blender_entry.py"), str(out)],
                            capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    written = json.loads((out / "spec.json").read_text())
    assert {bar["id"] for bar in written["bars"]} == ids and 1004 not in ids and copy_id in ids
    assert next(b for b in written["bars"] if b["id"] == 1001)["centerline_m"] == lowered["centerline_m"]
    assert written["capture"]["mode"] == "depth"  # the default mode of `export`
    labelled = set(np.unique(ply.read(out / "points.ply")["instance"]).tolist()) - {0}
    assert labelled and labelled <= ids and {1001, copy_id} <= labelled  # the edited bars, as seen
    assert result.stdout.strip().endswith(f"{len(labelled)} bars")


def read_spec(bpy):
    from rebar_synth.scene import read_back

    return read_back.scene_spec(bpy.context.scene)


def mixed_cameras(bpy):
    """The hand-edited scene's two cameras made different: View 0001 a 40 mm lens at its own 160x120."""
    hand_edited_scene(bpy, views=2)
    bpy.data.objects["View 0001"].data.lens = 40.0
    bpy.data.objects["View 0001"]["rebar_resolution"] = [160, 120]
    return [bpy.data.objects["View 0000"], bpy.data.objects["View 0001"]]


def fx_of(camera, width):
    """The focal length in pixels of a Blender camera (horizontal sensor fit) rendered ``width`` wide."""
    assert camera.data.sensor_fit in ("AUTO", "HORIZONTAL")
    return camera.data.lens / camera.data.sensor_width * width


def test_export_in_depth_mode_renders_each_camera_with_its_own_lens_and_resolution(ui, tmp_path):
    bpy = ui
    import cv2
    from pycocotools.coco import COCO

    from rebar_synth.capture import camera_files, cameras as cam
    from rebar_synth.formats import ply

    cameras = mixed_cameras(bpy)
    sizes = [(64, 48), (160, 120)]
    settings = bpy.context.scene.rebar_synth.export
    settings.mode, settings.out_dir = "depth", str(tmp_path / "sample")
    run_to_the_end(bpy, start_modal(bpy, "rebar_synth.export_labelled_sample"))
    sample = tmp_path / "sample"

    models, poses, _ = camera_files.read_views(sample / "cameras.json")
    assert "intrinsics" not in json.loads((sample / "cameras.json").read_text())  # no one model for all frames
    for model, camera, (width, height) in zip(models, cameras, sizes):
        assert (model.width, model.height) == (width, height)
        assert model.fx == pytest.approx(fx_of(camera, width)) and model.fy == model.fx
        assert (model.cx, model.cy) == (width / 2, height / 2)
    assert models[1].fx == pytest.approx(40.0 / 36.0 * 160)
    import pycolmap

    colmap = pycolmap.Reconstruction()
    colmap.read_text(str(sample / "colmap"))  # one camera per lens, each image on its own
    assert colmap.num_cameras() == 2
    for image in colmap.images.values():
        k = int(Path(image.name).stem)
        camera = colmap.cameras[image.camera_id]
        assert (camera.width, camera.height) == sizes[k] and camera.focal_length_x == pytest.approx(models[k].fx)

    api = COCO(str(sample / "coco.json"))
    for k, (width, height) in enumerate(sizes):
        image = api.imgs[k + 1]
        assert (image["width"], image["height"]) == (width, height)
        mask = cv2.imread(str(sample / image["mask"]), cv2.IMREAD_UNCHANGED)
        assert mask.shape == (height, width)
        for ann in api.imgToAnns[k + 1]:
            assert api.annToMask(ann).shape == (height, width)

    # The labelled points land on their own bar in the view that saw them, through that view's own lens.
    points = ply.read(sample / "points.ply")
    on_bars = points[points["instance"] > 0]
    xyz = np.column_stack([on_bars["x"], on_bars["y"], on_bars["z"]]).astype(float)

    def agreement(k, model):  # the share of points inside the view whose bar is in the mask within a pixel
        mask = cv2.imread(str(sample / api.imgs[k + 1]["mask"]), cv2.IMREAD_UNCHANGED)
        pixels, depth = cam.project(xyz, poses[k], model)
        inside = (depth > 0) & np.all((pixels >= 0) & (pixels < [model.width, model.height]), axis=1)
        u, v = pixels[inside].astype(int).T
        near = [mask[np.clip(v + dv, 0, model.height - 1), np.clip(u + du, 0, model.width - 1)]
                for dv in (-1, 0, 1) for du in (-1, 0, 1)]
        return (np.array(near) == on_bars["instance"][inside]).any(axis=0).mean()

    def lens_of(k, other):  # view k's size with the other view's lens
        fx = models[other].fx * models[k].width / models[other].width
        return cam.Intrinsics(models[k].width, models[k].height, fx, fx, models[k].cx, models[k].cy)

    own = [agreement(k, models[k]) for k in range(2)]
    swapped = [agreement(k, lens_of(k, 1 - k)) for k in range(2)]
    assert min(own) > 0.85 and max(swapped) < 0.4, (own, swapped)  # measured: 0.89, 1.00; the other's lens 0.29, 0.24
    assert set(np.unique(points["instance"])) - {0} <= spec_ids(bpy)


def test_sfm_mvs_takes_cameras_that_differ_in_the_estimate_and_the_export_check(ui):
    """SfM + MVS gives each camera model its own SfM camera and each view its own dense stereo
    (tests/test_sfm_mvs_mixed_cameras.py runs it): the panel estimates it as the other modes."""
    bpy = ui
    from rebar_synth.panels.export import estimate_line
    from rebar_synth.pipeline.capture_plan import check_camera_models
    from rebar_synth.scene import read_back

    mixed_cameras(bpy)
    bpy.context.scene.rebar_synth.export.mode = "sfm-mvs"
    assert estimate_line(bpy.context.scene).startswith("2 views at 64x48 and 160x120: about ")
    intrinsics, _, names = read_back.scene_cameras(bpy.context.scene)
    assert len(set(intrinsics)) == 2
    check_camera_models(intrinsics, names)  # what the export checks before its background run
