"""CPU multi-view stereo: depth and normal maps per view where pycolmap's PatchMatch (CUDA only) cannot run.

What: for each reference view, a multi-view plane sweep against a few
neighbours, a per-pixel surface refinement and validity checks; then a
geometric filter across views and normals fitted to the depth.  The maps are
meant for pycolmap.stereo_fusion (core/dense.py writes them).

How a pixel is scored for a plane hypothesis: each neighbour is warped into
the reference by the plane's homography (cv2.warpPerspective); both images
were blurred slightly first (low-sample Cycles noise differs per view, the
texture does not: on the soil renders the correlation at the true depth rose
from 0.3 to 0.6) and normalised to zero local mean and unit local contrast.
The product with the reference is summed over 3 x 3 pixels, the neighbours'
scores are merged by the mean of the best half (an occluded neighbour drops
out), and the merged score is averaged edge-aware by a guided filter (He et
al.) with the reference as guide.  Winner-take-all and a parabola between
planes give the depth.

Plane families (measured on the 480 x 360 Cycles renders of a rebar mat over
soil in out/demo, against depth ray-cast from its spec):
* planes parallel to the dominant plane of the sparse points (the ground),
  over the points' height range: a slab is shallow, so 20-100 planes do, and
  windows on the ground and on lying bars see no perspective distortion.
  Valid ground pixels within 1 %, three views: 58, 75, 66 % with these
  planes (20-78 of them, 0.4-1.1 s), 45, 76, 6 % with fronto-parallel ones
  (112-256 planes, 1.5-3.1 s), which also left half as many ground pixels;
* fronto-parallel planes uniform in inverse depth: without sparse points,
  without a dominant plane, or for tall structures.
The refinement then sweeps each pixel's own surface (the depth map scaled by
a few steps, every pixel warped by its own depth with cv2.remap), which
follows curved surfaces: on a 10 cm cylinder the pixels off by more than 1 %
fell from 1.1 % to 0.3 %.

Known limit: ground pixels next to a bar, whose window holds the bar's edge,
take the bar's depth ("fattening", 4-8 px wide on weakly textured soil, about
a fifth of the valid pixels of the demo).  The views agree on those points,
so neither the geometric filter nor the fusion removes them.

Pixel convention: pixel (i, j) covers [i, i + 1] x [j, j + 1]; depth (i, j)
is the z-depth of the ray through its centre (i + 0.5, j + 0.5), as in
cameras.py.  OpenCV's warps put pixel centres at integers, hence the
half-pixel shift in ``_Source``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from ..common.errors import UserError
from .planes import ransac_plane

SWEEPS = ("auto", "scene", "fronto", "both")


NEAR_PERCENTILE = 0.1  # of the sparse points: bars are a thin tail of them (see depth_range)


@dataclass(frozen=True)
class StereoOptions:
    """Dense stereo settings; the defaults are the measured choices (2 cores, 320 x 240 to 640 x 480)."""

    # neighbour selection
    neighbours: int = 4  # views matched against each reference
    min_angle_deg: float = 5.0  # usable triangulation angles
    max_angle_deg: float = 35.0
    preferred_angle_deg: float = 10.0  # closer views won over wider ones on the renders
    # matching
    # px of Gaussian blur before matching.  1.0 suited 8-sample renders without a denoiser; on the
    # FAST-denoised drafts (16 walk views of the default slab, 640x480) 0.3 took the share of fused
    # points within 2 mm of the truth from 0.92 to 0.97 and of bar points from 0.48 to 0.54.
    smooth_sigma: float = 0.3
    # The windows are kept inside a bar: a thin bar (7-9 px across at the slab default) whose windows
    # reach the textured ground takes the ground's depth (with 5 px and radius 5, 42 % of its valid
    # pixels lay over 5 mm behind the bar, a quarter over 74 mm: on the ground).  Slab default,
    # 48 views, fused (completeness at 2 mm, of the bars, precision):
    # normalisation 5 px and guide radius 5: 83.6 %, 33.1 %, 0.953; 5 and 3: 81.9 %, 39.9 %, 0.944;
    # 3 and 5: 84.7 %, 35.6 %, 0.962; 3 and 3: 83.2 %, 44.8 %, 0.955; 3 and 2: 81.6 %, 48.8 %, 0.954.
    # A 1 px match window instead of 3: 78.8 %, 38.1 %, 0.909 (with 5 and 3).
    norm_window: int = 3  # px, local mean and contrast normalisation
    match_window: int = 3  # px, normalised products summed per neighbour
    keep_best: float = 0.5  # share of the neighbours whose scores are averaged
    guide_radius: int = 3  # px, edge-aware aggregation of the merged score
    guide_eps: float = 1e-3  # guided filter regulariser, guide in [0, 1]
    # the sweep
    sweep: str = "auto"  # "auto": scene planes when the points have a dominant plane, fronto otherwise
    step_px: float = 1.5  # largest motion of any neighbour pixel between adjacent planes
    max_planes: int = 256  # per family
    tall_ratio: float = 0.3  # "auto" adds fronto planes when the height range exceeds this share of the near depth
    fronto_advantage: float = 0.1  # score a fronto plane needs over the scene plane to replace it
    refine: int = 1  # rounds of per-pixel surface refinement (0: none; each round adds noise on flat ground)
    refine_step_px: float = 1.0
    # validity
    min_texture: float = 1.0  # gray levels of local contrast in the (blurred) reference
    min_score: float = 0.1
    min_curvature: float = 0.002  # of the score between planes: flat maxima are ambiguous
    max_incidence_deg: float = 75.0  # between the ray and the fitted normal
    normal_window: int = 9  # px, plane fit for normals (7: 1.6 deg median error on a plane, 9: 1.3)
    # geometric filter
    min_consistent: int = 2  # neighbours whose depth must confirm a pixel
    max_relative_error: float = 0.01
    max_reprojection_px: float = 1.5

    def __post_init__(self):
        if self.sweep not in SWEEPS:
            raise UserError(f"{self.sweep!r} is not a sweep; allowed: {', '.join(SWEEPS)}", field="stereo.sweep")
        if self.neighbours < 1:
            raise UserError(f"{self.neighbours} neighbours; allowed: 1 or more", field="stereo.neighbours")


# ---------------------------------------------------------------- geometry

def to_gray(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim == 3:
        image = cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2GRAY)
    return image.astype(np.float32)


def pixel_rays(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """3 x H x W camera rays K^-1 (i + 0.5, j + 0.5, 1) through the pixel centres (z = 1)."""
    i, j = np.meshgrid(np.arange(width, dtype=np.float64) + 0.5, np.arange(height, dtype=np.float64) + 0.5)
    return np.einsum("ab,bhw->ahw", np.linalg.inv(K), np.stack([i, j, np.ones_like(i)]))


def relative_pose(ref_to_world: np.ndarray, src_to_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R, t with X_src = R X_ref + t (camera frames)."""
    T = np.linalg.inv(src_to_world) @ ref_to_world
    return T[:3, :3], T[:3, 3]


