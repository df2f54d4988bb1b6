"""The CPU dense stereo of one reference view: a multi-view plane sweep, a per-pixel surface
refinement and validity checks, giving its depth and normal maps.

Winner-take-all over the planes and a parabola between them give the depth.  Plane families
(measured on the 480 x 360 Cycles renders of a rebar mat over soil in out/demo, against depth
ray-cast from its spec):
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
fell from 1.1 % to 0.3 %.  Fine rounds repeat it with small windows wherever
the surface is not plane, which gives thin bars back the curve the sweep's
windows flattened (``_fine_rounds``).

Known limits: ground pixels next to a bar, whose window holds the bar's edge,
take the bar's depth (fattening in the air); the views agree on those points,
so neither the geometric filter nor the fusion removes them.  And shiny bars
come out up to 1-2 mm inside their steel: the mirror image of what they
reflect lies behind their surface.  Per-pixel slanted planes scored by a
bilateral-weighted NCC (PatchMatch, as COLMAP and ACMM) were tried over the
non-plane band after the fine rounds: they left the ground beside the bars as
it was and pushed bar pixels further into the steel, on matte bars too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .stereo_filter import normals_from_depth
from .stereo_geometry import per_view, pixel_rays
from .stereo_matching import Matcher
from .stereo_options import StereoOptions
from .stereo_views import ScenePlane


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


def _family(direction, low, high, rays, matcher: Matcher, options, min_planes=7) -> _Family | None:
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


def _refine(result: _Winner, matcher: Matcher, step_px: float, span: int = 2, smooth: bool = True) -> _Winner:
    """Sweep each pixel's own surface: the (median-smoothed) depth map scaled by -span..span relative steps.

    A plane window distorts on curved and slanted surfaces; warping each pixel by its own depth
    follows the surface found so far.  Steps of 1 px beat 0.5 px (the parabola through finer
    steps is noisier).
    """
    rho = _fill_holes(result.rho)
    rho = cv2.medianBlur(rho, 3) if smooth else rho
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


def _fine_rounds(coarse: _Winner, fine: Matcher, options: StereoOptions) -> _Winner:
    """The depth refined again with small windows (``fine``), kept only where the surface is not plane.

    The sweep aggregates its scores over about the width of a thin bar, so every pixel across a bar
    takes much the same plane: the bar comes out flat, its top behind the surface and its shoulders in
    front, and its cross-section fits a circle too large.  Warped by their own depth and aggregated
    over ``fine_radius``, a few rounds give the bar its curve back.  On plane ground the small
    windows only add noise, so there the coarse depth stays.  The score and curvature stay the
    coarse ones: they judge validity, and a small window's score is noisier.
    """
    result = coarse
    for _ in range(options.fine_rounds):
        result = _Winner(coarse.score, _refine(result, fine, options.fine_step_px, smooth=False).rho, coarse.curvature)
    if options.fine_edge <= 0:
        return result
    curved = _off_plane(_fill_holes(coarse.rho), 2 * options.guide_radius + 1, options.fine_edge)
    return _Winner(coarse.score, np.where(curved, result.rho, coarse.rho), coarse.curvature)


def _off_plane(rho: np.ndarray, window: int, share: float) -> np.ndarray:
    """Pixels whose inverse depth departs from its mean over ``window`` by over ``share``.

    A plane's inverse depth is affine in the pixel coordinates, so its box mean is itself: slanted
    ground is not flagged, a thin bar and the ground at its edges are.  Growing the flagged pixels
    by the window as well refined more of the ground, and on the tests' 320 x 240 draft renders it
    cost the cloud's precision 0.89 -> 0.83.
    """
    return np.abs(rho - cv2.blur(rho, (window, window))) > share * rho


def _fill_holes(rho: np.ndarray, rounds: int = 8) -> np.ndarray:
    """Inverse depth with holes grown over from their neighbours, so windows near a hole warp sensibly."""
    filled = rho.copy()
    for _ in range(rounds):
        holes = filled <= 0
        if not holes.any():
            break
        filled[holes] = cv2.dilate(filled, np.ones((3, 3), np.uint8))[holes]
    return filled


def view_depth(ref: int, images: list[np.ndarray], K: np.ndarray | list[np.ndarray], camera_to_world: list[np.ndarray],
               neighbours: list[int], depth_min: float, depth_max: float, options: StereoOptions = StereoOptions(),
               scene: ScenePlane | None = None, details: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Depth (z, float32, 0 = invalid) and normal map (camera frame, towards the camera) of view ``ref``.

    ``K``: one intrinsic matrix for every view, or one per view (each its own lens and image size).
    ``scene`` (from ``dominant_plane``) enables the scene-aligned planes; without it the sweep is
    fronto-parallel between ``depth_min`` and ``depth_max``.  ``details``, when a dict, receives
    the per-pixel score, curvature and texture and the plane count per family (diagnostics).
    """
    h, w = np.asarray(images[ref]).shape[:2]
    if not neighbours:
        return np.zeros((h, w), np.float32), np.zeros((h, w, 3), np.float32)
    poses = [np.asarray(p, float) for p in camera_to_world]
    own_K = per_view(K, len(images))[ref]
    rays = pixel_rays(own_K, w, h)
    matcher = Matcher(images, ref, neighbours, K, poses, options)
    families = _families(poses[ref], rays, matcher, depth_min, depth_max, scene, options)
    if not families:  # the neighbours do not move against the reference (no baseline)
        return np.zeros((h, w), np.float32), np.zeros((h, w, 3), np.float32)
    rho_limits = (1.0 / depth_max, 1.0 / depth_min)
    result = _combine([_sweep(f, matcher.plane, rho_limits) for f in families], options.fronto_advantage)
    for _ in range(options.refine):
        result = _refine(result, matcher, options.refine_step_px)
    if options.fine_rounds:
        result = _fine_rounds(result, matcher.aggregated_over(options.fine_radius, options.guide_eps), options)
    seen = matcher.seen_by(result.rho, options.norm_window // 2 + options.match_window // 2)
    # a neighbour that does not see the point scores 0 among the best: the mean is over those that do
    score = result.score * (matcher.keep / np.clip(seen, 1, matcher.keep))
    valid = (result.rho > 0) & (score >= options.min_score) & (result.curvature >= options.min_curvature)
    valid &= matcher.texture >= options.min_texture
    valid &= seen >= min(matcher.keep, options.min_seen)
    border = options.guide_radius  # the aggregation window is mirrored there, and it showed in the errors
    if border > 0:
        valid[:border], valid[-border:], valid[:, :border], valid[:, -border:] = False, False, False, False
    depth = np.where(valid, 1.0 / np.where(valid, result.rho, 1.0), 0).astype(np.float32)
    normals = normals_from_depth(depth, own_K, options.normal_window)
    depth, normals = drop_grazing(depth, normals, rays, options.max_incidence_deg)
    if details is not None:
        details.update(score=result.score, curvature=result.curvature, texture=matcher.texture,
                       planes=[len(f.scales) for f in families])
    return depth, normals


def drop_grazing(depth: np.ndarray, normals: np.ndarray, rays: np.ndarray, max_incidence_deg: float):
    """Depth and normals with the pixels seen at more than ``max_incidence_deg`` from their normal zeroed.

    Plane windows distort on grazing surfaces (a bar's flanks).  On a 10 cm cylinder the share of
    pixels off by more than 1 % was 0.1 % below 50 degrees, 1.5 % at 50-60, 13 % at 60-70, 35 % at
    70-80.  But the normals are fitted over ``normal_window`` px, and a bar seen from above is
    narrower than that: its fitted normals lean where the window reaches the ground, and at 75
    degrees the check dropped 57 % of the bar pixels of a lanes capture (13 views of the slab
    default at 640 x 480).  At 85 degrees its fused bar completeness rose from 19.6 to 54.6 %
    (90 degrees: 54.7 %) for a precision of 0.967 instead of 0.988.
    """
    cosine = -np.einsum("ahw,hwa->hw", rays, normals) / np.linalg.norm(rays, axis=0)
    keep = (depth > 0) & (cosine >= math.cos(math.radians(max_incidence_deg)))
    return np.where(keep, depth, 0).astype(np.float32), np.where(keep[..., None], normals, 0).astype(np.float32)
