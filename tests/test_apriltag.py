"""AprilTag scale calibration (bpy-free) on views synthesised with OpenCV.

The renderer here is written from the layout and placement the module
documents (texture: marker plus quiet zone; flat tag: image +x -> world +x,
image +y -> world -y, turned by yaw), not from ``tag_corners_world``, so the
corner order and axis mapping a Blender renderer must reproduce are tested too.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from rebar_synth.capture import apriltag
from rebar_synth.capture.cameras import look_at, phone_intrinsics
from rebar_synth.common.errors import TagNotFound

WIDTH, HEIGHT = 320, 240
SUPERSAMPLE = 2
TAG_ID, SIZE_M, YAW = 7, 0.08, math.radians(25.0)
CENTER = np.array([0.02, -0.01, 0.0])
QUIET = 1
PIXELS_PER_CELL = 16
BACKGROUND_M = 0.5  # side of the textured floor around the tag


def _intrinsics(scale: int = 1) -> np.ndarray:
    # Our pixel convention scales exactly: pixel edges map onto pixel edges.
    return phone_intrinsics(WIDTH, HEIGHT).matrix * np.array([[scale], [scale], [1]])


def _opencv_pixel_shift(shift: float) -> np.ndarray:
    return np.array([[1.0, 0.0, shift], [0.0, 1.0, shift], [0.0, 0.0, 1.0]])


def _plane_to_texture_opencv(side_m: float, pixels: int, center, yaw: float) -> np.ndarray:
    """3x3 map from homogeneous world (x, y, 1) on z = 0 to texture pixels (OpenCV convention)."""
    c, s = math.cos(yaw), math.sin(yaw)
    # Tag frame coordinates (right, up) of a world point, then texture pixels: +x right, +y down.
    world_to_tag = np.array([[c, s, -(c * center[0] + s * center[1])],
                             [-s, c, s * center[0] - c * center[1]], [0, 0, 1]])
    per_m = pixels / side_m
    tag_to_texture = np.array([[per_m, 0.0, pixels / 2], [0.0, -per_m, pixels / 2], [0, 0, 1]])
    return _opencv_pixel_shift(-0.5) @ tag_to_texture @ world_to_tag


def _plane_to_image_opencv(K: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """3x3 homography from world (x, y, 1) on z = 0 to image pixels (OpenCV convention)."""
    P = K @ np.linalg.inv(pose)[:3, :]
    return _opencv_pixel_shift(-0.5) @ P[:, [0, 1, 3]]


def _background(rng: np.random.Generator, pixels: int = 1024) -> np.ndarray:
    """Mild blotchy grey texture, darker than the quiet zone so the tag stands out as on a real floor."""
    noise = rng.normal(0.0, 1.0, (pixels // 16, pixels // 16)).astype(np.float32)
    smooth = cv2.resize(noise, (pixels, pixels), interpolation=cv2.INTER_CUBIC)
    return np.clip(150 + 25 * smooth, 60, 230).astype(np.float32)


def _linear(code):
    code = np.asarray(code, dtype=np.float32) / 255.0
    return np.where(code <= 0.04045, code / 12.92, ((code + 0.055) / 1.055) ** 2.4)


def _srgb(linear):
    linear = np.clip(linear, 0.0, 1.0)
    return 255.0 * np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)


def render(pose: np.ndarray, rng: np.random.Generator, noise_sigma: float = 1.0, srgb: bool = True) -> np.ndarray:
    """uint8 320x240 view of the tag on a textured floor: linear warps at 2x, then area downsampling.

    As a camera or Cycles forms it: the textures' sRGB codes are light after decoding, the warps and
    the pixel area average light, and the image is encoded to sRGB at the end (``srgb=False``: the
    codes are averaged as they are, an image proportional to light)."""
    decode, encode = (_linear, _srgb) if srgb else (lambda v: np.asarray(v, np.float32), lambda v: v)
    K2 = _intrinsics(SUPERSAMPLE)
    size = (WIDTH * SUPERSAMPLE, HEIGHT * SUPERSAMPLE)
    plane_to_image = _plane_to_image_opencv(K2, pose)

    def warp(texture, side_m, center, yaw, border=cv2.BORDER_CONSTANT):
        texture_to_image = plane_to_image @ np.linalg.inv(_plane_to_texture_opencv(side_m, texture.shape[0],
                                                                                    center, yaw))
        return cv2.warpPerspective(texture, texture_to_image, size, flags=cv2.INTER_LINEAR,
                                   borderMode=border, borderValue=0)

    tag = decode(apriltag.tag_image(TAG_ID, PIXELS_PER_CELL, QUIET)).astype(np.float32)
    tag_side = apriltag.texture_side_m(SIZE_M, QUIET)
    floor = warp(decode(_background(rng)).astype(np.float32), BACKGROUND_M, (0.0, 0.0), 0.0,
                 border=cv2.BORDER_REFLECT)
    tag_view = warp(tag, tag_side, CENTER, YAW)
    coverage = warp(np.ones_like(tag), tag_side, CENTER, YAW)
    image = coverage * tag_view + (1.0 - coverage) * floor
    image = encode(cv2.resize(image, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA))
    image += rng.normal(0.0, noise_sigma, image.shape)
    return np.clip(image + 0.5, 0, 255).astype(np.uint8)


def sample_poses(rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """Cameras 0.3-0.7 m from the tag, 35-85 deg above the floor, all round, aimed near the tag."""
    poses = []
    for k in range(count):
        distance = rng.uniform(0.3, 0.7)
        azimuth = 2 * math.pi * (k + rng.uniform(0.0, 0.8)) / count
        elevation = math.radians(rng.uniform(35.0, 85.0))
        offset = np.array([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                           math.sin(elevation)])
        target = CENTER + np.r_[rng.uniform(-0.02, 0.02, 2), 0.0]
        poses.append(look_at(CENTER + distance * offset, target))
    return poses


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(3)
    poses = sample_poses(rng, 10)
    images = [render(pose, rng) for pose in poses]
    return poses, images


def true_corners_px(pose: np.ndarray, K: np.ndarray) -> np.ndarray:
    return apriltag.project(apriltag.tag_corners_world(CENTER, SIZE_M, YAW), K, pose)


def test_texture_holds_the_marker_where_documented():
    image = apriltag.tag_image(TAG_ID, pixels_per_cell=4, quiet_zone_cells=QUIET)
    assert image.dtype == np.uint8 and image.shape == (40, 40)
    start, end = apriltag.black_square_fraction(QUIET)
    lo, hi = round(start * 40), round(end * 40)
    assert (lo, hi) == (4, 36)
    assert np.all(image[:lo] == 255) and np.all(image[:, hi:] == 255)
    assert np.all(image[lo:lo + 4, lo:hi] == 0) and np.all(image[lo:hi, lo:lo + 4] == 0)  # black border
    assert apriltag.texture_side_m(SIZE_M, QUIET) == pytest.approx(SIZE_M * 10 / 8)


def test_corners_follow_the_documented_order_and_axes():
    flat = apriltag.tag_corners_world((0, 0, 0), 2.0)
    assert np.allclose(flat, [[-1, 1, 0], [1, 1, 0], [1, -1, 0], [-1, -1, 0]])  # TL TR BR BL; image down = -y
    wall = apriltag.tag_corners_world((0, 0, 1), 2.0, normal=(0, -1, 0))  # facing -y: top edge up
    assert np.allclose(wall, [[-1, 0, 2], [1, 0, 2], [1, 0, 0], [-1, 0, 0]])
    turned = apriltag.tag_corners_world((0, 0, 0), 2.0, yaw_rad=math.pi / 2)
    assert np.allclose(turned[0], [-1, -1, 0])


def test_detect_finds_the_tag_and_its_corners_to_a_fraction_of_a_pixel(scene):
    poses, images = scene
    K = _intrinsics()
    errors = []
    for pose, image in zip(poses, images):
        found = apriltag.detect(image)
        assert list(found) == [TAG_ID]
        errors.append(np.linalg.norm(found[TAG_ID] - true_corners_px(pose, K), axis=1))
    errors = np.concatenate(errors)
    print(f"corner error: mean {errors.mean():.3f} px, max {errors.max():.3f} px")
    # measured mean 0.020 px, max 0.216 px; over scene seeds 3-8 the max was 0.02-0.22 px
    assert errors.max() < 0.25 and errors.mean() < 0.04
    assert apriltag.detect(images[0], tag_id=TAG_ID + 1) == {}


def test_calibrate_with_exact_poses_recovers_unit_scale(scene):
    poses, images = scene
    result = apriltag.calibrate(images, _intrinsics(), poses, TAG_ID, SIZE_M)
    error = abs(result.scale_error_pct(1.0))
    print(f"exact poses: scale {result.scale:.5f}, error {error:.3f} %, reprojection {result.reprojection_px:.3f} px")
    assert result.views == len(images)
    # measured 0.009 % and 0.040 px; over scene seeds 3-8 at most 0.016 % and 0.047 px
    assert error < 0.05
    assert result.reprojection_px < 0.1
    assert result.to_dict()["family"] == "36h11"


def _model_poses(poses, s: float, rng: np.random.Generator | None = None, centre_noise_m: float = 0.0):
    """An SfM model of the scene in arbitrary units: centres times s, rotations unchanged."""
    out = []
    for pose in poses:
        model = pose.copy()
        noise = rng.normal(0.0, centre_noise_m, 3) if rng is not None else 0.0
        model[:3, 3] = (pose[:3, 3] + noise) * s
        out.append(model)
    return out


def test_scale_from_corners_is_known_over_reconstructed_size():
    square = apriltag.tag_corners_world((1.0, 2.0, 0.5), 0.25, yaw_rad=0.3, normal=(1.0, 1.0, 1.0))
    assert apriltag.scale_from_corners(square, 0.1) == pytest.approx(0.4, rel=1e-12)
    stretched = square.copy()
    stretched[1] += 0.01 * (square[1] - square[0])  # one corner off by 1 %: 2 edges and 1 diagonal affected
    # measured 0.0013 % off, where a plain mean of the six distances is 0.25 % off
    assert apriltag.scale_from_corners(stretched, 0.1) == pytest.approx(0.4, rel=1e-4)


def test_calibrate_in_arbitrary_model_units_returns_the_inverse_scale(scene, tmp_path):
    poses, images = scene
    s = 0.37
    paths = []
    for k, image in enumerate(images):  # as files, the way a pipeline passes photographs
        paths.append(tmp_path / f"view_{k}.png")
        cv2.imwrite(str(paths[-1]), image)
    result = apriltag.calibrate(paths, _intrinsics(), _model_poses(poses, s), TAG_ID, SIZE_M)
    error = abs(result.scale_error_pct(1.0 / s))
    print(f"model units s={s}: scale {result.scale:.4f} (1/s = {1 / s:.4f}), error {error:.3f} %")
    assert error < 0.05  # measured 0.009 %, as with the exact poses: the units must not matter
    scaled_corners = np.array(result.corners_model) * result.scale
    # the scale is the mean side estimate, so the scaled mean is the size itself
    assert np.mean(apriltag.side_estimates(scaled_corners)) == pytest.approx(SIZE_M, rel=1e-9)
    assert np.allclose(result.edge_lengths_m, SIZE_M, rtol=0.002)  # measured at most 0.044 % off


def test_calibrate_tolerates_millimetre_pose_noise(scene):
    poses, images = scene
    s = 0.37
    rng = np.random.default_rng(11)
    noisy = _model_poses(poses, s, rng, centre_noise_m=0.001)
    result = apriltag.calibrate(images, _intrinsics(), noisy, TAG_ID, SIZE_M)
    error = abs(result.scale_error_pct(1.0 / s))
    print(f"1 mm centre noise: error {error:.3f} %, reprojection {result.reprojection_px:.3f} px")
    # measured 0.12 % with this noise (seed 11); over noise seeds 0-19 the error spread 0.17 % (std),
    # at most 0.38 %
    assert error < 0.25


def test_too_few_views_are_a_data_outcome_not_a_user_error(scene):
    poses, images = scene
    blank = np.full((HEIGHT, WIDTH), 128, np.uint8)
    with pytest.raises(TagNotFound, match=r"found in 1 of 3 images; at least 2 views"):
        apriltag.calibrate([images[0], blank, blank], _intrinsics(), poses[:3], TAG_ID, SIZE_M)
    with pytest.raises(TagNotFound, match="at least 2 views"):
        apriltag.triangulate([(poses[0], true_corners_px(poses[0], _intrinsics()))], _intrinsics())


def test_edges_are_located_in_light_not_in_gamma_encoded_codes(scene):
    """On camera-like (sRGB) views, edges found in the codes sit inside the black square: the tag
    measures small and the scale comes out high; decoding to light first removes that bias."""
    poses, images = scene
    in_light = apriltag.calibrate(images, _intrinsics(), poses, TAG_ID, SIZE_M).scale_error_pct(1.0)
    in_codes = apriltag.calibrate(images, _intrinsics(), poses, TAG_ID, SIZE_M, srgb=False).scale_error_pct(1.0)
    rng = np.random.default_rng(5)
    linear_images = [render(pose, rng, srgb=False) for pose in poses]
    on_linear = apriltag.calibrate(linear_images, _intrinsics(), poses, TAG_ID, SIZE_M, srgb=False).scale_error_pct(1.0)
    print(f"scale error: sRGB views, edges in light {in_light:+.3f} %, in codes {in_codes:+.3f} %; "
          f"linear views {on_linear:+.3f} %")
    # measured +0.009 %, +0.002 % and +0.91 %; over scene seeds 3-8 the codes' bias was +0.91 to +1.05 %
    assert abs(in_light) < 0.05 and abs(on_linear) < 0.05
    assert 0.7 < in_codes < 1.3


# ------------------------------------------------------------------ where the card goes, and the frame it gives

def _prepared(layout: str, params: dict):
    from rebar_synth.model import layouts
    from rebar_synth.model.spec import bar_models
    from rebar_synth.capture.cameras import bar_bounds
    from rebar_synth.pipeline.capture_plan import prepare_spec
    from rebar_synth.pipeline.sample import SampleOptions

    spec = prepare_spec(layouts.make_spec(layout, 0, params),
                        SampleOptions(views=8, resolution=(320, 240), apriltag_mm=80.0).check())
    return spec["markers"][0], bar_bounds(bar_models(spec))


def test_a_slabs_tag_lies_on_the_ground_and_a_columns_stands_on_its_face():
    from rebar_synth.pipeline.capture_plan import APRILTAG_STANDOFF_M

    flat, (low, high) = _prepared("slab", {"bars_x": 3, "bars_y": 3})
    assert flat.get("normal", [0, 0, 1]) == [0, 0, 1] and flat["center_m"][1] < low[1] and flat["center_m"][2] < 0.001
    standing, (low, high) = _prepared("column", {"height_m": 1.2})
    assert standing["normal"] == [0.0, -1.0, 0.0]
    assert standing["center_m"][1] == pytest.approx(low[1] - APRILTAG_STANDOFF_M, abs=1e-6)
    assert low[2] < standing["center_m"][2] < high[2]
    # seen from in front, unmirrored, its top edge up
    corners = apriltag.tag_corners_world(standing["center_m"], 0.08, 0.0, standing["normal"])
    assert corners[0][2] > corners[3][2] and corners[1][0] > corners[0][0]


@pytest.mark.parametrize("normal, yaw_deg", [((0, 0, 1), 0.0), ((0, 0, 1), 35.0), ((0.2, 0, 1), 10.0)])
def test_a_flat_tag_is_the_scans_frame(normal, yaw_deg):
    frame = apriltag.tag_frame(math.radians(yaw_deg), normal)
    assert np.allclose(apriltag.site_frame(frame, (0, 0, 1)), frame)


@pytest.mark.parametrize("normal, yaw_deg", [((0, -1, 0), 0.0), ((1, 0, 0), 90.0), ((0.3, -1, 0.4), 20.0)])
def test_a_standing_tag_gives_a_level_frame_along_its_right_edge(normal, yaw_deg):
    tag = apriltag.tag_frame(math.radians(yaw_deg), normal)
    site = apriltag.site_frame(tag, (0, 0, 1))
    assert np.allclose(site.T @ site, np.eye(3)) and np.linalg.det(site) == pytest.approx(1.0)
    assert np.allclose(site[:, 2], [0, 0, 1])
    level_right = tag[:, 0] - tag[2, 0] * np.array([0, 0, 1.0])
    assert np.allclose(site[:, 0], level_right / np.linalg.norm(level_right))


def test_a_standing_tag_on_its_side_still_gives_a_level_frame():
    tag = apriltag.tag_frame(0.0, (1, 0, 0))  # its right edge points straight down
    site = apriltag.site_frame(tag, (0, 0, 1))
    assert np.allclose(site.T @ site, np.eye(3)) and np.allclose(site[:, 2], [0, 0, 1])
    assert abs(site[:, 0] @ tag[:, 1]) < 1e-9  # level, across the tag's up edge


def test_a_tag_lying_a_little_off_the_ground_is_levelled_onto_the_ground_keeping_its_right_edge():
    tag = apriltag.tag_frame(math.radians(25.0), (0.02, -0.01, 1))  # a degree or so off the ground's normal
    level = apriltag.level_axes(tag, (0, 0, 1))
    assert np.allclose(level.T @ level, np.eye(3)) and np.allclose(level[:, 2], [0, 0, 1])
    assert math.degrees(math.atan2(level[1, 0], level[0, 0])) == pytest.approx(25.0, abs=0.05)
