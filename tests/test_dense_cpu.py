"""CPU dense stereo (recon/dense_cpu.py and the modules it joins) on scenes ray-cast in numpy, where every
pixel's depth is known.

Scenes: a textured ground plane, and a cylinder lying on it, seen by five 320 x 240 cameras 0.6 m from
the target, 12 degrees apart (a cross around the reference), focal 0.77 x the image diagonal.  The
texture is band-limited value noise on the surface (octaves of 1.5-12 mm cells, the pixel footprint
is about 2 mm), rendered 2 x 2 supersampled with Lambertian shading and 1.5 gray levels of noise, as a
low-sample render has.  Sparse points are samples of the true surfaces, as SfM would give.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np
import pytest

from rebar_synth.common.errors import UserError
from rebar_synth.recon import dense_cpu as dc
from rebar_synth.recon.stereo_views import fallback_ranges

WIDTH, HEIGHT = 320, 240


def intrinsics(width=WIDTH, height=HEIGHT) -> np.ndarray:
    f = 0.77 * math.hypot(width, height)
    return np.array([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])


# ---------------------------------------------------------------- a small ray caster

class Texture:
    """Value noise on surface coordinates (m): random grids of 1.5-12 mm cells, bicubically interpolated."""

    def __init__(self, seed, extent=0.6, cells=(0.0015, 0.003, 0.006, 0.012)):
        rng = np.random.default_rng(seed)
        self.extent, self.fine = extent, cells[0]
        n = int(2 * extent / self.fine) + 1
        total = np.zeros((n, n), np.float32)
        for k, cell in enumerate(cells):
            grid = rng.normal(0, 1, (int(2 * extent / cell) + 4,) * 2).astype(np.float32)
            total += cv2.resize(grid, (n, n), interpolation=cv2.INTER_CUBIC) * (0.7 if k == 0 else 1.0)
        self.table = (0.5 + 0.12 * total / total.std()).astype(np.float32)

    def __call__(self, st: np.ndarray) -> np.ndarray:
        u = ((st[:, 0] + self.extent) / self.fine).astype(np.float32)
        v = ((st[:, 1] + self.extent) / self.fine).astype(np.float32)
        pad = (-len(u)) % 1024  # cv2.remap takes fewer than 32767 columns
        u, v = np.pad(u, (0, pad)).reshape(-1, 1024), np.pad(v, (0, pad)).reshape(-1, 1024)
        return cv2.remap(self.table, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT).ravel()[:len(st)]


def _frame(axis):
    helper = np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


class Plane:
    def __init__(self, point, normal, texture):
        self.point, self.normal = np.asarray(point, float), np.asarray(normal, float) / np.linalg.norm(normal)
        self.e1, self.e2 = _frame(self.normal)
        self.texture = texture

    def hit(self, origin, directions):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((self.point - origin) @ self.normal) / (directions @ self.normal)
        return np.where(t > 0, t, np.inf)

    def shade(self, x):
        rel = x - self.point
        return self.texture(np.stack([rel @ self.e1, rel @ self.e2], 1)), np.broadcast_to(self.normal, x.shape)


class Cylinder:
    def __init__(self, point, axis, radius, texture):
        self.point, self.radius = np.asarray(point, float), radius
        self.axis = np.asarray(axis, float) / np.linalg.norm(axis)
        self.e1, self.e2 = _frame(self.axis)
        self.texture = texture

    def hit(self, origin, directions):
        oc = origin - self.point
        d_perp = directions - np.outer(directions @ self.axis, self.axis)
        oc_perp = oc - (oc @ self.axis) * self.axis
        a, b, c = (d_perp * d_perp).sum(1), d_perp @ oc_perp, oc_perp @ oc_perp - self.radius ** 2
        disc = b * b - a * c
        with np.errstate(invalid="ignore", divide="ignore"):
            t = (-b - np.sqrt(disc)) / a
        return np.where((disc > 0) & (t > 0), t, np.inf)

    def shade(self, x):
        rel = x - self.point
        along = rel @ self.axis
        radial = rel - np.outer(along, self.axis)
        angle = np.arctan2(radial @ self.e2, radial @ self.e1)
        return (self.texture(np.stack([along, angle * self.radius], 1)),
                radial / np.linalg.norm(radial, axis=1, keepdims=True))


def render(surfaces, pose, K, width, height, rng, noise=1.5, light=(0.3, -0.2, 1.0)):
    """uint8 RGB image (2 x 2 supersampled), z-depth at the pixel centres, index of the surface hit (-1: none)."""
    light = np.asarray(light) / np.linalg.norm(light)
    total = np.zeros((height, width))
    for dy in (0.25, 0.75):
        for dx in (0.25, 0.75):
            total += _trace(surfaces, pose, K, width, height, dx, dy, light)[0]
    image = np.clip(total / 4 * 255 + rng.normal(0, noise, total.shape), 0, 255).astype(np.uint8)
    _, depth, which = _trace(surfaces, pose, K, width, height, 0.5, 0.5, light)
    return np.repeat(image[..., None], 3, 2), depth.astype(np.float32), which


def _trace(surfaces, pose, K, width, height, dx, dy, light):
    i, j = np.meshgrid(np.arange(width) + dx, np.arange(height) + dy)
    rays = np.stack([(i - K[0, 2]) / K[0, 0], (j - K[1, 2]) / K[1, 1], np.ones_like(i)], -1).reshape(-1, 3)
    directions, origin = rays @ pose[:3, :3].T, pose[:3, 3]
    ts = np.stack([s.hit(origin, directions) for s in surfaces])
    which = np.argmin(ts, 0)
    t = ts[which, np.arange(len(which))]  # z-depth, since the rays have z = 1
    value = np.zeros(len(t))
    for k, surface in enumerate(surfaces):
        mine = (which == k) & np.isfinite(t)
        if mine.any():
            albedo, normal = surface.shade(origin + t[mine, None] * directions[mine])
            value[mine] = albedo * (0.55 + 0.45 * np.abs(normal @ light))
    hit = np.isfinite(t)
    shape = (height, width)
    return value.reshape(shape), np.where(hit, t, 0).reshape(shape), np.where(hit, which, -1).reshape(shape)


def look_at(centre, target):
    forward = np.asarray(target, float) - centre
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, np.cross(forward, right), forward, centre
    return pose


def cross_of_cameras(target, elevation_deg=70.0, distance=0.6, spread_deg=12.0):
    """A reference camera looking down at ``elevation_deg`` and four turned by ``spread_deg`` about the target."""
    e = math.radians(elevation_deg)
    ahead = np.array([0.0, -math.cos(e), math.sin(e)])
    side = np.cross(ahead, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    up = np.cross(side, ahead)
    a = math.radians(spread_deg)
    directions = [ahead] + [math.cos(a) * ahead + math.sin(a) * s * e for e in (side, up) for s in (-1, 1)]
    return [look_at(np.asarray(target, float) + distance * d, target) for d in directions]


class Scene:
    def __init__(self, surfaces, target, width=WIDTH, height=HEIGHT, seed=0):
        rng = np.random.default_rng(seed)
        self.K = intrinsics(width, height)
        self.width, self.height = width, height
        self.poses = cross_of_cameras(target)
        renders = [render(surfaces, p, self.K, width, height, rng) for p in self.poses]
        self.images = [r[0] for r in renders]
        self.depths = [r[1] for r in renders]
        self.surface = [r[2] for r in renders]
        self.points = self._sparse_points(rng)

    def _sparse_points(self, rng, per_view=300):
        rays = dc.pixel_rays(self.K, self.width, self.height).reshape(3, -1)
        points = []
        for depth, pose in zip(self.depths, self.poses):
            pick = rng.choice(np.flatnonzero(depth.ravel() > 0), per_view, replace=False)
            points.append((pose[:3, :3] @ (rays[:, pick] * depth.ravel()[pick])).T + pose[:3, 3])
        return np.concatenate(points)

    def view_depth(self, options=dc.StereoOptions(), view=0, **kwargs):
        neighbours = [v for v in range(len(self.poses)) if v != view]
        near, far = dc.depth_range(self.K, self.poses[view], self.points, self.width, self.height)
        centres = np.array([p[:3, 3] for p in self.poses])
        scene = dc.dominant_plane(self.points, centres) if options.sweep != "fronto" else None
        return dc.view_depth(view, self.images, self.K, self.poses, neighbours, near, far, options, scene=scene,
                             **kwargs)


def ground_surfaces():
    return [Plane([0, 0, 0], [0, 0, 1], Texture(1))]


@pytest.fixture(scope="module")
def ground():
    """The plane z = 0, seen at 20 degrees from its normal by the reference camera."""
    return Scene(ground_surfaces(), target=[0, 0, 0])


@pytest.fixture(scope="module")
def cylinder():
    """A 10 cm cylinder lying on the plane z = 0 (a fat bar), axis horizontal and oblique to the views."""
    radius = 0.05
    return Scene([Cylinder([0, 0, radius], [1, 0.3, 0], radius, Texture(2)), Plane([0, 0, 0], [0, 0, 1], Texture(3))],
                 target=[0, 0, radius])


def relative_error(depth, truth):
    return np.abs(depth - truth) / np.maximum(truth, 1e-9)


def report(name, depth, truth, region):
    valid = region & (depth > 0)
    error = relative_error(depth, truth)[valid]
    share = valid.sum() / region.sum()
    print(f"{name}: valid {share:.1%}, within 1 % {np.mean(error < 0.01):.2%}, error p50 {np.median(error):.3%} "
          f"p90 {np.percentile(error, 90):.3%} p99 {np.percentile(error, 99):.3%}")
    return share, error


# ---------------------------------------------------------------- depth accuracy

@pytest.mark.parametrize("sweep", ["fronto", "auto"])
def test_plane_depth_within_one_percent(ground, sweep):
    details = {}
    depth, _ = ground.view_depth(dc.StereoOptions(sweep=sweep), details=details)
    share, error = report(f"plane, {sweep} {details['planes']} planes", depth, ground.depths[0],
                          ground.surface[0] == 0)
    # measured (fronto, auto): valid 91.8 %, 91.7 %; within 1 % 99.93 %, 100 %; median 0.085 %, 0.022 %.
    # Half a pixel of disparity is about 0.8 %, so the median shows the pixel centres line up.
    assert share >= 0.88
    assert np.mean(error < 0.01) >= 0.997
    assert np.median(error) < 0.0012


@pytest.mark.parametrize("sweep", ["fronto", "auto"])
def test_cylinder_depth_within_one_percent(cylinder, sweep):
    depth, _ = cylinder.view_depth(dc.StereoOptions(sweep=sweep))
    truth, surface = cylinder.depths[0], cylinder.surface[0]
    share, error = report(f"cylinder, {sweep}", depth, truth, surface == 0)
    # measured (fronto, auto): valid 97.9 %, 97.9 %; within 1 % 96.9 %, 96.4 % on the cylinder.  The grazing
    # check allows 85 degrees (plane_sweep.drop_grazing: at 75 it kept 85.5 % at 99.97 %, and dropped most
    # of a thin bar): its flanks are kept, a few of them off by over 1 %, for 94.8 % of the cylinder right
    # instead of 85.5 %
    assert share >= 0.95
    assert np.mean(error < 0.01) >= 0.955
    _, ground_error = report(f"plane behind the cylinder, {sweep}", depth, truth, surface == 1)
    assert np.mean(ground_error < 0.01) >= 0.995  # measured 99.67 %, 99.64 % (99.9 % at 75 degrees)


BAR_AXIS = np.array([1.0, 0.3, 0.0]) / np.linalg.norm([1.0, 0.3, 0.0])
BAR_RADIUS, BAR_HEIGHT = 0.008, 0.05


@pytest.fixture(scope="module")
def thin_bar():
    """A bar 16 mm across on chairs 50 mm over the ground, about 8 px wide in the reference: as thin in
    pixels as the slab default's bars at 640 x 480."""
    return Scene([Cylinder([0, 0, BAR_HEIGHT], BAR_AXIS, BAR_RADIUS, Texture(2)), Plane([0, 0, 0], [0, 0, 1], Texture(3))],
                 target=[0, 0, BAR_HEIGHT])