def project(points: np.ndarray, K: np.ndarray, camera_to_world: np.ndarray):
    """Continuous pixel coordinates (centres at +0.5) and z-depth of N x 3 world points."""
    cam = (points - camera_to_world[:3, 3]) @ camera_to_world[:3, :3]
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (cam @ K.T)[:, :2] / z[:, None]
    return uv, z


def _to_world(camera_points: np.ndarray, camera_to_world: np.ndarray) -> np.ndarray:
    """N x 3 world points from 3 x N camera-frame points."""
    return (camera_to_world[:3, :3] @ camera_points).T + camera_to_world[:3, 3]


def _in_view(points, K, camera_to_world, width, height, cone_deg=35.0) -> np.ndarray:
    """Which points lie in the view's frustum (without intrinsics: in a cone around its axis)."""
    if K is None or width is None or height is None:
        direction = points - camera_to_world[:3, 3]
        cos = direction @ camera_to_world[:3, 2] / np.maximum(np.linalg.norm(direction, axis=1), 1e-12)
        return cos > math.cos(math.radians(cone_deg))
    uv, z = project(points, K, camera_to_world)
    return (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < width) & (uv[:, 1] >= 0) & (uv[:, 1] < height)


# ---------------------------------------------------------------- neighbours, depth range, dominant plane

def choose_neighbours(camera_to_world: list[np.ndarray], points: np.ndarray | None, count: int,
                      min_angle_deg: float = 5.0, max_angle_deg: float = 35.0, K: np.ndarray | None = None,
                      width: int | None = None, height: int | None = None,
                      preferred_angle_deg: float = 10.0) -> list[list[int]]:
    """Per view, up to ``count`` other views that overlap it best at a usable triangulation angle.

    With sparse points (like COLMAP's source-image choice): a pair's angle is
    the median triangulation angle of the points both views see; pairs with
    it outside [min, max] are left out; the rest are ranked by the number of
    shared points times a preference for ``preferred_angle_deg``.  Without
    points: the angle where the two optical axes pass closest, ranked by the
    same preference.  A point is seen by a view when it projects into the
    image (K, width and height given) or lies within 35 degrees of its axis.
    """
    poses = [np.asarray(p, float) for p in camera_to_world]
    if points is not None and len(points):
        return _neighbours_by_points(poses, np.asarray(points, float), count, min_angle_deg, max_angle_deg, K,
                                     width, height, preferred_angle_deg)
    looked_at = _looked_at(poses)
    chosen = []
    for i, a in enumerate(poses):
        candidates = []
        for j, b in enumerate(poses):
            if j == i:
                continue
            meet = _axes_meeting_point(a, b)
            if meet is None:  # parallel axes (a camera moved sideways): where all the views look
                meet = looked_at[i]
            if meet is None:
                continue
            angle = _angle_deg(meet - a[:3, 3], meet - b[:3, 3])
            if min_angle_deg <= angle <= max_angle_deg:
                candidates.append((_angle_preference(angle, preferred_angle_deg), j))
        chosen.append([j for _, j in sorted(candidates, key=lambda c: (-c[0], c[1]))[:count]])
    return chosen


