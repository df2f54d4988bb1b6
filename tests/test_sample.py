"""One labelled sample end to end on real Blender renders: files, poses, masks, labels, determinism."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from conftest import run_cli
from rebar_synth.capture import camera_files, cameras as cam
from rebar_synth.formats import ply
from rebar_synth.model import spec as spec_mod
from rebar_synth.truth.ground_truth import BarDistance

TINY = ["--layout", "slab", "--param", "bars_x=3", "--param", "bars_y=3", "--param", "chairs=false",
        "--views", "8", "--resolution", "320x240", "--preset", "draft", "--distance", "0.45-0.55"]


@pytest.fixture(scope="module")
def depth_sample(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("depth") / "sample"
    result = run_cli("sample", *TINY, "--seed", "1", "--mode", "depth", "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out


def _mask(path: Path) -> np.ndarray:
    import cv2

    mask = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert mask.dtype == np.uint16
    return mask


def test_a_sample_has_every_file(depth_sample):
    names = {p.name for p in depth_sample.iterdir()}
    assert names == {"spec.json", "images", "masks", "cameras.json", "colmap", "gt_points.ply", "points.ply",
                     "metrics.json", "coco.json"}
    assert sorted(p.name for p in (depth_sample / "images").iterdir()) == [f"{k:04d}.png" for k in range(8)]
    assert sorted(p.name for p in (depth_sample / "masks").iterdir()) == [f"{k:04d}.png" for k in range(8)]
    assert {p.name for p in (depth_sample / "colmap").iterdir()} == {"cameras.txt", "images.txt", "points3D.txt"}
    points = ply.read(depth_sample / "points.ply")
    assert points.dtype == ply.POINT_DTYPE  # x y z float32, rgb uchar, instance, semantic int32, distance float32
    metrics = json.loads((depth_sample / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["seed"] == 1 and metrics["points"] == len(points)
    assert {"cameras", "render", "reconstruction", "labels"} <= set(metrics["stages"])
    assert all(s["seconds"] >= 0 and s["peak_rss_mb"] > 0 for s in metrics["stages"].values())
    import bpy

    assert metrics["software"]["blender"] == bpy.app.version_string
    coco = json.loads((depth_sample / "coco.json").read_text())
    assert len(coco["images"]) == 8 and coco["annotations"]
    assert {a["bar_id"] for a in coco["annotations"]} <= {b["id"] for b in json.loads(
        (depth_sample / "spec.json").read_text())["bars"]}


def test_true_points_projected_with_the_saved_poses_land_on_their_bar_in_the_mask(depth_sample):
    """Both conventions: OpenCV matrices through the pinhole model, Blender matrices through -z forward."""
    spec = json.loads((depth_sample / "spec.json").read_text())
    intrinsics, poses, _ = camera_files.read_cameras_json(depth_sample / "cameras.json")
    frames = json.loads((depth_sample / "cameras.json").read_text())["frames"]
    truth = ply.read(depth_sample / "gt_points.ply")
    top = truth["semantic"] == 3  # the upper layer: nothing hides it from cameras above
    points = np.stack([truth["x"], truth["y"], truth["z"]], axis=1)[top].astype(float)
    ids = truth["instance"][top]
    hits = []
    for k, (pose, frame) in enumerate(zip(poses, frames)):
        mask = _mask(depth_sample / "masks" / f"{k:04d}.png")
        facing = _facing(points, spec, ids, pose[:3, 3])
        uv, z = cam.project(points[facing], pose, intrinsics)
        blender = np.array(frame["camera_to_world_blender"])
        local = (points[facing] - blender[:3, 3]) @ blender[:3, :3]
        uv_b = np.stack([intrinsics.fx * local[:, 0] / -local[:, 2] + intrinsics.cx,
                         intrinsics.cy - intrinsics.fy * local[:, 1] / -local[:, 2]], axis=1)
        assert np.allclose(uv, uv_b, atol=1e-6)
        inside = (z > 0) & (uv[:, 0] >= 1) & (uv[:, 0] < intrinsics.width - 1) & (uv[:, 1] >= 1) & \
            (uv[:, 1] < intrinsics.height - 1)
        pix = np.floor(uv[inside]).astype(int)
        hits.append(mask[pix[:, 1], pix[:, 0]] == ids[facing][inside])
    assert np.concatenate(hits).mean() >= 0.95


def _facing(points, spec, ids, centre):
    """Points on the middle of the side of their bar that faces the camera, away from its silhouette."""
    bars = {b.id: b for b in spec_mod.bar_models(spec)}
    out = np.zeros(len(points), dtype=bool)
    for bar_id in np.unique(ids):
        sel = ids == bar_id
        line = bars[bar_id].pieces[0]
        w = points[sel] - line.start
        normal = w - np.outer(w @ line.direction, line.direction)
        out[sel] = np.einsum("ij,ij->i", normal, centre - points[sel]) > 0.8 * np.linalg.norm(normal, axis=1) * \
            np.linalg.norm(centre - points[sel], axis=1)
    return out


def test_labels_are_analytic_and_agree_with_the_papers_nearest_neighbour_labels(depth_sample):
    metrics = json.loads((depth_sample / "metrics.json").read_text())
    assert metrics["label_agreement_nearest_neighbour"] >= 0.99
    spec = json.loads((depth_sample / "spec.json").read_text())
    points = ply.read(depth_sample / "points.ply")
    xyz = np.stack([points["x"], points["y"], points["z"]], axis=1).astype(float)
    distance = BarDistance(spec_mod.bar_models(spec))
    near = np.nonzero(points["distance"] < metrics["label_threshold_m"] + 0.01)[0][:5000]  # the exact zone
    ids, exact = distance.query_exhaustive(xyz[near])
    assert np.allclose(points["distance"][near], exact, atol=1e-6)  # float32 storage
    rebar = points["instance"][near] > 0
    assert np.array_equal(points["instance"][near][rebar], ids[rebar])
    assert (points["instance"][points["distance"] > metrics["label_threshold_m"]] == 0).all()


def test_depth_mode_has_no_points_where_no_camera_looks(depth_sample):
    """Every point on a bar is on that bar's pixels in at least one view's mask."""
    intrinsics, poses, _ = camera_files.read_cameras_json(depth_sample / "cameras.json")
    points = ply.read(depth_sample / "points.ply")
    on_bar = points["instance"] > 0
    xyz = np.stack([points["x"], points["y"], points["z"]], axis=1)[on_bar].astype(float)
    ids = points["instance"][on_bar]
    seen = np.zeros(len(xyz), dtype=bool)
    for k, pose in enumerate(poses):
        mask = _mask(depth_sample / "masks" / f"{k:04d}.png")
        uv, z = cam.project(xyz, pose, intrinsics)
        inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < intrinsics.width) & (uv[:, 1] >= 0) & (uv[:, 1] < intrinsics.height)
        pix = np.floor(uv[inside]).astype(int)
        seen[np.nonzero(inside)[0]] |= mask[pix[:, 1], pix[:, 0]] == ids[inside]
    assert seen.mean() >= 0.99
    metrics = json.loads((depth_sample / "metrics.json").read_text())
    assert metrics["depth_model"]["sigma_at_1m"] > 0


def test_the_same_seed_gives_the_same_sample(tmp_path):
    small = [a if a != "320x240" else "160x120" for a in TINY]
    for name in ("a", "b"):
        assert run_cli("sample", *small, "--seed", "4", "--views", "4", "--mode", "depth",
                       "--out", str(tmp_path / name)).returncode == 0
    for relative in ("spec.json", "cameras.json", "points.ply", "gt_points.ply", "masks/0000.png", "images/0003.png",
                     "coco.json", "colmap/images.txt"):
        assert (tmp_path / "a" / relative).read_bytes() == (tmp_path / "b" / relative).read_bytes(), relative


def test_mesh_mode_samples_every_true_surface_without_rendering(tmp_path):
    result = run_cli("sample", *TINY, "--mode", "mesh", "--out", str(tmp_path / "m"))
    assert result.returncode == 0, result.stderr
    assert not (tmp_path / "m" / "images").exists()
    points = ply.read(tmp_path / "m" / "points.ply")
    spec = json.loads((tmp_path / "m" / "spec.json").read_text())
    assert set(np.unique(points["instance"])) == {0} | {b["id"] for b in spec["bars"]}
    assert np.abs(points["distance"][points["instance"] > 0]).max() < 1e-6
    assert (points["semantic"][points["instance"] == 0] == 1).all()  # the rest is ground
    usable = json.loads((tmp_path / "m" / "metrics.json").read_text())["usable"]
    assert usable == {"ok": True, "failures": [], "completeness_bars": 1.0, "camera_rmse_mm": 0.0,
                      "bars_seen": len(spec["bars"]), "bars_missing": []}  # the true surface: complete by construction


def test_a_depth_sample_is_judged_usable_on_what_its_cameras_saw(depth_sample):
    metrics = json.loads((depth_sample / "metrics.json").read_text())
    spec = json.loads((depth_sample / "spec.json").read_text())
    usable = metrics["usable"]
    # Measured 0.899 on this scene: 8 views at 320x240 see the upper faces of all six bars.
    assert metrics["quality"]["completeness_bars"] == pytest.approx(0.90, abs=0.03)
    assert usable["completeness_bars"] == metrics["quality"]["completeness_bars"]
    assert usable["ok"] and usable["failures"] == [] and usable["camera_rmse_mm"] == 0.0  # exact poses
    assert usable["bars_seen"] == len(spec["bars"]) and usable["bars_missing"] == []


@pytest.mark.parametrize("args, field", [
    (["--views", "0"], "--views"),
    (["--distance", "40"], "capture.distance_m: placed only 0 of 8 views"),  # too far: no rebar in view
    (["--resolution", "wide"], "--resolution"),
    (["--hdri-dir", "/no/such/hdris"], "--hdri-dir"),
    (["--mode", "sfm-mvs", "--apriltag-mm", "-5"], "--apriltag-mm"),
    (["--mode", "sfm-mvs", "--min-registered", "1.5"], "--min-registered"),
    (["--mode", "sfm-mvs", "--no-images"], "--no-images"),
])
def test_bad_sample_input_is_one_line_and_writes_nothing(tmp_path, args, field):
    out = tmp_path / "s"
    result = run_cli("sample", "--layout", "column", "--views", "8", "--resolution", "160x120", *args, "--out", str(out))
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in result.stderr
    assert not out.exists() and not list(tmp_path.glob(".s.partial-*"))


def test_a_corrupt_spec_and_an_unwritable_folder_are_one_line_errors(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"bars": [{"id": 1,')
    result = run_cli("sample", "--spec", str(bad), "--out", str(tmp_path / "s"))
    assert result.returncode == 2 and "not valid JSON" in result.stderr and len(result.stderr.splitlines()) == 1
    blocker = tmp_path / "file"
    blocker.write_text("x")
    result = run_cli("sample", *TINY, "--mode", "mesh", "--out", str(blocker / "s"))
    assert result.returncode == 2 and "is not a folder" in result.stderr and len(result.stderr.splitlines()) == 1


def test_cycles_renders_on_a_gpu_when_one_is_there(empty_blend):
    bpy = empty_blend
    from rebar_synth.scene.render import choose_device

    prefs = bpy.context.preferences.addons["cycles"].preferences
    gpus = []
    for kind in ("OPTIX", "CUDA", "HIP", "METAL", "ONEAPI"):
        try:
            prefs.compute_device_type = kind
        except TypeError:
            continue
        prefs.get_devices()
        gpus += [d for d in prefs.devices if d.type == kind]
    device = choose_device(bpy.context.scene)
    if not gpus:
        assert device == "CPU" and bpy.context.scene.cycles.device == "CPU"
        pytest.skip("no GPU device for Cycles on this machine: the CPU path was checked, the GPU path cannot run")
    assert device != "CPU" and bpy.context.scene.cycles.device == "GPU"


def test_a_samples_own_spec_gives_its_capture_to_the_flags_not_given(depth_sample):
    """`sample --spec` of a sample's spec.json makes that capture again (the cameras follow from it and the
    seed); flags given, or a --quality, still win."""
    from rebar_synth.cli.parser import build_parser, sample_options

    spec = str(depth_sample / "spec.json")
    capture = json.loads((depth_sample / "spec.json").read_text())["capture"]
    again = sample_options(build_parser().parse_args(["sample", "--spec", spec, "--mode", "mesh", "--out", "x"]))
    assert (again.resolution, again.views, again.distance_m, again.sampler, again.preset, again.mode) == (
        tuple(capture["resolution"]), capture["views"], tuple(capture["distance_m"]), capture["sampler"],
        capture["preset"], "mesh")
    given = sample_options(build_parser().parse_args(["sample", "--spec", spec, "--resolution", "160x120",
                                                      "--views", "auto", "--out", "x"]))
    assert (given.resolution, given.views, given.mode) == ((160, 120), "auto", capture["mode"])
    fast = sample_options(build_parser().parse_args(["sample", "--spec", spec, "--quality", "fast", "--out", "x"]))
    assert (fast.views, fast.resolution, fast.mode) == (24, (640, 480), "depth")


def test_a_spec_whose_recorded_capture_is_wrong_names_its_field_unless_a_flag_replaces_it(depth_sample, tmp_path):
    from rebar_synth.cli.parser import build_parser, sample_options
    from rebar_synth.common.errors import UserError

    document = json.loads((depth_sample / "spec.json").read_text())
    document["capture"]["mode"] = "bogus"
    document["capture"]["resolution"] = ["wide", 240]
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps(document))
    with pytest.raises(UserError, match="'bogus' is not allowed; allowed: mesh, depth, sfm-mvs") as raised:
        sample_options(build_parser().parse_args(["sample", "--spec", str(spec), "--out", "x"]))
    assert raised.value.field == "capture.mode"
    given = sample_options(build_parser().parse_args(["sample", "--spec", str(spec), "--mode", "mesh", "--out", "x"]))
    assert (given.mode, given.resolution) == ("mesh", (640, 480))  # an unreadable resolution keeps the default