def radial_error_by_angle(scene, depth):
    """Per valid bar pixel of the reference: (mm off the bar's surface, outwards positive; degrees from its top)."""
    rays = dc.pixel_rays(scene.K, scene.width, scene.height).reshape(3, -1)
    on_bar = ((scene.surface[0] == 0) & (depth > 0)).ravel()
    points = (scene.poses[0][:3, :3] @ (rays[:, on_bar] * depth.ravel()[on_bar])).T + scene.poses[0][:3, 3]
    relative = points - [0, 0, BAR_HEIGHT]
    across = relative - np.outer(relative @ BAR_AXIS, BAR_AXIS)
    side = np.cross([0.0, 0.0, 1.0], BAR_AXIS)
    angle = np.abs(np.degrees(np.arctan2(across @ side, across[:, 2])))
    return 1e3 * (np.linalg.norm(across, axis=1) - BAR_RADIUS), angle


def test_fine_refinement_rounds_a_thin_bar_and_keeps_the_ground_as_it_was(thin_bar):
    """The sweep's windows span the whole bar, so it comes out flat: its top behind the surface, its
    shoulders in front.  The fine rounds (small windows, near depth edges only) give it back its curve."""
    results = {}
    for name, options in (("coarse", dc.StereoOptions(fine_rounds=0)), ("fine", dc.StereoOptions())):
        depth, _ = thin_bar.view_depth(options)
        error, angle = radial_error_by_angle(thin_bar, depth)
        ground = (thin_bar.surface[0] == 1) & (depth > 0)
        results[name] = (np.median(error[angle < 20]), np.median(error[(angle > 40) & (angle < 80)]),
                         np.median(np.abs(depth - thin_bar.depths[0])[ground]) * 1e3)
        print(f"{name}: top {results[name][0]:+.2f} mm, shoulders {results[name][1]:+.2f} mm, "
              f"ground |error| median {results[name][2]:.3f} mm")
    # measured: coarse top -1.00, shoulders +0.07, ground 0.187 mm; fine -0.54, -0.26, 0.189 mm
    assert results["coarse"][0] < -0.85
    assert results["fine"][0] > -0.7
    assert abs(results["fine"][1]) < 0.35
    assert results["fine"][2] < 1.05 * results["coarse"][2]


