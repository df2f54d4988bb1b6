"""CPU multi-view stereo: depth and normal maps per view where pycolmap's PatchMatch (CUDA only) cannot run.

What: for each reference view, a multi-view plane sweep against a few neighbours, a per-pixel
surface refinement and validity checks; then a geometric filter across views and normals fitted
to the depth.  The maps are meant for pycolmap.stereo_fusion (recon/dense.py writes them).

This module runs all views (``dense_depth_maps``) and is the entry point; the parts are
* stereo_options.py: the settings and their measured defaults;
* stereo_geometry.py: pixel rays, poses, projection, the pixel convention;
* stereo_views.py: each view's neighbours and depth range, the dominant plane of the sparse points;
* stereo_matching.py: how a depth hypothesis is scored against the neighbours;
* plane_sweep.py: the sweep, refinement and validity checks of one view (``view_depth``);
* stereo_filter.py: the geometric filter across views and normals fitted to depth.
Their public names are reachable from here too.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor, as_completed
from typing import Callable

import cv2
import numpy as np

from .plane_sweep import drop_grazing, view_depth
from .stereo_filter import geometric_filter, normals_from_depth, refit_normals
from .stereo_geometry import per_view, pixel_rays, project, relative_pose, to_world
from .stereo_matching import to_gray
from .stereo_options import SWEEPS, StereoOptions
from .stereo_views import (NEAR_PERCENTILE, ScenePlane, choose_neighbours, depth_range, dominant_plane, fallback_ranges,
                           plane_near_depth)

REACH_SHARE = 0.4  # of the cameras' height over the ground: how high the coarse sweep looks
TOP_PERCENTILE = 99.0  # of the coarse sweep's heights: the top of what it saw, past its outliers
# The coarse sweep's images are about this wide, at a half to a quarter of the full size: a bar keeps
# the same few pixels in them at any resolution.  A quarter of 480x360 left a D10 bar 1.3 px wide,
# the sweep found none above the sparse points' top, and the full sweep stopped below the upper bars.
PROBE_WIDTH_PX = 320
PROBE_SCALES = (0.25, 0.5)
MAX_PARALLEL_VIEWS = 4  # each view in flight holds its own working arrays: this bounds their memory

__all__ = ["NEAR_PERCENTILE", "SWEEPS", "ScenePlane", "StereoOptions", "choose_neighbours", "dense_depth_maps",
           "depth_range", "dominant_plane", "plane_near_depth", "drop_grazing", "geometric_filter", "normals_from_depth", "pixel_rays",
           "project", "relative_pose", "to_gray", "to_world", "view_depth"]


def dense_depth_maps(images: list[np.ndarray], K: np.ndarray | list[np.ndarray], camera_to_world: list[np.ndarray],
                     points: np.ndarray | None = None, options: StereoOptions = StereoOptions(),
                     progress: Callable[[int, int], None] | None = None,
                     should_stop: Callable[[], bool] | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Filtered (depth, normal) maps of every view: neighbours, depth ranges, sweeps, geometric filter, normals.

    ``K``: one intrinsic matrix for every view, or one per view (views of several cameras, each image
    at its own size).  ``points`` are sparse world points (SfM); without them the sweep is fronto-parallel and the depth
    range comes from where the optical axes meet.  ``progress(k, n)`` is called after each view;
    ``should_stop()`` returning True raises KeyboardInterrupt before the next view.
    """
    n = len(images)
    Ks = per_view(K, n)
    heights, widths = zip(*(np.asarray(image).shape[:2] for image in images))
    poses = [np.asarray(p, float) for p in camera_to_world]
    points = None if points is None or len(points) == 0 else np.asarray(points, float).reshape(-1, 3)
    neighbours = choose_neighbours(poses, points, options.neighbours, options.min_angle_deg, options.max_angle_deg,
                                   K=Ks, width=widths, height=heights, preferred_angle_deg=options.preferred_angle_deg)
    scene = None if options.sweep == "fronto" else dominant_plane(points, np.array([p[:3, 3] for p in poses]))
    fallback = fallback_ranges(poses)
    if scene is not None:
        scene = reach_what_is_seen(images, Ks, poses, neighbours, points, scene, fallback, options)

    def one_view(view: int) -> tuple[np.ndarray, np.ndarray]:
        if should_stop is not None and should_stop():
            raise KeyboardInterrupt("dense stereo stopped")
        camera = Ks[view], poses[view]
        near, far = depth_range(*camera, points, widths[view], heights[view], fallback=fallback[view])
        top = None if scene is None else plane_near_depth(*camera, scene, widths[view], heights[view])
        near = near if top is None else min(near, top / 1.2)
        return view_depth(view, images, Ks, poses, neighbours[view], near, far, options, scene)

    maps = _each_view(one_view, n, progress)
    depths, normals = [depth for depth, _ in maps], [normal for _, normal in maps]
    filtered = geometric_filter(depths, Ks, poses, neighbours, options.max_relative_error, options.min_consistent,
                                options.max_reprojection_px)
    return [refit_normals(d, before, own_K, options.normal_window) for d, before, own_K in zip(filtered, normals, Ks)]


