"""How the CPU dense stereo scores a depth hypothesis of a reference pixel against its neighbours.

Each neighbour is warped into the reference, by a plane's homography (cv2.warpPerspective) or by
each pixel's own depth (cv2.remap); both images were blurred slightly first (low-sample Cycles
noise differs per view, the texture does not: on the soil renders the correlation at the true
depth rose from 0.3 to 0.6) and normalised to zero local mean and unit local contrast.  The
product with the reference is summed over 3 x 3 pixels, the neighbours' scores are merged by the
mean of the best half (an occluded neighbour drops out), and the merged score is averaged
edge-aware by a guided filter (He et al.) with the reference as guide.

OpenCV's warps put pixel centres at integers, ours are at +0.5 (recon/stereo_geometry.py), hence
the half-pixel shift in ``_Source``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import cv2
import numpy as np

from .stereo_geometry import per_view, relative_pose
from .stereo_options import StereoOptions


def to_gray(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim == 3:
        image = cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2GRAY)
    return image.astype(np.float32)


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
    """A neighbour: its normalised image and the plane-induced homography K_src (R + t m^T) K_ref^-1 in
    OpenCV indices (each view with its own lens and image size).

    A plane is m with m . X = 1 in the reference camera frame, so a pixel's inverse depth is m . ray.
    """

    norm: np.ndarray
    reference_shape: tuple  # (h, w) of the reference: the warps' output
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


def _source(norm, reference_shape, K_ref, K_src, ref_pose, src_pose) -> _Source:
    R, t = relative_pose(ref_pose, src_pose)
    to_index = np.linalg.inv(_CENTRE_SHIFT)
    inverse_K = np.linalg.inv(K_ref) @ _CENTRE_SHIFT
    return _Source(norm, reference_shape, to_index @ K_src @ R @ inverse_K, to_index @ K_src @ t, inverse_K)


def _warp_plane(src: _Source, plane: np.ndarray) -> np.ndarray:
    """The neighbour sampled where each reference pixel's ray meets the plane (0 outside the neighbour)."""
    h, w = src.reference_shape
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
    # the best ``keep`` so far, highest first, each score inserted by max/min: a tenth of the time of
    # np.partition along the stacked axis (6 scores, 3 kept, 480 x 360)
    best = [np.full_like(scores[0], -np.inf) for _ in range(keep)]
    for score in scores:
        for k in range(keep):
            best[k], score = np.maximum(best[k], score), np.minimum(best[k], score)
    return sum(best[1:], best[0]) / keep


class Matcher:
    """Scores of one reference against its neighbours, for plane hypotheses or per-pixel depths."""

    def __init__(self, images, ref, neighbours, K, camera_to_world, options: StereoOptions):
        """``K``: one intrinsic matrix for every view, or one per view."""
        grays = [to_gray(images[i]) for i in [ref, *neighbours]]
        if options.smooth_sigma > 0:
            grays = [cv2.GaussianBlur(g, (0, 0), options.smooth_sigma) for g in grays]
        self.reference, self.texture = _normalised(grays[0], options.norm_window)
        Ks = per_view(K, len(images))
        self.sources = [_source(_normalised(g, options.norm_window)[0], grays[0].shape, Ks[ref], Ks[n],
                                camera_to_world[ref], camera_to_world[n]) for g, n in zip(grays[1:], neighbours)]
        self.guide_gray = grays[0]
        self.guided = _Guided(grays[0], options.guide_radius, options.guide_eps)
        self.keep = max(1, int(round(len(self.sources) * options.keep_best)))
        self.window = options.match_window

    def aggregated_over(self, radius: int, eps: float) -> "Matcher":
        """This matcher with its merged scores averaged over ``radius`` px instead (the warped images are shared)."""
        other = copy.copy(self)
        other.guided = _Guided(self.guide_gray, radius, eps)
        return other

    def _merge(self, warped) -> np.ndarray:
        scores = [_box(self.reference * w, self.window) for w in warped]
        return self.guided(_mean_of_best(scores, self.keep))

    def plane(self, m: np.ndarray) -> np.ndarray:
        return self._merge(_warp_plane(s, m) for s in self.sources)

    def depth(self, rho: np.ndarray) -> np.ndarray:
        return self._merge(_warp_depth(s, rho) for s in self.sources)

    def seen_by(self, rho: np.ndarray, margin: float) -> np.ndarray:
        """How many neighbours see each pixel's point, ``margin`` px inside their border."""
        count = np.zeros(rho.shape, np.int32)
        for s in self.sources:
            h, w = s.norm.shape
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