def test_the_coarse_sweep_finds_a_thin_bar_above_the_sparse_points_and_raises_the_sweep_to_it():
    """SfM leaves few points on bars, so the sweep's top comes from a coarse sweep.  A D10 bar 65 mm up
    is 5 px wide here (a D10 at 480 x 360 from 0.7 m): at a quarter of the size it is 1.3 px, too thin
    to be found, and the sweep would stop below it; at the default probe size it is found.  One probe, the
    reference: the other four views' outer parts are seen by no neighbour here, unlike a capture's."""
    top = 0.065
    scene = Scene([Cylinder([0, 0, top - 0.005], BAR_AXIS, 0.005, Texture(2)),
                   Plane([0, 0, 0], [0, 0, 1], Texture(3, cells=(0.006, 0.012, 0.024)))],
                  target=[0, 0, top - 0.005])
    ground_points = scene.points[scene.points[:, 2] < 0.002]  # none on the bar, as SfM gives on a mat
    plane = dc.dominant_plane(ground_points, np.array([p[:3, 3] for p in scene.poses]))
    neighbours = [[v for v in range(5) if v != k] for k in range(5)]
    reach = {name: dc.reach_what_is_seen(scene.images, scene.K, scene.poses, neighbours, ground_points, plane,
                                         fallback_ranges(scene.poses), dc.StereoOptions(), probes=1,
                                         scale=scale).heights[1]
             for name, scale in (("quarter", 0.25), ("default", None))}
    print(f"sweep top: sparse points {plane.heights[1] * 1e3:.1f} mm, quarter-size probe {reach['quarter'] * 1e3:.1f} mm, "
          f"default probe {reach['default'] * 1e3:.1f} mm; bar top {top * 1e3:.0f} mm")
    # measured: sparse points 6.9, quarter 44.3, default 75.2 mm
    assert plane.heights[1] < 0.01 and reach["quarter"] < top - 0.01
    assert top < reach["default"] < top + 0.02


