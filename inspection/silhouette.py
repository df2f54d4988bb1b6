"""Bar diameters from the photographs' silhouettes, where a scan keeps its calibrated images.

Multi-view stereo places a shiny bar's top behind its surface (its mirror image) and widens its
flanks into the ground, so a circle fitted to the cloud's cross-section comes out too flat and too
wide on thin bars.  The photographs show the bar's outline directly: across a bar's projected
centreline the colour steps at its two silhouette edges, and the rays through those edges are
tangent to the bar, so each lies one radius from the bar's axis.  Averaging the two distances
cancels an axis that sits beside the true one; an axis too near or far by e moves them by e / range.

Each line's axis comes from the cloud (its slice circles).  Each view measures stations along it
where no other line's outline comes near the profile.  The strongest colour step is not always the
outline: a shiny bar's highlight, or its shadow on the ground beside it, can step harder.  So each
station keeps a few steps a side and votes for every pairing of them, one vote in all.  Highlights
and shadows move from view to view and the outline does not, so the peak of the votes over every
view is the line's silhouette diameter.  Views are read one at a time, so memory does not grow with
the number of photographs.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..common.errors import UserError

STATIONS = 64  # per line and view: enough votes for a peak, few enough to stay cheap
END_MARGIN = 0.08  # share of a line's length at each end left out: hooks, bends and cut ends
PROFILE_STEP_PX = 0.25
# A profile is the mean of several along the bar over its own diameter: the straight outline stays put
# while ground texture and ribs, which at a few pixels a millimetre step as hard as a dull bar's edge,
# average out; never under a few pixels, to beat render and sensor noise where a bar is thin in the image.
ALONG_SAMPLES = 9
ALONG_RADII = 1.0
MIN_ALONG_PX = 2.0
PROFILE_REACH_RADII = 2.0  # the profile spans this many of the cloud's radius each side: room for an estimate 1.5x off
INNER_EDGE_SHARE = 0.3  # an edge closer to the axis than this share of the smallest radius is the bar's shading
MIN_RADIUS_PX = 2.0  # in the median view: a bar under four pixels wide blurs into its own edges' steps
IMAGE_MARGIN_PX = 4.0
EDGES_KEPT = 3  # colour steps kept per side of a profile
EDGE_SHARE = 0.25  # of the side's strongest: a weaker step is ground texture
CLEARANCE_PX = 3.0  # another line's outline this close to a profile's reach spoils it
DENSITY_STEP_M = 0.025e-3  # the grid the votes' density is read on: well under the width
DENSITY_WIDTH_M = 0.2e-3  # about the spread of one bar's silhouettes between views
OUTLINE_PEAK_SHARE = 0.6  # of the highest peak: a wider one this strong is the outline (diameter_mm)
HEIC = (".heic", ".heif")
LEGACY_DENSE_SIDE_PX = 1600  # reconstruct's --max-image-size before its scans recorded the size they used
MIN_SAMPLES = 40  # stations per bar, over all views: fewer and the peak is not trusted


@dataclass
class View:
    """One calibrated photograph in the cloud's frame: pixel <-> camera via ``camera``, a pycolmap Camera."""
    name: str
    camera: object
    cam_from_world: np.ndarray  # (3, 4)
    load: Callable[[], np.ndarray]  # the image, (H, W, 3) float32, read only when measured
    dense_scale: float = 1.0  # the size the scan's dense step read this photograph at, over its own

    @property
    def centre(self) -> np.ndarray:
        rotation, translation = self.cam_from_world[:, :3], self.cam_from_world[:, 3]
        return -rotation.T @ translation


@dataclass
class Votes:
    """A line's radius votes (metres), their weights (one station's sum to one), and the pixels per metre
    across the bar in the view that cast each."""
    radius: np.ndarray
    weight: np.ndarray
    pixels_per_m: np.ndarray

    @classmethod
    def pooled(cls, parts: Sequence["Votes"]) -> "Votes":
        if not parts:
            return cls(np.zeros(0), np.zeros(0), np.zeros(0))
        return cls(*(np.concatenate([getattr(p, name) for p in parts]) for name in ("radius", "weight", "pixels_per_m")))

    @property
    def stations(self) -> int:
        return int(round(float(self.weight.sum())))