def _neighbours_by_points(poses, points, count, min_angle_deg, max_angle_deg, K, width, height, preferred):
    rng = np.random.default_rng(0)
    if len(points) > 5000:  # the medians need no more; keeps 80 views under a second
        points = points[rng.choice(len(points), 5000, replace=False)]
    centres = np.array([p[:3, 3] for p in poses])
    seen = np.array([_in_view(points, K, p, width, height) for p in poses])
    shared_counts = seen.astype(np.int32) @ seen.T.astype(np.int32)
    directions = points[None] - centres[:, None]  # views x points x 3
    directions /= np.linalg.norm(directions, axis=2, keepdims=True)
    chosen = []
    for i in range(len(poses)):
        candidates = []
        for j in range(len(poses)):
            if j == i or shared_counts[i, j] < 3:
                continue
            shared = seen[i] & seen[j]
            cos = np.einsum("ij,ij->i", directions[i, shared], directions[j, shared])
            angle = math.degrees(math.acos(float(np.clip(np.median(cos), -1, 1))))
            if min_angle_deg <= angle <= max_angle_deg:
                candidates.append((shared_counts[i, j] * _angle_preference(angle, preferred), j))
        chosen.append([j for _, j in sorted(candidates, key=lambda c: (-c[0], c[1]))[:count]])
    return chosen


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1, 1))))


def _axes_meeting_point(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """Midpoint of the closest approach of two optical axes, if it lies in front of both cameras."""
    ca, da, cb, db = a[:3, 3], a[:3, 2], b[:3, 3], b[:3, 2]
    w = ca - cb
    d = da @ db
    denominator = 1 - d * d
    if denominator < 1e-9:
        return None
    s = (d * (db @ w) - (da @ w)) / denominator
    t = ((db @ w) - d * (da @ w)) / denominator
    if s <= 0 or t <= 0:
        return None
    return (ca + s * da + cb + t * db) / 2


def _angle_preference(angle_deg: float, preferred_deg: float) -> float:
    """1 at the preferred triangulation angle, 1/2 at twice or half of it."""
    return 1.0 / (1.0 + math.log2(max(angle_deg, 1e-6) / preferred_deg) ** 2)


def depth_range(K: np.ndarray, camera_to_world: np.ndarray, points: np.ndarray | None, width: int, height: int,
                margin: float = 0.2, fallback: tuple[float, float] = (0.1, 10.0),
                min_points: int = 10) -> tuple[float, float]:
    """Near and far z-depth to sweep: the 0.1th and 99th percentile of the points in view, widened.

    The near end reaches far into the tail: bars hold 2 % of a slab's sparse points (the ground gives
    SfM its features), and a 1st percentile cut them out of the sweep.

    Both ends widen by ``margin`` (near / (1 + margin), far * (1 + margin)); with fewer than
    ``min_points`` points in view, ``fallback`` is returned.
    """
    if points is None or len(points) == 0:
        return fallback
    points, pose = np.asarray(points, float), np.asarray(camera_to_world, float)
    inside = _in_view(points, K, pose, width, height)
    if inside.sum() < min_points:
        return fallback
    _, z = project(points[inside], K, pose)
    near, far = np.percentile(z, [NEAR_PERCENTILE, 99])
    return float(near / (1 + margin)), float(far * (1 + margin))


@dataclass(frozen=True)
class ScenePlane:
    """The dominant plane of the sparse points (the ground)."""

    normal: np.ndarray  # unit, towards the cameras
    heights: tuple[float, float]  # range of n . X to sweep: the points' 1st-99th percentile, widened
    inlier_share: float


def dominant_plane(points: np.ndarray | None, camera_centres: np.ndarray, iterations: int = 300,
                   min_share: float = 0.25, seed: int = 0) -> ScenePlane | None:
    """RANSAC plane through the sparse points, or None when no plane holds ``min_share`` of them.

    The inlier distance is 0.5 % of the median camera-to-point distance, so the model's frame and
    scale (an SfM model or meters) do not matter.
    """
    if points is None or len(points) < 20:
        return None
    points = np.asarray(points, float)
    camera_centres = np.asarray(camera_centres, float).reshape(-1, 3)
    tolerance = 0.005 * float(np.median(np.linalg.norm(points - camera_centres.mean(0), axis=1)))
    found = ransac_plane(points, tolerance, iterations, seed)
    if found is None or found[2].mean() < min_share:
        return None
    normal, _, inliers = found
    centre = points[inliers].mean(0)
    if np.median(camera_centres @ normal) < centre @ normal:
        normal = -normal
    # The high end (towards the cameras: the bars over the ground) reaches far into the tail, as in
    # depth_range: with the 99th percentile the sweep stopped at the ground and no bar was matched.
    low, high = np.percentile(points @ normal, [1, 100 - NEAR_PERCENTILE])
    widen = 0.1 * (high - low) + 2 * tolerance
    return ScenePlane(normal, (float(low - widen), float(high + widen)), float(inliers.mean()))


# ---------------------------------------------------------------- matching

def _box(a, window):
    return cv2.boxFilter(a, -1, (window, window), borderType=cv2.BORDER_REFLECT)


def _normalised(gray, window):
    """Zero local mean, unit local contrast (regularised by 1 gray level), and the contrast itself."""
    mean = _box(gray, window)
    var = np.maximum(_box(gray * gray, window) - mean * mean, 0)
    return ((gray - mean) / np.sqrt(var + 1.0)).astype(np.float32), np.sqrt(var)


_CENTRE_SHIFT = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])  # OpenCV index -> our coordinates