def test_plane_normals_within_a_few_degrees(ground):
    depth, normals = ground.view_depth()
    truth = ground.poses[0][:3, :3].T @ np.array([0.0, 0.0, 1.0])  # the plane's normal in the camera frame
    valid = depth > 0
    angles = np.degrees(np.arccos(np.clip(normals[valid] @ truth, -1, 1)))
    print(f"plane normals: median {np.median(angles):.2f} deg, p95 {np.percentile(angles, 95):.2f} deg")
    assert np.median(angles) < 1.3 and np.percentile(angles, 95) < 3.0  # measured 0.94 and 2.13 deg
    rays = dc.pixel_rays(ground.K, ground.width, ground.height)
    assert (np.einsum("ahw,hwa->hw", rays, normals)[valid] < 0).all()  # towards the camera
    assert (normals[~valid] == 0).all()


def test_normals_from_depth_of_an_exact_plane():
    K = intrinsics()
    rays = dc.pixel_rays(K, WIDTH, HEIGHT)
    normal = np.array([0.3, -0.4, -1.0]) / np.linalg.norm([0.3, -0.4, -1.0])
    depth = (-0.5 / np.einsum("a,ahw->hw", normal, rays)).astype(np.float32)  # n . X = -0.5, z = 1 rays
    depth[100:110, 100:110] = 0  # a hole
    normals = dc.normals_from_depth(depth, K)
    inner = normals[3:-3, 3:-3][depth[3:-3, 3:-3] > 0]
    assert np.abs(inner - normal).max() < 1e-3
    assert (normals[depth == 0] == 0).all()