def parallel_views() -> int:
    """Views swept at once.  The sweep's time is numpy's and OpenCV's array work, which runs outside
    Python's lock, so threads share the cores; each view in flight holds its own working arrays."""
    return max(1, min(os.cpu_count() or 1, MAX_PARALLEL_VIEWS))


def _each_view(one_view: Callable[[int], tuple], n: int, progress: Callable[[int, int], None] | None) -> list:
    """``one_view(k)`` for every view, several at once, in view order; ``progress`` counts them as they end."""
    results: list = [None] * n
    pool = ThreadPoolExecutor(parallel_views(), thread_name_prefix="dense-view")
    try:
        futures = {pool.submit(one_view, view): view for view in range(n)}
        for finished, future in enumerate(as_completed(futures), start=1):
            results[futures[future]] = future.result()  # a view's error (or a stop) ends the whole run
            if progress is not None:
                progress(finished, n)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)  # the views not started are dropped, not run
    return results


def reach_what_is_seen(images, K, poses, neighbours, points, scene: ScenePlane, fallback, options: StereoOptions,
                       probes: int = 6, scale: float | None = None) -> ScenePlane:
    """``scene`` swept up to the top of what a coarse sweep of ``probes`` views, spread over the capture, finds.

    SfM finds few features on bars (a mat of identical crossings fails the ratio test), so the
    sparse points alone can leave the bars above the sweep.  A sweep at ``scale`` of the resolution
    (default: images about ``PROBE_WIDTH_PX`` wide), from the ground up to ``REACH_SHARE`` of the way
    to the cameras, costs little and sees the bars; the top of the heights its confident pixels take
    (their ``TOP_PERCENTILE``) raises the full sweep's range.
    """
    if scale is None:
        widest = max(np.asarray(image).shape[1] for image in images)
        scale = float(np.clip(PROBE_WIDTH_PX / widest, *PROBE_SCALES))
    centres = np.array([p[:3, 3] for p in poses])
    wide = scene.with_top(scene.heights[0] + REACH_SHARE * scene.camera_height(centres))
    # pixel i covers [i, i + 1]: coordinates scale exactly
    small_K = [np.diag([scale, scale, 1.0]) @ own_K for own_K in per_view(K, len(images))]
    small = [cv2.resize(np.asarray(image), None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) for image in images]
    heights = []
    for view in np.unique(np.linspace(0, len(images) - 1, probes).round().astype(int)):
        h, w = small[view].shape[:2]
        near, far = depth_range(small_K[view], poses[view], points, w, h, fallback=fallback[view])
        top = plane_near_depth(small_K[view], poses[view], wide, w, h)
        depth, _ = view_depth(view, small, small_K, poses, neighbours[view], near if top is None else min(near, top),
                              far, options, wide)
        found = depth > 0
        if found.any():
            world = to_world(pixel_rays(small_K[view], w, h)[:, found] * depth[found], poses[view])
            heights.append(float(np.percentile(world @ scene.normal, TOP_PERCENTILE)))
    if not heights:
        return scene
    return scene.with_top(float(np.median(heights)))