@dataclass
class _Source:
    """A neighbour: its normalised image and the plane-induced homography K (R + t m^T) K^-1 in OpenCV indices.

    A plane is m with m . X = 1 in the reference camera frame, so a pixel's inverse depth is m . ray.
    """

    norm: np.ndarray
    rotation: np.ndarray  # 3 x 3: where a reference pixel lands at infinite depth
    translation: np.ndarray  # 3: what a unit of inverse depth adds
    inverse_K: np.ndarray  # OpenCV index -> camera ray

    def homography(self, plane: np.ndarray) -> np.ndarray:
        return self.rotation + np.outer(self.translation, plane @ self.inverse_K)

    def landing(self, rho: np.ndarray):
        """Neighbour (u, v) indices and homogeneous w where each reference pixel lands at inverse depth rho."""
        h, w = rho.shape
        v_ref, u_ref = np.mgrid[0:h, 0:w].astype(np.float32)
        x = [np.float32(r[0]) * u_ref + np.float32(r[1]) * v_ref + np.float32(r[2]) + np.float32(t) * rho
             for r, t in zip(self.rotation, self.translation)]
        with np.errstate(divide="ignore", invalid="ignore"):
            return x[0] / x[2], x[1] / x[2], x[2]


def _source(norm, K, ref_pose, src_pose) -> _Source:
    R, t = relative_pose(ref_pose, src_pose)
    to_index = np.linalg.inv(_CENTRE_SHIFT)
    inverse_K = np.linalg.inv(K) @ _CENTRE_SHIFT
    return _Source(norm, to_index @ K @ R @ inverse_K, to_index @ K @ t, inverse_K)