# ---------------------------------------------------------------- geometric filter

def test_geometric_filter_drops_a_wrong_patch_and_keeps_the_rest(ground):
    rng = np.random.default_rng(5)
    depths = [d * (1 + rng.normal(0, 0.001, d.shape)).astype(np.float32) for d in ground.depths]
    wrong = depths[0].copy()
    wrong[100:140, 140:190] *= 1.05
    depths[0] = wrong
    neighbours = [[v for v in range(5) if v != view] for view in range(5)]
    filtered = dc.geometric_filter(depths, ground.K, ground.poses, neighbours, min_consistent=2)
    assert filtered[0] is not depths[0] and (depths[0] == wrong).all()  # new arrays, input untouched
    assert (filtered[0][100:140, 140:190] == 0).all()
    rest = np.ones(wrong.shape, bool)
    rest[98:142, 138:192] = False  # the patch, and a pixel of slack for the projections at its border
    kept = (filtered[0] > 0)[rest].mean()
    print(f"geometric filter: kept {kept:.1%} of the correct pixels of the reference")
    assert kept > 0.93  # measured 95.6 %
    # another view loses at most what the wrong patch covered: compare with the filter on clean maps
    depths[0] = ground.depths[0]
    clean = dc.geometric_filter(depths, ground.K, ground.poses, neighbours, min_consistent=2)
    assert (filtered[1] > 0).sum() >= 0.995 * (clean[1] > 0).sum()  # measured: none lost
    # one neighbour confirming is not enough where two are asked for
    assert not dc.geometric_filter(depths[:2], ground.K, ground.poses[:2], [[1], [0]], min_consistent=2)[0].any()


# ---------------------------------------------------------------- neighbours and depth range

def arc_of_cameras(angles_deg, distance=0.6):
    target = np.zeros(3)
    poses = []
    for angle in angles_deg:
        a = math.radians(angle)
        poses.append(look_at(distance * np.array([math.sin(a), -0.5 * math.cos(a), 0.8 * math.cos(a)]), target))
    return poses


@pytest.mark.parametrize("with_points", [True, False])
def test_choose_neighbours_keeps_usable_angles_in_preferred_order(with_points):
    angles = [0.0, 2.0, 9.0, 16.0, 26.0, 50.0]  # view 0 is the reference
    poses = arc_of_cameras(angles)
    points = np.random.default_rng(0).uniform(-0.05, 0.05, (400, 3)) if with_points else None
    K = intrinsics()
    chosen = dc.choose_neighbours(poses, points, count=10, min_angle_deg=5, max_angle_deg=35, K=K, width=WIDTH,
                                  height=HEIGHT)
    assert chosen[0] == [2, 3, 4]  # 2 and 50 degrees away are left out; nearest the preferred 10 first
    assert dc.choose_neighbours(poses, points, count=2, K=K, width=WIDTH, height=HEIGHT)[0] == [2, 3]
    assert all(view not in chosen[view] for view in range(len(poses)))


