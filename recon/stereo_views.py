"""What each view of the CPU dense stereo is matched against and where it sweeps.

Per view: the neighbours it is matched with (overlap at a usable triangulation angle), the depth
range to sweep, and, for all views, the dominant plane of the sparse points (the ground), whose
parallel planes the sweep prefers (recon/plane_sweep.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .planes import ransac_plane
from .stereo_geometry import per_view, project

NEAR_PERCENTILE = 0.1  # of the sparse points: bars are a thin tail of them (see depth_range)
TAIL_POINTS = 5  # the fewest sparse points that set an end of the sweep


def choose_neighbours(camera_to_world: list[np.ndarray], points: np.ndarray | None, count: int,
                      min_angle_deg: float = 5.0, max_angle_deg: float = 35.0, K=None, width=None, height=None,
                      preferred_angle_deg: float = 10.0) -> list[list[int]]:
    """Per view, up to ``count`` other views that overlap it best at a usable triangulation angle.

    With sparse points (like COLMAP's source-image choice): a pair's angle is
    the median triangulation angle of the points both views see; pairs with
    it outside [min, max] are left out; the rest are ranked by the number of
    shared points times a preference for ``preferred_angle_deg``.  Without
    points: the angle where the two optical axes pass closest, ranked by the
    same preference.  A point is seen by a view when it projects into the
    image (K, width and height given: each one for every view, or a sequence of one per view) or
    lies within 35 degrees of its axis.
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
        chosen.append(_diverse(candidates, poses, i, count))
    return chosen


def _neighbours_by_points(poses, points, count, min_angle_deg, max_angle_deg, K, width, height, preferred):
    rng = np.random.default_rng(0)
    if len(points) > 5000:  # the medians need no more; keeps 80 views under a second
        points = points[rng.choice(len(points), 5000, replace=False)]
    centres = np.array([p[:3, 3] for p in poses])
    Ks = [None] * len(poses) if K is None else per_view(K, len(poses))
    widths, heights = (value if isinstance(value, (list, tuple)) else [value] * len(poses) for value in (width, height))
    seen = np.array([_in_view(points, own_K, p, w, h) for own_K, p, w, h in zip(Ks, poses, widths, heights)])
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
        chosen.append(_diverse(candidates, poses, i, count))
    return chosen


def _diverse(candidates: list[tuple[float, int]], poses, view: int, count: int) -> list[int]:
    """Up to ``count`` of the (score, view) candidates, best first, each one's score halved as its
    baseline runs parallel, in the reference image, to one already chosen.

    A neighbour moved along a bar's direction in the image cannot place that bar (its epipolar
    lines run along the bar: the aperture problem); on a lanes capture the best-scored neighbours
    are all along the lane, and the bars along the lane were lost.  Baselines across each other
    leave no bar direction without a neighbour that constrains it.
    """
    rotation, centre = poses[view][:3, :3], poses[view][:3, 3]
    direction = {}
    for _, j in candidates:
        d = (rotation.T @ (poses[j][:3, 3] - centre))[:2]  # in the image plane of the reference
        direction[j] = d / max(np.linalg.norm(d), 1e-12)
    left, picked = sorted(candidates, key=lambda c: (-c[0], c[1])), []
    while left and len(picked) < count:
        def weighted(c):
            parallel = max((abs(float(direction[c[1]] @ direction[k])) for k in picked), default=0.0)
            return c[0] * (1.0 - 0.5 * parallel)
        best = max(left, key=lambda c: (weighted(c), -c[1]))
        picked.append(best[1])
        left.remove(best)
    return picked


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
    near, far = _tail(z, highest=False), float(np.percentile(z, 99))
    return float(near / (1 + margin)), float(far * (1 + margin))


def plane_near_depth(K: np.ndarray, camera_to_world: np.ndarray, scene: ScenePlane, width: int, height: int) -> float | None:
    """The nearest z-depth at which the image's border rays meet the top of ``scene``'s sweep, or None
    when none meets it in front of the camera: the depth range must reach what the planes reach."""
    pose = np.asarray(camera_to_world, float)
    corners = np.array([[0, 0, 1], [width, 0, 1], [0, height, 1], [width, height, 1], [width / 2, height / 2, 1]], float)
    rays = (np.linalg.inv(K) @ corners.T).T  # z = 1
    normal_cam = pose[:3, :3].T @ scene.normal
    gap = float(scene.normal @ pose[:3, 3]) - scene.heights[1]  # camera above the top plane
    facing = -(rays @ normal_cam)
    if gap <= 0 or not (facing > 0).any():
        return None
    return float(gap / facing[facing > 0].max())


def _tail(values: np.ndarray, highest: bool) -> float:
    """The value past which only ``TAIL_POINTS`` (or ``NEAR_PERCENTILE`` %, if more) of ``values`` lie:
    the end of the range a few points agree on, not a lone outlier's."""
    k = max(TAIL_POINTS, int(len(values) * NEAR_PERCENTILE / 100))
    ordered = np.sort(values)
    k = min(k, len(ordered))
    return float(ordered[-k] if highest else ordered[k - 1])


def _margin(low: float, high: float, tolerance: float) -> float:
    """How far a sweep's height range is widened past its ends: a tenth of it and twice the inlier distance."""
    return 0.1 * (high - low) + 2 * tolerance


@dataclass(frozen=True)
class ScenePlane:
    """The dominant plane of the sparse points (the ground)."""

    normal: np.ndarray  # unit, towards the cameras
    heights: tuple[float, float]  # range of n . X to sweep: the points' 1st percentile to their top, widened
    inlier_share: float
    tolerance: float = 0.0  # the RANSAC inlier distance, in the model's units

    def camera_height(self, centres: np.ndarray) -> float:
        """The cameras' median height above the bottom of the sweep."""
        return float(np.median(np.asarray(centres) @ self.normal)) - self.heights[0]

    def with_top(self, top: float) -> "ScenePlane":
        """The same plane swept up to at least ``top`` (widened as the points' range is)."""
        if top <= self.heights[1]:
            return self
        return ScenePlane(self.normal, (self.heights[0], top + _margin(self.heights[0], top, self.tolerance)),
                          self.inlier_share, self.tolerance)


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
    # The high end (towards the cameras: the bars over the ground) reaches to the last few points, as
    # in depth_range: bars give SfM few features (seen from above, a lanes capture put 0.1 % of them
    # above 3 mm on a mat 60 mm up), and a sweep that stops below the bars matches none of them.
    # Nor can the sweep rely on them: recon/dense_cpu.py ``reach_what_is_seen`` raises the top to
    # what a coarse sweep finds.
    heights = points @ normal
    low, high = float(np.percentile(heights, 1)), _tail(heights, highest=True)
    widen = _margin(low, high, tolerance)
    return ScenePlane(normal, (float(low - widen), float(high + widen)), float(inliers.mean()), tolerance)


def _in_view(points, K, camera_to_world, width, height, cone_deg=35.0) -> np.ndarray:
    """Which points lie in the view's frustum (without intrinsics: in a cone around its axis)."""
    if K is None or width is None or height is None:
        direction = points - camera_to_world[:3, 3]
        cos = direction @ camera_to_world[:3, 2] / np.maximum(np.linalg.norm(direction, axis=1), 1e-12)
        return cos > math.cos(math.radians(cone_deg))
    uv, z = project(points, K, camera_to_world)
    return (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < width) & (uv[:, 1] >= 0) & (uv[:, 1] < height)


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


def fallback_ranges(poses: list[np.ndarray]) -> list[tuple[float, float]]:
    """Per view, 0.4 to 2.5 times the depth of the point nearest to all optical axes."""
    meeting = _axes_meeting(poses)
    ranges = []
    for p in poses:
        z = float((meeting - p[:3, 3]) @ p[:3, 2])
        ranges.append((0.4 * z, 2.5 * z) if z > 0 else (0.1, 10.0))
    return ranges