@dataclass
class Axis:
    """A measured line: its centreline between two stations, and the cloud's estimate of its radius."""
    origin: np.ndarray
    direction: np.ndarray  # unit
    start_m: float
    end_m: float
    radius_m: float  # the cloud's estimate: the crowding check's width


def views_of_scan(folder: Path) -> list[View]:
    """A scan folder's photographs, as a sample (``images/``) or ``reconstruct`` (reconstruction.json's
    ``images_folder``) leaves them beside its ``sparse`` model; none where it keeps no such model."""
    folder = Path(folder)
    if not (folder / "sparse" / "images.bin").is_file() and not (folder / "sparse" / "images.txt").is_file():
        return []
    images = folder / "images"
    record = folder / "reconstruction.json"
    details = json.loads(record.read_text(encoding="utf-8")) if record.is_file() else {}
    if not images.is_dir():
        images = Path(details.get("images_folder", images))
    if not images.is_dir():
        return []
    return views_from_model(folder / "sparse", images, dense_scale(details) if details.get("cameras") else 1.0)


def dense_scale(details: dict) -> float:
    """How large reconstruct's dense step read the photographs (reconstruction.json's ``details``), as a
    share of their size: their long side at most --max-image-size."""
    return dense_side_px(details) / _photograph_side_px(details)


def dense_side_px(details: dict) -> int:
    """The long side of the images the dense step read (a scan made before it was recorded: the default
    size then, or the photographs' own where smaller)."""
    if "image_side_px" in details.get("dense", {}):
        return details["dense"]["image_side_px"]
    return min(LEGACY_DENSE_SIDE_PX, _photograph_side_px(details))


def _photograph_side_px(details: dict) -> int:
    return max(max(c["width"], c["height"]) for c in details["cameras"])


def in_frame(views: Sequence[View], world_from_scan: Sequence[Sequence[float]] | None) -> list[View]:
    """The views carried by a rigid (3x4 or 4x4) motion of the scan, or as they are where there is none."""
    if world_from_scan is None:
        return list(views)
    motion = np.vstack([np.asarray(world_from_scan, dtype=float)[:3], [0, 0, 0, 1]])
    scan_from_world = np.linalg.inv(motion)
    return [View(v.name, v.camera, v.cam_from_world @ scan_from_world, v.load, v.dense_scale) for v in views]


def views_from_model(sparse: Path, images: Path, scale: float = 1.0) -> list[View]:
    """The posed images of a COLMAP model whose files are in ``images``; those missing are left out.
    ``scale``: the size the dense step read them at (View.dense_scale)."""
    import pycolmap  # only where a scan has its photographs

    model = pycolmap.Reconstruction(str(sparse))
    views = []
    for image in sorted(model.images.values(), key=lambda im: im.name):
        path = _image_file(images, image.name)
        if path is not None and image.has_pose:
            views.append(View(image.name, model.cameras[image.camera_id], image.cam_from_world().matrix(),
                              _loader(path), scale))
    return views


def _image_file(images: Path, name: str) -> Path | None:
    for candidate in (images / name, images / Path(name).name):
        if candidate.is_file():
            return candidate
        # reconstruct reads a HEIC photograph through a JPEG copy named after it (IMG_1.heic -> IMG_1.heic.jpg)
        original = candidate.with_suffix("")
        if candidate.suffix.lower() == ".jpg" and original.suffix.lower() in HEIC and original.is_file():
            return original
    return None