def test_depth_range_from_points_with_margin_and_fallback():
    K = intrinsics()
    pose = np.diag([1.0, -1.0, -1.0, 1.0])  # looking straight down from 1 m: x right, y down, z forward
    pose[2, 3] = 1.0
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(-0.1, 0.1, (2, 500)).T, rng.uniform(0.0, 0.5, 500)])  # z-depths 0.5-1
    near, far = dc.depth_range(K, pose, points, WIDTH, HEIGHT, margin=0.2)
    # the near end is the fifth-nearest point (TAIL_POINTS): a few points agree on it, no lone outlier
    assert near == pytest.approx(np.sort(1 - points[:, 2])[4] / 1.2, rel=1e-6)
    assert far == pytest.approx(np.percentile(1 - points[:, 2], 99) * 1.2, rel=1e-6)
    behind = points * [1, 1, -1] + [0, 0, 2.0]  # all behind the camera
    assert dc.depth_range(K, pose, behind, WIDTH, HEIGHT, fallback=(0.3, 3.0)) == (0.3, 3.0)
    assert dc.depth_range(K, pose, None, WIDTH, HEIGHT, fallback=(0.3, 3.0)) == (0.3, 3.0)


def test_dominant_plane_finds_the_ground_among_bars():
    rng = np.random.default_rng(2)
    ground = np.column_stack([rng.uniform(-0.5, 0.5, (2, 2000)).T, rng.normal(0, 0.0005, 2000)])
    bars = np.column_stack([rng.uniform(-0.5, 0.5, 600), rng.uniform(-0.01, 0.01, 600), rng.uniform(0.05, 0.07, 600)])
    points = np.vstack([ground, bars])
    plane = dc.dominant_plane(points, np.array([[0.0, -0.4, 0.5], [0.2, -0.3, 0.6]]))
    assert plane is not None and plane.normal @ [0, 0, 1] > 0.999  # towards the cameras
    assert plane.heights[0] < 0 and 0.07 < plane.heights[1] < 0.1
    assert dc.dominant_plane(rng.normal(0, 1, (500, 3)), np.zeros((1, 3)) + 5) is None  # no plane in a blob
    # As in SfM on a slab: bars hold 2 % of the sparse points; their heights must still be swept.
    few = np.vstack([ground, bars[:40]])
    plane = dc.dominant_plane(few, np.array([[0.0, -0.4, 0.5], [0.2, -0.3, 0.6]]))
    assert plane.heights[1] > 0.065


def test_options_name_a_wrong_sweep():
    with pytest.raises(UserError, match="stereo.sweep.*allowed: auto, scene, fronto, both"):
        dc.StereoOptions(sweep="sideways")


# ---------------------------------------------------------------- the whole thing, and timings

def test_dense_depth_maps_report_progress_match_one_view_at_a_time_filter_and_stop(ground, monkeypatch):
    calls = []
    maps = dc.dense_depth_maps(ground.images, ground.K, ground.poses, ground.points,
                               progress=lambda k, n: calls.append((k, n)))
    assert calls == [(k, 5) for k in range(1, 6)]
    monkeypatch.setattr(dc, "MAX_PARALLEL_VIEWS", 1)  # views swept one at a time give the same maps as at once
    assert dc.parallel_views() == 1
    for (depth, normal), (depth_alone, normal_alone) in zip(maps, dc.dense_depth_maps(ground.images, ground.K,
                                                                                      ground.poses, ground.points)):
        assert np.array_equal(depth, depth_alone) and np.array_equal(normal, normal_alone)
    assert len(maps) == 5
    for (depth, normals), truth in zip(maps, ground.depths):
        assert depth.shape == (HEIGHT, WIDTH) and depth.dtype == np.float32
        assert normals.shape == (HEIGHT, WIDTH, 3) and normals.dtype == np.float32
        valid = depth > 0
        # measured: valid 80.5-92.6 % of each view, every valid pixel within 1 %, unit normals to 6e-8
        assert valid.mean() > 0.75
        assert np.mean(relative_error(depth, truth)[valid] < 0.01) > 0.999
        assert np.linalg.norm(normals[valid], axis=1) == pytest.approx(1, abs=1e-6)
        assert (normals[~valid] == 0).all()
    with pytest.raises(KeyboardInterrupt):
        dc.dense_depth_maps(ground.images, ground.K, ground.poses, ground.points, should_stop=lambda: True)


