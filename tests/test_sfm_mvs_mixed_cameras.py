"""sfm-mvs with cameras that differ, as Export Labelled Sample hands them over (pipeline/sample.run_sample with
one camera model per view): half the views a phone at 160x120, half a longer lens at 200x150.  Real Cycles
renders, real pycolmap SfM and fusion, the CPU dense backend; each view's depth map checked against the
true surfaces through its own camera."""

from __future__ import annotations

import json

import numpy as np
import pycolmap
import pytest

from rebar_synth.capture import cameras as cam
from rebar_synth.formats import ply
from rebar_synth.model import layouts
from rebar_synth.model.spec import bar_models
from rebar_synth.pipeline.capture_plan import capture_settings
from rebar_synth.pipeline.sample import SampleOptions, run_sample
from rebar_synth.recon import dense
from rebar_synth.recon.photogrammetry import PhotogrammetryOptions
from rebar_synth.truth.ground_truth import BarDistance

SLAB = {"bars_x": 4, "bars_y": 4, "chairs": False, "spacing_x_m": 0.12, "spacing_y_m": 0.12}
VIEWS = 10
PHONE = cam.phone_intrinsics(160, 120)
LONG = cam.Intrinsics(200, 150, 1.3 * PHONE.fx * 200 / 160, 1.3 * PHONE.fx * 200 / 160, 100.0, 75.0)


def mixed_capture(pose_source: str):
    spec = layouts.make_spec("slab", 1, SLAB)
    # close (0.35-0.45 m: 3 mm a pixel), as SfM at 160 px from 0.5-0.6 m left a phone alone 2.1 mm off
    options = SampleOptions(mode="sfm-mvs", views=VIEWS, resolution=(160, 120), sampler="walk",
                            distance_m=(0.35, 0.45), preset="draft",
                            photogrammetry=PhotogrammetryOptions(pose_source=pose_source))
    bars = bar_models(spec)
    views = cam.sample_for_seed(spec["seed"], bars, BarDistance(bars), PHONE, capture_settings(spec, options))
    intrinsics = [PHONE if k % 2 == 0 else LONG for k in range(VIEWS)]
    return spec, options, intrinsics, [v["camera_to_world_opencv"] for v in views]


@pytest.fixture(scope="module")
def known_sample(tmp_path_factory):
    spec, options, intrinsics, poses = mixed_capture("known")
    out = tmp_path_factory.mktemp("mixed") / "known"
    return out, run_sample(spec, options, out, cameras=(intrinsics, poses)), intrinsics


def test_sfm_mvs_takes_cameras_that_differ_and_gives_each_sfm_camera_its_own_lens(known_sample):
    out, metrics, intrinsics = known_sample
    assert metrics["status"] == "ok", metrics.get("reason")
    quality = metrics["quality"]
    # measured: precision 0.919, completeness 0.557, bars 11.7 % (a bar is a few pixels wide here), the
    # rebar-labelled points a median 2.13 mm from their bar; 546 sparse points
    assert quality["precision"] == pytest.approx(0.92, abs=0.03), quality
    assert quality["completeness"] == pytest.approx(0.56, abs=0.06), quality
    assert quality["completeness_bars"] == pytest.approx(0.12, abs=0.05), quality
    assert quality["rebar_median_mm"] == pytest.approx(2.13, abs=0.4), quality
    model = pycolmap.Reconstruction(out / "sparse")
    assert model.num_cameras() == 2 and model.num_reg_images() == VIEWS
    for image in model.images.values():
        own = intrinsics[int(image.name.split(".")[0])]
        camera = model.cameras[image.camera_id]
        assert (camera.width, camera.height) == (own.width, own.height)
        assert camera.focal_length_x == pytest.approx(own.fx)


def test_each_views_depth_map_lies_on_the_true_surfaces_through_its_own_camera(known_sample, tmp_path):
    out, _, intrinsics = known_sample
    spec = json.loads((out / "spec.json").read_text())
    distance = BarDistance(bar_models(spec))
    workspace = dense.make_workspace(pycolmap.Reconstruction(out / "sparse"), out / "images", tmp_path / "dense")
    dense.reconstruct(workspace, "cpu")
    model = pycolmap.Reconstruction(workspace / "sparse")
    poses = {name: pose for name, _, pose in dense.registered_views(model)}
    errors, other_lens = {}, {}
    for name, pose in poses.items():
        k = int(name.split(".")[0])
        own, other = intrinsics[k], intrinsics[k + 1 if k % 2 == 0 else k - 1]
        stored = pycolmap.DepthMap()
        stored.read(workspace / "stereo" / "depth_maps" / f"{name}.geometric.bin")
        depth = stored.to_array()
        assert depth.shape == (own.height, own.width)
        errors[name] = median_error_mm(depth, own, pose, distance)
        # the measure tells lenses apart: the same map read through the other camera's lens (at this size)
        scale = own.width / other.width
        other_lens[name] = median_error_mm(depth, cam.Intrinsics(own.width, own.height, other.fx * scale,
                                                                 other.fy * scale, own.cx, own.cy), pose, distance)
    # measured: 0.47-0.83 mm through its own camera, 9.8-19.8 mm through the other's
    assert max(errors.values()) < 1.3, errors
    assert min(other_lens.values()) > 5.0, other_lens


def median_error_mm(depth, intrinsics, camera_to_world, distance) -> float:
    """The median distance to the true surfaces (bars or the ground at z = 0) of the map's points, read
    through ``intrinsics`` (pixel centres at +0.5)."""
    rows, columns = np.nonzero(depth > 0)
    rays = np.linalg.inv(intrinsics.matrix) @ np.stack([columns + 0.5, rows + 0.5, np.ones(len(rows))])
    world = (camera_to_world[:3, :3] @ (rays * depth[rows, columns])).T + camera_to_world[:3, 3]
    _, to_bars = distance.query(world, exact_within=0.05)
    return float(np.median(np.minimum(to_bars, np.abs(world[:, 2]))) * 1000)


def test_sfm_registers_views_of_both_cameras_and_aligns_them(tmp_path):
    spec, options, intrinsics, poses = mixed_capture("gt-align")
    metrics = run_sample(spec, options, tmp_path / "gt-align", cameras=(intrinsics, poses))
    assert metrics["status"] == "ok", metrics.get("reason")
    sfm, alignment = metrics["photogrammetry"]["sfm"], metrics["photogrammetry"]["alignment"]
    assert sfm["registered"] == VIEWS and sfm["matcher"] == "sequential", sfm
    # measured: 1.26 mm and 0.15 degrees (median) from the true cameras; precision 0.80, accuracy 1.07 mm
    assert alignment["camera_rmse_mm"] <= 2.5 and alignment["rotation_median_deg"] <= 0.3, alignment
    assert metrics["quality"]["precision"] == pytest.approx(0.80, abs=0.06), metrics["quality"]
    model = pycolmap.Reconstruction(tmp_path / "gt-align" / "sparse")
    assert sorted((c.width, c.height) for c in model.cameras.values()) == [(160, 120), (200, 150)]