def _warp_plane(src: _Source, plane: np.ndarray) -> np.ndarray:
    """The neighbour sampled where each reference pixel's ray meets the plane (0 outside the neighbour)."""
    h, w = src.norm.shape
    return cv2.warpPerspective(src.norm, src.homography(plane), (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def _warp_depth(src: _Source, rho: np.ndarray) -> np.ndarray:
    """The neighbour sampled where each reference pixel's ray reaches its own inverse depth."""
    u, v, _ = src.landing(rho)
    return cv2.remap(src.norm, u.astype(np.float32), v.astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)


class _Guided:
    """Guided filter (He et al.) with a fixed gray guide: edge-aware averaging of score maps."""

    def __init__(self, guide, radius, eps):
        self.window = 2 * radius + 1
        self.guide = (guide / 255.0).astype(np.float32)
        self.mean = _box(self.guide, self.window)
        self.inverse_var = 1.0 / (np.maximum(_box(self.guide * self.guide, self.window) - self.mean ** 2, 0) + eps)

    def __call__(self, p):
        mean_p = _box(p, self.window)
        a = (_box(self.guide * p, self.window) - self.mean * mean_p) * self.inverse_var
        b = mean_p - a * self.mean
        return _box(a, self.window) * self.guide + _box(b, self.window)


def _mean_of_best(scores: list[np.ndarray], keep: int) -> np.ndarray:
    """Per pixel, the mean of the ``keep`` highest scores."""
    if keep >= len(scores):
        return sum(scores[1:], scores[0]) / len(scores)
    if keep == 1:
        return np.maximum.reduce(scores)
    if len(scores) == 4 and keep == 2:  # the common case, by pairwise comparisons instead of a sort
        high_a, low_a = np.maximum(scores[0], scores[1]), np.minimum(scores[0], scores[1])
        high_b, low_b = np.maximum(scores[2], scores[3]), np.minimum(scores[2], scores[3])
        top = np.maximum(high_a, high_b)
        top += np.maximum(np.minimum(high_a, high_b), np.maximum(low_a, low_b))
        return top * 0.5
    return np.sort(np.stack(scores), axis=0)[-keep:].mean(0)


class _Matcher:
    """Scores of one reference against its neighbours, for plane hypotheses or per-pixel depths."""

    def __init__(self, images, ref, neighbours, K, camera_to_world, options: StereoOptions):
        grays = [to_gray(images[i]) for i in [ref, *neighbours]]
        if options.smooth_sigma > 0:
            grays = [cv2.GaussianBlur(g, (0, 0), options.smooth_sigma) for g in grays]
        self.reference, self.texture = _normalised(grays[0], options.norm_window)
        self.sources = [_source(_normalised(g, options.norm_window)[0], K, camera_to_world[ref], camera_to_world[n])
                        for g, n in zip(grays[1:], neighbours)]
        self.guided = _Guided(grays[0], options.guide_radius, options.guide_eps)
        self.keep = max(1, int(round(len(self.sources) * options.keep_best)))
        self.window = options.match_window

    def _merge(self, warped) -> np.ndarray:
        scores = [_box(self.reference * w, self.window) for w in warped]
        return self.guided(_mean_of_best(scores, self.keep))

    def plane(self, m: np.ndarray) -> np.ndarray:
        return self._merge(_warp_plane(s, m) for s in self.sources)

    def depth(self, rho: np.ndarray) -> np.ndarray:
        return self._merge(_warp_depth(s, rho) for s in self.sources)

    def seen_by(self, rho: np.ndarray, margin: float) -> np.ndarray:
        """How many neighbours see each pixel's point, ``margin`` px inside their border."""
        h, w = rho.shape
        count = np.zeros((h, w), np.int32)
        for s in self.sources:
            u, v, z = s.landing(rho)
            with np.errstate(invalid="ignore"):
                count += (z > 0) & (u >= margin) & (u <= w - 1 - margin) & (v >= margin) & (v <= h - 1 - margin)
        return count

    def longest_motion(self, shape, plane_a, plane_b) -> float:
        """Largest pixel motion in any neighbour between two planes, probed on a 9 x 9 grid."""
        h, w = shape
        xs, ys = np.meshgrid(np.linspace(0, w - 1, 9), np.linspace(0, h - 1, 9))
        grid = np.stack([xs.ravel(), ys.ravel(), np.ones(xs.size)])
        longest = 0.0
        for s in self.sources:
            a, b = s.homography(plane_a) @ grid, s.homography(plane_b) @ grid
            ahead = (a[2] > 0) & (b[2] > 0)
            if ahead.any():
                longest = max(longest, float(np.hypot(*(a[:2] / a[2] - b[:2] / b[2]))[ahead].max()))
        return longest


# ---------------------------------------------------------------- the sweep

@dataclass
class _Family:
    """Planes m = scale * direction for the scales swept; ``cosine`` = direction . ray per pixel."""

    direction: np.ndarray
    scales: np.ndarray
    cosine: np.ndarray


@dataclass
class _Winner:
    score: np.ndarray
    rho: np.ndarray  # inverse depth, 0 where no maximum inside the range
    curvature: np.ndarray  # of the score at the maximum, per plane step (positive)


def _family(direction, low, high, rays, matcher: _Matcher, options, min_planes=7) -> _Family | None:
    """Planes between scales ``low`` and ``high`` spaced so that no neighbour pixel moves over step_px.

    A range too shallow for ``min_planes`` planes is widened about its middle: the best plane must
    have neighbours on both sides for the parabola.
    """
    direction = np.asarray(direction, float)
    cosine = np.einsum("a,ahw->hw", direction, rays).astype(np.float32)
    motion = matcher.longest_motion(cosine.shape, low * direction, high * direction)
    if not motion > 0:
        return None
    if motion < (min_planes - 1) * options.step_px:
        middle, half = (low + high) / 2, (high - low) / 2 * (min_planes - 1) * options.step_px / motion
        low, high, motion = middle - half, middle + half, (min_planes - 1) * options.step_px
    count = int(np.clip(math.ceil(motion / options.step_px) + 1, 3, options.max_planes))
    return _Family(direction, np.linspace(low, high, count), cosine)


def _families(ref_pose, rays, matcher, depth_min, depth_max, scene: ScenePlane | None, options) -> list[_Family]:
    """The scene-aligned family first (when there is a scene plane), then fronto-parallel if asked or needed."""
    families = []
    fronto = options.sweep in ("fronto", "both") or (options.sweep == "auto" and scene is None)
    if scene is not None and options.sweep != "fronto":
        # the world plane n . X = h is (R^T n) . X_cam = h - n . C in the camera: m = (R^T n) / (h - n . C)
        direction = ref_pose[:3, :3].T @ scene.normal
        centre = float(scene.normal @ ref_pose[:3, 3])
        offsets = [h - centre for h in scene.heights]
        family = None
        # a camera within the height range (beside a column) would need planes through itself
        if offsets[0] * offsets[1] > 0 and min(abs(o) for o in offsets) > 0.1 * depth_min:
            low, high = sorted(1.0 / o for o in offsets)
            family = _family(direction, low, high, rays, matcher, options)
        if family is not None:
            families.append(family)
        tall = scene.heights[1] - scene.heights[0] > options.tall_ratio * depth_min
        fronto |= options.sweep == "auto" and (family is None or tall)
    if fronto or not families:
        family = _family(np.array([0.0, 0.0, 1.0]), 1.0 / depth_max, 1.0 / depth_min, rays, matcher, options)
        if family is not None:
            families.append(family)
    return families


def _sweep(family: _Family, score_plane, rho_limits) -> _Winner:
    """Winner-take-all over the family's planes, refined by a parabola through the best and its neighbours."""
    shape = family.cosine.shape
    best = np.full(shape, -np.inf, np.float32)
    best_k = np.full(shape, -10, np.int32)
    left = np.full(shape, -np.inf, np.float32)
    right = np.full(shape, -np.inf, np.float32)
    previous = np.full(shape, -np.inf, np.float32)
    for k, scale in enumerate(family.scales):
        score = score_plane(scale * family.direction)
        rho = family.cosine * np.float32(scale)
        score[(rho < rho_limits[0]) | (rho > rho_limits[1])] = -np.inf
        right = np.where(best_k == k - 1, score, right)
        better = score > best
        left = np.where(better, previous, left)
        right = np.where(better, -np.inf, right)
        best_k = np.where(better, k, best_k)
        best = np.where(better, score, best)
        previous = score
    with np.errstate(invalid="ignore"):  # -inf neighbours (the range's ends) give nan: not peaked
        curvature = left + right - 2 * best
    peaked = np.isfinite(curvature) & (curvature < 0)  # a maximum inside the range, not at its end
    with np.errstate(divide="ignore", invalid="ignore"):
        offset = np.clip(np.where(peaked, 0.5 * (left - right) / curvature, 0.0), -0.5, 0.5)
    step = family.scales[1] - family.scales[0]
    rho = family.cosine * (family.scales[0] + (best_k + offset) * step)
    return _Winner(np.where(peaked, best, -np.inf).astype(np.float32), np.where(peaked, rho, 0).astype(np.float32),
                   np.where(peaked, -curvature, 0).astype(np.float32))


def _combine(winners: list[_Winner], advantage: float) -> _Winner:
    """Per pixel, the first family's winner unless a later one scores ``advantage`` more.

    More planes give more chances of a spurious maximum: with the fronto family free to win, the
    ground of a low demo view agreed within 1 % on 34 % of its pixels instead of 66 %.
    """
    result = winners[0]
    for other in winners[1:]:
        take = other.score > result.score + advantage
        result = _Winner(np.where(take, other.score, result.score), np.where(take, other.rho, result.rho),
                         np.where(take, other.curvature, result.curvature))
    return result


def _refine(result: _Winner, matcher: _Matcher, step_px: float, span: int = 2) -> _Winner:
    """Sweep each pixel's own surface: the (median-smoothed) depth map scaled by -span..span relative steps.

    A plane window distorts on curved and slanted surfaces; warping each pixel by its own depth
    follows the surface found so far.  Steps of 1 px beat 0.5 px (the parabola through finer
    steps is noisier).
    """
    rho = cv2.medianBlur(_fill_holes(result.rho), 3)
    typical = float(np.median(rho[rho > 0])) if (rho > 0).any() else 1.0
    motion_per_percent = matcher.longest_motion(rho.shape, np.array([0, 0, typical]), np.array([0, 0, typical * 1.01]))
    step = 0.01 * step_px / max(motion_per_percent, 1e-9)
    offsets = np.arange(-span, span + 1)
    scores = np.stack([matcher.depth((rho * (1 + k * step)).astype(np.float32)) for k in offsets])
    best = np.clip(np.argmax(scores, 0), 1, len(offsets) - 2)
    inner = np.argmax(scores, 0) == best
    s0, s1, s2 = (np.take_along_axis(scores, (best + d)[None], 0)[0] for d in (-1, 0, 1))
    curvature = s0 + s2 - 2 * s1
    with np.errstate(divide="ignore", invalid="ignore"):
        offset = np.clip(np.where(curvature < 0, 0.5 * (s0 - s2) / curvature, 0), -0.5, 0.5)
    refined = np.where(inner, rho * (1 + (offsets[best] + offset) * step), rho)
    found = result.rho > 0
    return _Winner(np.where(found, np.where(inner, s1, scores[span]), -np.inf).astype(np.float32),
                   np.where(found, refined, 0).astype(np.float32), result.curvature)


def _fill_holes(rho: np.ndarray, rounds: int = 8) -> np.ndarray:
    """Inverse depth with holes grown over from their neighbours, so windows near a hole warp sensibly."""
    filled = rho.copy()
    for _ in range(rounds):
        holes = filled <= 0
        if not holes.any():
            break
        filled[holes] = cv2.dilate(filled, np.ones((3, 3), np.uint8))[holes]
    return filled


def view_depth(ref: int, images: list[np.ndarray], K: np.ndarray, camera_to_world: list[np.ndarray],
               neighbours: list[int], depth_min: float, depth_max: float, options: StereoOptions = StereoOptions(),
               scene: ScenePlane | None = None, details: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Depth (z, float32, 0 = invalid) and normal map (camera frame, towards the camera) of view ``ref``.

    ``scene`` (from ``dominant_plane``) enables the scene-aligned planes; without it the sweep is
    fronto-parallel between ``depth_min`` and ``depth_max``.  ``details``, when a dict, receives
    the per-pixel score, curvature and texture and the plane count per family (diagnostics).
    """
    h, w = np.asarray(images[ref]).shape[:2]
    if not neighbours:
        return np.zeros((h, w), np.float32), np.zeros((h, w, 3), np.float32)
    poses = [np.asarray(p, float) for p in camera_to_world]
    rays = pixel_rays(K, w, h)
    matcher = _Matcher(images, ref, neighbours, K, poses, options)
    families = _families(poses[ref], rays, matcher, depth_min, depth_max, scene, options)
    if not families:  # the neighbours do not move against the reference (no baseline)
        return np.zeros((h, w), np.float32), np.zeros((h, w, 3), np.float32)
    rho_limits = (1.0 / depth_max, 1.0 / depth_min)
    result = _combine([_sweep(f, matcher.plane, rho_limits) for f in families], options.fronto_advantage)
    for _ in range(options.refine):
        result = _refine(result, matcher, options.refine_step_px)
    valid = (result.rho > 0) & (result.score >= options.min_score) & (result.curvature >= options.min_curvature)
    valid &= matcher.texture >= options.min_texture
    valid &= matcher.seen_by(result.rho, options.norm_window // 2 + options.match_window // 2) >= matcher.keep
    border = options.guide_radius  # the aggregation window is mirrored there, and it showed in the errors
    if border > 0:
        valid[:border], valid[-border:], valid[:, :border], valid[:, -border:] = False, False, False, False
    depth = np.where(valid, 1.0 / np.where(valid, result.rho, 1.0), 0).astype(np.float32)
    normals = normals_from_depth(depth, K, options.normal_window)
    depth, normals = drop_grazing(depth, normals, rays, options.max_incidence_deg)
    if details is not None:
        details.update(score=result.score, curvature=result.curvature, texture=matcher.texture,
                       planes=[len(f.scales) for f in families])
    return depth, normals


def drop_grazing(depth: np.ndarray, normals: np.ndarray, rays: np.ndarray, max_incidence_deg: float):
    """Depth and normals with the pixels seen at more than ``max_incidence_deg`` from their normal zeroed.

    Plane windows distort on grazing surfaces (a bar's flanks).  On a 10 cm cylinder the share of
    pixels off by more than 1 % was 0.1 % below 50 degrees, 1.5 % at 50-60, 13 % at 60-70, 35 % at
    70-80.  On the demo renders 75 rather than 80 degrees kept 63 % instead of 74 % of the bar
    pixels, 88.1 % instead of 87.4 % of them within 1 %: the bars are thin, and their fitted
    normals lean where the window reaches the ground.
    """
    cosine = -np.einsum("ahw,hwa->hw", rays, normals) / np.linalg.norm(rays, axis=0)
    keep = (depth > 0) & (cosine >= math.cos(math.radians(max_incidence_deg)))
    return np.where(keep, depth, 0).astype(np.float32), np.where(keep[..., None], normals, 0).astype(np.float32)


# ---------------------------------------------------------------- filtering and normals

def geometric_filter(depths: list[np.ndarray], K: np.ndarray, camera_to_world: list[np.ndarray],
                     neighbours: list[list[int]], max_relative_error: float = 0.01, min_consistent: int = 2,
                     max_reprojection_px: float = 1.5) -> list[np.ndarray]:
    """New depth maps keeping only the pixels that at least ``min_consistent`` neighbours confirm.

    A pixel's point is projected into a neighbour; the neighbour's depth at that pixel must agree
    within ``max_relative_error`` of the projected depth, and the neighbour's own point there,
    projected back, must land within ``max_reprojection_px`` of the pixel's centre.
    """
    h, w = depths[0].shape
    poses = [np.asarray(p, float) for p in camera_to_world]
    rays = pixel_rays(K, w, h).reshape(3, -1)
    columns, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    centres = np.stack([columns.ravel(), rows.ravel()], 1)
    filtered = []
    for view, depth in enumerate(depths):
        flat = np.asarray(depth, np.float32).ravel()
        has = np.flatnonzero(flat > 0)
        world = _to_world(rays[:, has] * flat[has], poses[view])
        votes = np.zeros(len(has), np.int32)
        for other in neighbours[view]:
            votes += _confirmed(world, centres[has], depths[other], K, poses[other], poses[view], rays,
                                max_relative_error, max_reprojection_px)
        kept = np.zeros_like(flat)
        confirmed = has[votes >= min_consistent]
        kept[confirmed] = flat[confirmed]
        filtered.append(kept.reshape(h, w))
    return filtered


def _confirmed(world, pixel_centres, other_depth, K, other_pose, own_pose, rays, max_relative_error,
               max_reprojection_px) -> np.ndarray:
    """Which of the world points the other view's depth map confirms (depth, then forward-backward)."""
    h, w = other_depth.shape
    uv, z = project(world, K, other_pose)
    with np.errstate(invalid="ignore"):
        column, row = np.floor(uv[:, 0]), np.floor(uv[:, 1])
        inside = (z > 0) & (column >= 0) & (column < w) & (row >= 0) & (row < h)
    index = np.where(inside, row * w + column, 0).astype(np.int64)
    found = np.asarray(other_depth, np.float32).ravel()[index]
    agree = inside & (found > 0) & (np.abs(found - z) <= max_relative_error * np.abs(z))
    back, _ = project(_to_world(rays[:, index] * found, other_pose), K, own_pose)
    with np.errstate(invalid="ignore"):
        agree &= np.hypot(*(back - pixel_centres).T) <= max_reprojection_px
    return agree


def normals_from_depth(depth: np.ndarray, K: np.ndarray, window: int = 9) -> np.ndarray:
    """Unit normals (camera frame, pointing at the camera) of planes fitted to the depth in a window.

    A plane n . X = d seen along ray r = K^-1 (u, v, 1) has inverse depth 1/z = (n / d) . r, linear in
    the ray, so a least-squares fit of 1/z over the window's valid pixels (box-filtered moments)
    gives n up to scale.  Pixels with under half their window valid get zeros.
    """
    h, w = depth.shape
    rays = pixel_rays(K, w, h)
    valid = (depth > 0).astype(np.float64)
    rho = np.where(depth > 0, 1.0 / np.where(depth > 0, depth, 1.0), 0.0)
    mx, my = rays[0].mean(), rays[1].mean()
    x, y = rays[0] - mx, rays[1] - my  # centred: better conditioned moments

    def box(a):
        return cv2.boxFilter(a, -1, (window, window), normalize=False, borderType=cv2.BORDER_CONSTANT)

    s1, sx, sy, sxx, sxy, syy = (box(valid * a) for a in (1.0, x, y, x * x, x * y, y * y))
    sr, sxr, syr = box(rho), box(rho * x), box(rho * y)
    # normal equations [[sxx sxy sx] [sxy syy sy] [sx sy s1]] (alpha beta gamma) = (sxr syr sr), solved by
    # the adjugate: the determinant (>= 0, the matrix is a Gram matrix) only scales the direction
    c11, c12, c13 = syy * s1 - sy * sy, sx * sy - sxy * s1, sxy * sy - syy * sx
    c22, c23, c33 = sxx * s1 - sx * sx, sxy * sx - sxx * sy, sxx * syy - sxy * sxy
    determinant = sxx * c11 + sxy * c12 + sx * c13
    alpha = c11 * sxr + c12 * syr + c13 * sr
    beta = c12 * sxr + c22 * syr + c23 * sr
    gamma = c13 * sxr + c23 * syr + c33 * sr
    # 1/z = alpha (x - mx) + beta (y - my) + gamma, and n . ray = -d / z < 0 points back at the camera
    normals = -np.stack([alpha, beta, gamma - alpha * mx - beta * my], -1)
    ok = (depth > 0) & (s1 >= 0.5 * window * window) & (determinant > 0)
    length = np.linalg.norm(normals, axis=-1, keepdims=True)
    ok &= length[..., 0] > 0
    return np.where(ok[..., None], normals / np.where(length > 0, length, 1), 0).astype(np.float32)


# ---------------------------------------------------------------- all views

def dense_depth_maps(images: list[np.ndarray], K: np.ndarray, camera_to_world: list[np.ndarray],
                     points: np.ndarray | None = None, options: StereoOptions = StereoOptions(),
                     progress: Callable[[int, int], None] | None = None,
                     should_stop: Callable[[], bool] | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Filtered (depth, normal) maps of every view: neighbours, depth ranges, sweeps, geometric filter, normals.

    ``points`` are sparse world points (SfM); without them the sweep is fronto-parallel and the depth
    range comes from where the optical axes meet.  ``progress(k, n)`` is called after each view;
    ``should_stop()`` returning True raises KeyboardInterrupt before the next view.
    """
    n = len(images)
    h, w = np.asarray(images[0]).shape[:2]
    poses = [np.asarray(p, float) for p in camera_to_world]
    points = None if points is None or len(points) == 0 else np.asarray(points, float).reshape(-1, 3)
    neighbours = choose_neighbours(poses, points, options.neighbours, options.min_angle_deg, options.max_angle_deg,
                                   K=K, width=w, height=h, preferred_angle_deg=options.preferred_angle_deg)
    scene = None if options.sweep == "fronto" else dominant_plane(points, np.array([p[:3, 3] for p in poses]))
    fallback = _fallback_ranges(poses)
    depths, normals = [], []
    for view in range(n):
        if should_stop is not None and should_stop():
            raise KeyboardInterrupt("dense stereo stopped")
        near, far = depth_range(K, poses[view], points, w, h, fallback=fallback[view])
        depth, normal = view_depth(view, images, K, poses, neighbours[view], near, far, options, scene)
        depths.append(depth)
        normals.append(normal)
        if progress is not None:
            progress(view + 1, n)
    filtered = geometric_filter(depths, K, poses, neighbours, options.max_relative_error, options.min_consistent,
                                options.max_reprojection_px)
    return [_with_normals(d, before, K, options.normal_window) for d, before in zip(filtered, normals)]


def _with_normals(depth, normals_before, K, window):
    """Normals refitted on the filtered depth; where too few pixels survived for a fit, the ones fitted
    before filtering (a thin bar whose surroundings were filtered away keeps its normals).  A pixel
    left without a normal is dropped: the fusion could not check it."""
    normals = normals_from_depth(depth, K, window)
    missing = (depth > 0) & ~normals.any(-1)
    normals[missing] = normals_before[missing]
    keep = (depth > 0) & normals.any(-1)
    return np.where(keep, depth, 0).astype(np.float32), np.where(keep[..., None], normals, 0).astype(np.float32)


def _axes_meeting(poses: list[np.ndarray]) -> np.ndarray:
    """The point nearest to all optical axes (least squares)."""
    A, b = np.zeros((3, 3)), np.zeros(3)
    for p in poses:
        projector = np.eye(3) - np.outer(p[:3, 2], p[:3, 2])
        A += projector
        b += projector @ p[:3, 3]
    return np.linalg.lstsq(A, b, rcond=None)[0]


def _looked_at(poses: list[np.ndarray]) -> list[np.ndarray | None]:
    """Per view, the point on its axis at the depth of the axes' meeting point (None if behind it)."""
    meeting = _axes_meeting(poses)
    depths = [float((meeting - p[:3, 3]) @ p[:3, 2]) for p in poses]
    return [p[:3, 3] + z * p[:3, 2] if z > 0 else None for p, z in zip(poses, depths)]


def _fallback_ranges(poses: list[np.ndarray]) -> list[tuple[float, float]]:
    """Per view, 0.4 to 2.5 times the depth of the point nearest to all optical axes."""
    meeting = _axes_meeting(poses)
    ranges = []
    for p in poses:
        z = float((meeting - p[:3, 3]) @ p[:3, 2])
        ranges.append((0.4 * z, 2.5 * z) if z > 0 else (0.1, 10.0))
    return ranges