def _loader(path: Path) -> Callable[[], np.ndarray]:
    """The stored pixels, as COLMAP read them: EXIF orientation ignored, a HEIC decoded as its JPEG copy was."""
    def load() -> np.ndarray:
        if path.suffix.lower() in HEIC:
            from ..formats import exif

            with exif.open_photo(path) as opened:
                return np.asarray(opened.convert("RGB"))[..., ::-1].astype(np.float32)
        import cv2  # opencv-python-headless: read only when a view is measured

        image = cv2.imread(str(path), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
        if image is None:
            raise UserError(f"'{path}' is not a readable image; allowed: the photographs the scan was "
                            "made from, or --silhouettes off", field="--scan")
        return image.astype(np.float32)
    return load


def radii(axes: Sequence[Axis], views: Sequence[View], candidate_radii_m: Sequence[float],
          progress: Callable[[float], None] | None = None) -> list[Votes]:
    """Per axis, the radius votes that the views' silhouettes give."""
    low = min(candidate_radii_m)
    samples: list[list[Votes]] = [[] for _ in axes]
    for done, view in enumerate(views):
        image = None
        outlines = _Outlines(axes, view)
        for k, axis in enumerate(axes):
            stations = _stations_in_view(axis, k, view, outlines)
            if stations is None:
                continue
            image = view.load() if image is None else image
            samples[k].append(_radius_samples(axis, stations, view, image, low))
        if progress:
            progress((done + 1) / len(views))
    return [Votes.pooled(parts) for parts in samples]


def width_px(stations: np.ndarray, diameter_m: float, views: Sequence[View]) -> float | None:
    """A bar's width in the photographs: the median, over every view and every station of its centreline
    that the view's frame holds, of its diameter in pixels there; None where no view holds it."""
    widths = []
    for view in views:
        pixels, depth = _project(view, stations)
        inside = _inside(view, pixels, np.zeros(len(stations)))
        widths.append(diameter_m * view.camera.mean_focal_length() / depth[inside])
    widths = np.concatenate(widths) if widths else np.zeros(0)
    return float(np.median(widths)) if len(widths) else None


def diameter_mm(votes: Votes) -> float | None:
    """The outline's diameter: the widest peak of the votes' weighted density that holds at least
    OUTLINE_PEAK_SHARE of the highest.  None where fewer than MIN_SAMPLES stations voted, or where the
    outline found is under MIN_RADIUS_PX in the median view (too thin to have been resolved).

    The widest, not the highest: where the sun lies on a thick bar its highlight's edges agree between
    views nearly as well as the outline does, and they lie inside it."""
    finite = np.isfinite(votes.radius)
    radius, weight = votes.radius[finite], votes.weight[finite]
    if weight.sum() < MIN_SAMPLES:
        return None
    # a ray nearly along the axis puts a vote metres off: the grid spans where the votes are, not their extremes
    low, high = np.percentile(radius, [1, 99])
    grid = np.arange(low, high + DENSITY_STEP_M, DENSITY_STEP_M)
    density = np.zeros(len(grid))
    for chunk in np.array_split(np.arange(len(radius)), max(1, len(radius) // 4096)):
        density += (weight[chunk] * np.exp(-0.5 * ((grid[:, None] - radius[chunk]) / DENSITY_WIDTH_M) ** 2)).sum(1)
    peak = np.zeros(len(density), dtype=bool)
    peak[1:-1] = (density[1:-1] >= density[:-2]) & (density[1:-1] > density[2:])
    peak[np.argmax(density)] = True
    strong = np.flatnonzero(peak & (density >= OUTLINE_PEAK_SHARE * density.max()))
    outline = float(grid[strong.max()])
    return 2000.0 * outline if outline * np.median(votes.pixels_per_m) >= MIN_RADIUS_PX else None


# --- where a line can be measured in a view ----------------------------------------------------

def _project(view: View, world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(pixels (N, 2), depth (N,)) of world points; pixels of points behind the camera are NaN."""
    cam = world @ view.cam_from_world[:, :3].T + view.cam_from_world[:, 3]
    depth = cam[:, 2]
    pixels = np.full((len(world), 2), np.nan)
    ahead = depth > 1e-3
    if ahead.any():
        pixels[ahead] = view.camera.img_from_cam(cam[ahead])
    return pixels, depth


class _Outlines:
    """Every line's centreline as an image segment, with its half-width in pixels, in one view."""

    def __init__(self, axes: Sequence[Axis], view: View):
        ends = np.array([[a.origin + a.start_m * a.direction, a.origin + a.end_m * a.direction] for a in axes])
        pixels, depth = _project(view, ends.reshape(-1, 3))
        self.start, self.end = pixels[0::2], pixels[1::2]
        nearer = np.maximum(np.minimum(depth[0::2], depth[1::2]), 1e-3)
        self.half_width_px = np.array([a.radius_m for a in axes]) * view.camera.mean_focal_length() / nearer
        # partly behind the camera: such a line is never near what this view measures
        self.ahead = np.isfinite(self.start).all(axis=1) & np.isfinite(self.end).all(axis=1)

    def clear(self, pixels: np.ndarray, reach_px: np.ndarray, own: int) -> np.ndarray:
        """Of these profile centres, those with no other line's outline within the profile's reach:
        a crossing, a lap or a bar in front spoils a profile."""
        others = self.ahead.copy()
        others[own] = False
        if not others.any():
            return np.isfinite(pixels[:, 0])
        a, b = self.start[others], self.end[others]  # (M, 2)
        ab = b - a
        t = np.einsum("smk,mk->sm", pixels[:, None, :] - a[None], ab) / np.maximum((ab * ab).sum(1), 1e-12)
        nearest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]  # (S, M, 2)
        gap = np.linalg.norm(pixels[:, None, :] - nearest, axis=2) - self.half_width_px[others][None]
        with np.errstate(invalid="ignore"):
            return (gap > reach_px[:, None] + CLEARANCE_PX).all(axis=1)


def _stations_in_view(axis: Axis, k: int, view: View, outlines: _Outlines):
    """Stations (metres along the axis) whose profile lies in the image, clear of other lines."""
    length = axis.end_m - axis.start_m
    along = axis.start_m + length * np.linspace(END_MARGIN, 1 - END_MARGIN, STATIONS)
    points = axis.origin + along[:, None] * axis.direction
    pixels, depth = _project(view, points)
    focal = view.camera.mean_focal_length()
    reach_px = PROFILE_REACH_RADII * axis.radius_m * focal / np.maximum(depth, 1e-3)
    inside = _inside(view, pixels, reach_px + IMAGE_MARGIN_PX)
    keep = inside & outlines.clear(pixels, reach_px, k)
    return along[keep] if keep.sum() else None


def _inside(view: View, pixels: np.ndarray, margin: np.ndarray) -> np.ndarray:
    width, height = view.camera.width, view.camera.height
    with np.errstate(invalid="ignore"):
        return ((pixels[:, 0] >= margin) & (pixels[:, 0] <= width - margin)
                & (pixels[:, 1] >= margin) & (pixels[:, 1] <= height - margin))


# --- the two edges of one profile ---------------------------------------------------------------

def _radius_samples(axis: Axis, along: np.ndarray, view: View, image: np.ndarray,
                    low: float) -> Votes:
    """Radius votes and weights: per station, the mean distance from the axis of the rays through each
    pairing of its edges, weighted by the product of their steps, one vote a station in all."""
    import cv2  # opencv-python-headless: bilinear sampling of the profiles

    points = axis.origin + along[:, None] * axis.direction
    pixels, depth = _project(view, points)
    ahead, _ = _project(view, points + 0.01 * axis.direction)
    tangent = ahead - pixels
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    focal = view.camera.mean_focal_length()
    radius_px = axis.radius_m * focal / depth  # (S,)
    reach = PROFILE_REACH_RADII * radius_px
    steps = np.arange(-1.0, 1.0 + 1e-9, PROFILE_STEP_PX / reach.max())  # shared, in units of each reach
    offsets = steps[None, :] * reach[:, None]  # (S, P) pixels across
    along_px = np.outer(np.maximum(MIN_ALONG_PX, ALONG_RADII * radius_px), np.linspace(-1.0, 1.0, ALONG_SAMPLES))
    grid = (pixels[:, None, None, :] + offsets[:, None, :, None] * normal[:, None, None, :]
            + along_px[:, :, None, None] * tangent[:, None, None, :])  # (S, A, P, 2)
    # COLMAP puts a pixel's centre at +0.5, OpenCV at the integer
    sampled = cv2.remap(image, (grid[..., 0] - 0.5).reshape(-1, len(steps)).astype(np.float32),
                        (grid[..., 1] - 0.5).reshape(-1, len(steps)).astype(np.float32), cv2.INTER_LINEAR)
    profile = sampled.reshape(len(along), ALONG_SAMPLES, len(steps), 3).mean(axis=1)  # (S, P, 3)
    gradient = np.linalg.norm(np.gradient(profile, axis=1), axis=2)  # (S, P)
    inner = INNER_EDGE_SHARE * low * focal / depth
    left, left_strength = _edges(gradient, offsets, offsets < -inner[:, None])
    right, right_strength = _edges(gradient, offsets, offsets > inner[:, None])
    left_m = _ray_distance(view, pixels[:, None] + left[..., None] * normal[:, None], axis)  # (S, K)
    right_m = _ray_distance(view, pixels[:, None] + right[..., None] * normal[:, None], axis)
    radius = 0.5 * (left_m[:, :, None] + right_m[:, None, :])  # (S, K, K): every pairing of the edges
    weight = left_strength[:, :, None] * right_strength[:, None, :]
    weight = weight / np.maximum(weight.sum(axis=(1, 2), keepdims=True), 1e-12)  # one vote per station
    keep = weight > 0
    scale = np.broadcast_to((focal / depth)[:, None, None], radius.shape)
    return Votes(radius[keep], weight[keep], scale[keep])


def _edges(gradient: np.ndarray, offsets: np.ndarray, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per profile, the EDGES_KEPT strongest colour steps where allowed: (S, K) sub-pixel offsets and
    strengths, a strength 0 where there is none.  The strongest is often not the silhouette: a shiny
    bar's highlight, or its shadow beside it, can step harder; the vote over views settles it."""
    masked = np.where(allowed, gradient, 0.0)
    peak = np.zeros_like(masked, dtype=bool)
    peak[:, 1:-1] = (masked[:, 1:-1] >= masked[:, :-2]) & (masked[:, 1:-1] > masked[:, 2:])
    value = np.where(peak, masked, 0.0)
    order = np.argsort(-value, axis=1)[:, :EDGES_KEPT]
    rows = np.arange(len(gradient))[:, None]
    strength = value[rows, order]
    strength = np.where(strength >= EDGE_SHARE * strength[:, :1], strength, 0.0)
    index = np.clip(order, 1, gradient.shape[1] - 2)
    before, at, after = gradient[rows, index - 1], gradient[rows, index], gradient[rows, index + 1]
    curvature = before - 2 * at + after
    shift = np.where(curvature < 0, 0.5 * (before - after) / np.where(curvature < 0, curvature, -1.0), 0.0)
    step = (offsets[:, 1] - offsets[:, 0])[:, None]
    return offsets[rows, index] + np.clip(shift, -0.5, 0.5) * step, strength


def _ray_distance(view: View, pixels: np.ndarray, axis: Axis) -> np.ndarray:
    """Distance from the axis line to each pixel's viewing ray (pixels (..., 2))."""
    flat = pixels.reshape(-1, 2)
    rotation = view.cam_from_world[:, :3]
    rays = np.column_stack([view.camera.cam_from_img(flat), np.ones(len(flat))]) @ rotation  # world
    across = np.cross(rays, axis.direction)
    across /= np.linalg.norm(across, axis=1, keepdims=True)
    return np.abs((axis.origin - view.centre) @ across.T).reshape(pixels.shape[:-1])
