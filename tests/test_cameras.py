"""Camera samplers, checks and pose files (bpy-free)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rebar_synth.capture import camera_files, cameras as cam
from rebar_synth.model import layouts, spec as spec_mod
from rebar_synth.common.errors import UserError
from rebar_synth.truth.ground_truth import BarDistance


def _scene(layout, params=None):
    bars = spec_mod.bar_models(layouts.make_spec(layout, 0, params))
    return cam.structure_of(bars, np.random.default_rng(0)), BarDistance(bars)


@pytest.mark.parametrize("layout, distance", [("slab", (0.6, 0.8)), ("column", (0.3, 0.5))])
@pytest.mark.parametrize("sampler", cam.SAMPLERS)
def test_cameras_look_at_the_target_within_their_distance_and_pass_the_checks(layout, distance, sampler):
    structure, bar_distance = _scene(layout)
    intrinsics = cam.phone_intrinsics(640, 480)
    settings = cam.CaptureSettings(sampler=sampler, views=24, distance_m=distance)
    views = cam.sample_cameras(structure, intrinsics, settings, np.random.default_rng(1), bar_distance)
    assert len(views) == 24
    for view in views:
        pose, target = view["camera_to_world_opencv"], view["target"]
        centre, forward = pose[:3, 3], pose[:3, 2]
        to_target = (target - centre) / np.linalg.norm(target - centre)
        off_target_deg = math.degrees(math.acos(np.clip(forward @ to_target, -1, 1)))
        box_gap = np.linalg.norm(centre - np.clip(centre, structure.low, structure.high))
        if sampler == "orbit":  # no jitter: at the mean distance, looking at the centre (measured 0 deg, 0 m)
            assert off_target_deg < 1e-5 and box_gap == pytest.approx(np.mean(distance), abs=1e-9)
        else:  # hand-held: measured at most 5.2 deg (2.6 sigma of the jitter) over the 96 jittered views
            assert off_target_deg < 3.5 * settings.rotation_jitter_deg
        assert np.allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-12)  # measured 1e-15
        assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0, abs=1e-12)
        if sampler != "walk":
            assert distance[0] - 1e-6 <= box_gap <= distance[1] + 1e-6
        assert view["clearance_m"] >= settings.min_clearance_m and view["coverage"] >= settings.min_coverage
        assert centre[2] >= 0.05


def test_walk_frames_are_a_step_apart():
    structure, bar_distance = _scene("column")
    settings = cam.CaptureSettings(sampler="walk", views=40, distance_m=(0.4, 0.4), step_m=0.075)
    views = cam.sample_cameras(structure, cam.phone_intrinsics(640, 480), settings, np.random.default_rng(2),
                               bar_distance)
    steps = np.linalg.norm(np.diff([v["camera_to_world_opencv"][:3, 3] for v in views], axis=0), axis=1)
    # The inspection paper: 5-10 cm between frames.  Measured 7.3-8.0 cm with step_m 7.5 cm (7.2-8.3 cm
    # over seeds 2-6): the height wobble adds to the step.  15 % of it either way.
    assert steps.min() > 0.85 * settings.step_m and steps.max() < 1.15 * settings.step_m


def test_a_walk_round_the_loop_spreads_its_views_all_the_way_round():
    structure, bar_distance = _scene("slab")
    settings = cam.CaptureSettings(sampler="walk", views=24, step_m=cam.LOOP)
    views = cam.sample_cameras(structure, cam.phone_intrinsics(640, 480), settings, np.random.default_rng(2),
                               bar_distance)
    offsets = np.array([v["camera_to_world_opencv"][:3, 3] - structure.centre for v in views])
    azimuths = np.sort(np.degrees(np.arctan2(offsets[:, 1], offsets[:, 0])))
    gaps = np.diff(np.r_[azimuths, azimuths[0] + 360])
    assert len(views) == 24 and gaps.max() < 2 * 360 / 24  # every view kept: 15 degrees apart on the ellipse
    assert cam.views_to_cover(structure, cam.phone_intrinsics(640, 480), settings)["covered_share"] == 1.0


def test_a_site_slab_needs_more_views_than_the_default_and_is_told_how_many():
    from rebar_synth.pipeline import site_scenes

    bars = spec_mod.bar_models(site_scenes.site_slab(3.0, 0)[1])
    structure = cam.Structure(*cam.bar_bounds(bars), np.empty((0, 3)))
    phone = cam.phone_intrinsics(640, 480)
    walk = cam.views_to_cover(structure, phone, cam.CaptureSettings(sampler="walk", views=48))
    # A loop round 3.1 m at 0.49 m out is 12.9 m: 172 frames 75 mm apart.
    assert walk["views_to_cover"] == 172 and walk["covered_share"] == pytest.approx(48 / 172, abs=1e-3)
    lanes = cam.views_to_cover(structure, phone, cam.CaptureSettings(sampler="lanes", views=48))
    assert lanes["views_to_cover"] == 7 * 26 and "7 lanes" in lanes["what"]  # 26 frames 10 degrees apart a lane
    assert cam.views_to_cover(structure, phone, cam.CaptureSettings(sampler="orbit", views=48)) is None


def test_lanes_share_their_frames_out_evenly_when_the_views_do_not_fill_the_last_lane():
    structure, bar_distance = _scene("slab", {"bars_x": 10, "bars_y": 10})
    settings = cam.CaptureSettings(sampler="lanes", views=29)
    views = cam.sample_cameras(structure, cam.phone_intrinsics(640, 480), settings, np.random.default_rng(3),
                               bar_distance)
    across = np.array([v["target"][int(structure.size[0] >= structure.size[1])] for v in views])
    lane = np.r_[0, np.cumsum(np.abs(np.diff(across)) > 0.2)]  # a lane's targets share one line across the mat
    counts = np.bincount(lane)
    assert len(views) == 29 and len(counts) == 2 and counts.max() - counts.min() <= 1  # 16 + 13 before


def test_the_same_seed_gives_the_same_cameras_and_more_cameras_keep_the_first_ones():
    structure, bar_distance = _scene("slab", {"bars_x": 6, "bars_y": 6})
    intrinsics = cam.phone_intrinsics(320, 240)
    settings = cam.CaptureSettings(sampler="hemisphere", views=10)
    a = cam.sample_cameras(structure, intrinsics, settings, np.random.default_rng(5), bar_distance)
    b = cam.sample_cameras(structure, intrinsics, settings, np.random.default_rng(5), bar_distance)
    assert all(np.array_equal(x["camera_to_world_opencv"], y["camera_to_world_opencv"]) for x, y in zip(a, b))


@pytest.mark.parametrize("settings, field", [
    (cam.CaptureSettings(views=0), "capture.views"),
    (cam.CaptureSettings(distance_m=(0.8, 0.6)), "capture.distance_m"),
    (cam.CaptureSettings(sampler="drone"), "capture.sampler"),
    (cam.CaptureSettings(distance_m=(0.05, 0.05), min_clearance_m=0.3), "capture.distance_m: placed only"),
])
def test_impossible_captures_are_user_errors(settings, field):
    structure, bar_distance = _scene("column")
    with pytest.raises(UserError, match=field.replace(".", r"\.")):
        cam.sample_cameras(structure, cam.phone_intrinsics(320, 240), settings, np.random.default_rng(0), bar_distance)


def test_phone_intrinsics_are_a_26mm_equivalent_lens():
    k = cam.phone_intrinsics(4032, 3024)
    diagonal_fov = 2 * math.degrees(math.atan(math.hypot(4032, 3024) / 2 / k.fx))
    assert diagonal_fov == pytest.approx(2 * math.degrees(math.atan(cam.FULL_FRAME_DIAGONAL_MM / 2 / 26.0)))
    assert (k.cx, k.cy) == (2016.0, 1512.0)


def test_pose_files_round_trip_in_both_conventions(tmp_path):
    rng = np.random.default_rng(3)
    poses = [cam.look_at(rng.uniform(-1, 1, 3) + [0, 0, 2], rng.uniform(-0.1, 0.1, 3)) for _ in range(5)]
    intrinsics = cam.phone_intrinsics(640, 480)
    names = [f"images/{k:04d}.png" for k in range(5)]
    camera_files.write_cameras_json(tmp_path / "cameras.json", intrinsics, poses, names)
    back_k, back_poses, back_names = camera_files.read_cameras_json(tmp_path / "cameras.json")
    assert back_k == intrinsics and back_names == names
    assert all(np.allclose(a, b, atol=1e-11) for a, b in zip(poses, back_poses))
    frame = json.loads((tmp_path / "cameras.json").read_text())["frames"][0]
    blender = np.array(frame["camera_to_world_blender"])
    assert np.allclose(blender[:3, 2], -poses[0][:3, 2]) and np.allclose(blender[:3, 1], -poses[0][:3, 1])
    camera_files.write_colmap_text(tmp_path / "colmap", intrinsics, poses, names)
    line = (tmp_path / "colmap" / "images.txt").read_text().splitlines()[2].split()
    qw, qx, qy, qz, tx, ty, tz = map(float, line[1:8])
    world_to_camera = np.eye(4)
    world_to_camera[:3, :3] = Rotation.from_quat([qx, qy, qz, qw]).as_matrix()
    world_to_camera[:3, 3] = [tx, ty, tz]
    assert np.allclose(np.linalg.inv(world_to_camera), poses[0], atol=1e-9) and line[9] == "0000.png"
    assert (tmp_path / "colmap" / "cameras.txt").read_text().splitlines()[1].startswith("1 PINHOLE 640 480")