def test_views_of_two_cameras_each_get_their_depth_through_their_own_lens_and_size(ground):
    """The cross of cameras with the side views a 1.3 times longer lens at 240 x 180 (as Export Labelled
    Sample hands over a scene's cameras): each map at its own size, its depth that of its own rays."""
    longer = intrinsics(240, 180)
    longer[0, 0] *= 1.3
    longer[1, 1] *= 1.3
    cameras = [(ground.K, WIDTH, HEIGHT) if k == 0 or k > 2 else (longer, 240, 180) for k in range(5)]
    rng = np.random.default_rng(0)
    renders = [render(ground_surfaces(), pose, K, w, h, rng) for pose, (K, w, h) in zip(ground.poses, cameras)]
    maps = dc.dense_depth_maps([r[0] for r in renders], [K for K, _, _ in cameras], ground.poses, ground.points)
    shares = []
    for (depth, _), (_, truth, _), (_, w, h) in zip(maps, renders, cameras):
        assert depth.shape == (h, w)
        valid = depth > 0
        shares.append(valid.mean())
        assert np.mean(relative_error(depth, truth)[valid] < 0.01) > 0.999
    # measured: 81.9-92.1 % of each view valid, every valid pixel within 1 %; the side views given the
    # shorter lens instead kept 23 % of their pixels, 41 % of those within 1 %
    assert min(shares) > 0.75, shares


def test_without_points_the_sweep_is_fronto_parallel_and_still_accurate(ground):
    maps = dc.dense_depth_maps(ground.images[:3], ground.K, ground.poses[:3], None,
                               dc.StereoOptions(neighbours=2, min_consistent=1))
    depth = maps[0][0]
    valid = depth > 0
    assert valid.mean() > 0.8  # measured 86.0 %
    assert np.mean(relative_error(depth, ground.depths[0])[valid] < 0.01) > 0.999  # measured all


@pytest.mark.parametrize("width, height", [(320, 240), (640, 480)])
def test_both_plane_families_on_a_cylinder_lying_on_the_ground(width, height):
    """One view with 4 neighbours, each plane family alone; seconds are printed for the record (speed
    lives in the benchmarks, not in asserts)."""
    radius = 0.05
    scene = Scene([Cylinder([0, 0, radius], [1, 0.3, 0], radius, Texture(2)), Plane([0, 0, 0], [0, 0, 1], Texture(3))],
                  target=[0, 0, radius], width=width, height=height)
    for sweep in ("scene", "fronto"):
        details = {}
        start = time.perf_counter()
        depth, _ = scene.view_depth(dc.StereoOptions(sweep=sweep), details=details)
        seconds = time.perf_counter() - start
        error = relative_error(depth, scene.depths[0])[depth > 0]
        print(f"{width} x {height}, {sweep} planes: {seconds:.2f} s per view, {details['planes']} planes, "
              f"valid {np.mean(depth > 0):.1%}, within 1 % {np.mean(error < 0.01):.2%}")
        assert np.mean(depth > 0) > 0.85  # measured 91.1-92.2 %
        assert np.mean(error < 0.01) > 0.985  # measured 98.9-99.6 % (flanks kept: see the cylinder test)


@pytest.mark.parametrize("count, keep", [(6, 3), (8, 4), (4, 2), (5, 1), (3, 3), (7, 2)])
def test_the_merged_score_is_the_mean_of_the_best_neighbours(count, keep):
    from rebar_synth.recon.stereo_matching import _mean_of_best

    scores = list(np.random.default_rng(count).normal(size=(count, 9, 7)).astype(np.float32))
    expected = np.sort(np.stack(scores), axis=0)[-keep:].mean(0)
    assert np.allclose(_mean_of_best(scores, keep), expected, atol=1e-6)


def test_a_point_seen_by_fewer_neighbours_than_are_kept_keeps_its_depth(ground):
    """All four neighbours kept: the reference's edges, which only some of them see, stay valid, judged by
    the mean of the neighbours that see them (a neighbour that does not scores 0)."""
    region = ground.surface[0] == 0
    depth, _ = ground.view_depth(dc.StereoOptions(keep_best=1.0))
    share, error = report("plane, all four neighbours kept", depth, ground.depths[0], region)
    only_where_all_see, _ = ground.view_depth(dc.StereoOptions(keep_best=1.0, min_seen=4))
    # measured: valid 91.7 % (the best two of four: 91.7 %); 70.1 % where all four must see a point
    assert share >= 0.88
    assert (only_where_all_see[region] > 0).mean() < share - 0.15
    assert np.mean(error < 0.01) >= 0.997
