"""AprilTag (36h11) scale calibration of an SfM reconstruction (bpy-free).

Why: structure from motion recovers a scene only up to an unknown scale.  As in
the inspection paper, an AprilTag of known size lies in the scene; its four
outer corners are detected in the photographs, triangulated with the SfM camera
poses, and the reconstruction is scaled by known size / reconstructed size.

This module holds both halves a synthetic pipeline needs: the tag texture and
its placement in the world (for the renderer), and detection, triangulation and
the scale estimate (for the evaluation).

Conventions (as in ``cameras``): world right-handed, Z up, meters.
``camera_to_world`` is 4x4 in the OpenCV convention (columns x right, y down,
z forward; translation = camera centre).  Pixel (i, j) covers [i, i+1] x
[j, j+1] with its centre at (i + 0.5, j + 0.5); OpenCV's detectors put pixel
centres at integers, so ``detect`` adds 0.5.

Tag size is the edge length of the tag's black outer square (AprilTag's and
OpenCV's definition), in meters.

Texture layout (``tag_image``): the 8 x 8-cell marker (1-cell black border
around 6 x 6 data cells) surrounded by ``quiet`` white cells on every side, so
the texture is (8 + 2 quiet) cells square and the black square spans the
fraction [quiet / (8 + 2 quiet), (8 + quiet) / (8 + 2 quiet)] of the image along
both axes.  A black square of side ``size_m`` therefore needs a textured plane
of side ``size_m * (8 + 2 quiet) / 8`` (``texture_side_m``).

Placement (``tag_frame`` / ``tag_corners_world``): for a tag lying flat, face
up (normal +Z, yaw 0), image +x (right) -> world +x and image +y (down) ->
world -y, i.e. the image's top edge points to +y and a camera looking down
with its top towards +y sees the tag unmirrored.  Yaw turns the tag
counter-clockwise about its normal; a normal other than +Z tilts that flat tag
by the smallest rotation carrying +Z onto the normal (a wall tag facing -y has
its top edge up, +Z).

Corner order: OpenCV's aruco detector returns the marker image's top-left,
top-right, bottom-right, bottom-left corners, and ``tag_corners_world`` uses
the same order.

Cameras are pinhole (``K`` only): pass undistorted images, as COLMAP's
``image_undistorter`` writes them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ..common.errors import TagNotFound, UserError

FAMILY = "36h11"
MARKER_CELLS = 8  # 6 x 6 data cells inside a 1-cell black border
_DICTIONARY = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
# Corner positions in the tag's own frame (x = image right, y = image up), in
# units of the black square's side, in the detector's order TL, TR, BR, BL.
_UNIT_CORNERS = np.array([[-0.5, 0.5], [0.5, 0.5], [0.5, -0.5], [-0.5, -0.5]])


# --- texture and placement (what a renderer reproduces) -------------------------------------

# The white margin of the cards placed in scenes: a one-cell margin let a textured ground break into
# the tag's outline at 320x240 and the detector found no candidate.
CARD_QUIET_ZONE_CELLS = 2


def tag_image(tag_id: int, pixels_per_cell: int = 16, quiet_zone_cells: int = 1) -> np.ndarray:
    """uint8 grayscale texture: marker ``tag_id`` plus a white quiet zone (layout: module doc).

    Keep ``quiet_zone_cells >= 1``: ``detect`` measures each corner from the
    black-to-white step across the outer edge, half a cell either side.
    """
    if not 0 <= tag_id < _DICTIONARY.bytesList.shape[0]:
        raise UserError(f"{tag_id!r} is not a {FAMILY} id; allowed: 0 to {_DICTIONARY.bytesList.shape[0] - 1}",
                        field="tag_id")
    if pixels_per_cell < 1 or quiet_zone_cells < 0:
        raise UserError(f"pixels_per_cell={pixels_per_cell}, quiet_zone_cells={quiet_zone_cells} is not allowed; "
                        "allowed: pixels_per_cell >= 1, quiet_zone_cells >= 0", field="tag")
    marker = cv2.aruco.generateImageMarker(_DICTIONARY, tag_id, MARKER_CELLS * pixels_per_cell, borderBits=1)
    pad = quiet_zone_cells * pixels_per_cell
    return cv2.copyMakeBorder(marker, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)


def black_square_fraction(quiet_zone_cells: int = 1) -> tuple[float, float]:
    """Where the black square starts and ends along each texture axis, as a fraction of the side."""
    cells = MARKER_CELLS + 2 * quiet_zone_cells
    return quiet_zone_cells / cells, (quiet_zone_cells + MARKER_CELLS) / cells


def texture_side_m(size_m: float, quiet_zone_cells: int = 1) -> float:
    """Side of the textured plane whose black square is ``size_m``."""
    return size_m * (MARKER_CELLS + 2 * quiet_zone_cells) / MARKER_CELLS


def tag_frame(yaw_rad: float = 0.0, normal=(0.0, 0.0, 1.0)) -> np.ndarray:
    """3x3 rotation whose columns are the tag's image-right, image-up and normal directions in the world."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return _rotation_from_z_to(n) @ yaw


def _rotation_from_z_to(n: np.ndarray) -> np.ndarray:
    """Smallest rotation carrying +Z onto unit vector ``n`` (Rodrigues)."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, n)
    sin, cos = np.linalg.norm(axis), float(z @ n)
    if sin < 1e-12:
        # Parallel: identity; antiparallel: any half-turn will do, so flip about x (face down, top still +y).
        return np.eye(3) if cos > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / sin
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + sin * cross + (1.0 - cos) * cross @ cross


# A tag whose normal lies within this of up lies flat (a card on the ground): the scan's up is its
# normal.  Beyond it the tag stands (a card on a column's face): up comes from elsewhere.
FLAT_TAG_DEG = 30.0


def marker_normal(marker: dict):
    """The direction a spec marker faces: its ``normal``, else up (a card lying flat)."""
    return marker.get("normal", (0.0, 0.0, 1.0))


def site_frame(tag_rotation: np.ndarray, up) -> np.ndarray:
    """3x3 rotation whose columns are the axes a scan is given in, from the tag's frame (``tag_frame``'s
    columns: image-right, image-up, normal) and the direction up.  A tag lying flat gives its own frame;
    a standing tag gives z up, x its image-right laid level and y = z x x, so a card taped to a column
    still gives a level scan."""
    rotation = np.asarray(tag_rotation, dtype=float)
    up = np.asarray(up, dtype=float) / np.linalg.norm(up)
    if rotation[:, 2] @ up >= math.cos(math.radians(FLAT_TAG_DEG)):
        return rotation
    return level_axes(rotation, up)


def level_axes(tag_rotation: np.ndarray, up) -> np.ndarray:
    """3x3 rotation whose columns are z = ``up``, x the tag's image-right laid level and y = z x x."""
    rotation = np.asarray(tag_rotation, dtype=float)
    up = np.asarray(up, dtype=float) / np.linalg.norm(up)
    right = rotation[:, 0] - (rotation[:, 0] @ up) * up
    if np.linalg.norm(right) < 1e-9:  # image-right is vertical: x lies level, across the image-up edge
        right = np.cross(rotation[:, 1], up)
    right /= np.linalg.norm(right)
    return np.column_stack([right, np.cross(up, right), up])


def tag_corners_world(center, size_m: float, yaw_rad: float = 0.0, normal=(0.0, 0.0, 1.0)) -> np.ndarray:
    """4x3 world corners of the black square, in the detector's order TL, TR, BR, BL."""
    frame = tag_frame(yaw_rad, normal)
    offsets = size_m * _UNIT_CORNERS @ frame[:, :2].T
    return np.asarray(center, dtype=float) + offsets


# --- detection ------------------------------------------------------------------------------

# Measured on 40 anti-aliased synthetic views of 23-61 px tags (tests/test_apriltag.py's renderer, 16 px
# per cell): mean / max corner error, px: OpenCV CORNER_REFINE_NONE 0.69 / 1.82, SUBPIX 0.45 / 1.82,
# CONTOUR 0.74 / 1.05, APRILTAG 0.61 / 0.95 (all biased inwards by 0.02-0.7 px, which shrinks the tag and
# biases the scale); the edge-line fit below 0.018 / 0.175, bias 0.001 px, whether it starts from NONE or
# SUBPIX.  So OpenCV only finds and decodes the marker, without refinement.
_EDGE_BAND_CELLS = 0.45  # sample the outer edge within +-0.45 cell: off the data cells and the quiet zone's rim
_PRE_BLUR_PX = 0.5  # light smoothing against noise; more blur lets neighbouring edges pull the fit inwards
_REFINE_PASSES = 2  # the second pass samples across the refined, not the detector's, edges
_MAX_CORNER_SHIFT_CELLS = 0.3  # the detector's corners are within a fraction of a cell


def _detector() -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
    return cv2.aruco.ArucoDetector(_DICTIONARY, params)


def _gray_uint8(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim == 3:
        image = cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2GRAY)
    if image.dtype != np.uint8:
        # Float renders come as 0..1 (or already 0..255); the detector wants uint8.
        scale = 255.0 if image.max() <= 1.0 else 1.0
        image = np.clip(image * scale + 0.5, 0, 255).astype(np.uint8)
    return image


def _srgb_to_linear_table() -> np.ndarray:
    code = np.arange(256) / 255.0
    linear = np.where(code <= 0.04045, code / 12.92, ((code + 0.055) / 1.055) ** 2.4)
    return (255.0 * linear).astype(np.float32)


_SRGB_TO_LINEAR = _srgb_to_linear_table()


def detect(image: np.ndarray, tag_id: int | None = None, srgb: bool = True) -> dict[int, np.ndarray]:
    """Tags in ``image``: id -> 4x2 corners (TL, TR, BR, BL) in our pixel convention, subpixel.

    OpenCV finds and decodes the markers; each corner is then re-measured as the
    intersection of the two outer-edge lines fitted to subpixel edge points, which
    uses the whole edge rather than a small window at the corner (see the
    measurements above ``_EDGE_BAND_CELLS``).

    ``srgb``: the image's values are sRGB codes, as cameras and renderers write
    them.  Edges blur in linear light (optics, the pixel filter), where a step's
    profile is symmetric; in the gamma-encoded codes it leans to the dark side, so
    every edge of the black square would be placed inside it and the tag measured
    small (+1.15 % scale error on the 640x480 slab before the edges were located
    in linear light).  ``False`` for images whose values are proportional to light.
    """
    found, _ = detect_with_sizes(image, srgb)
    return {k: v for k, v in found.items() if tag_id is None or k == tag_id}


def detect_with_sizes(image: np.ndarray, srgb: bool = True) -> tuple[dict[int, np.ndarray], float]:
    """Every tag in ``image`` (as ``detect``), and the widest square-ish candidate seen in pixels,
    decoded or not: how close a capture came to resolving a tag it did not find."""
    gray = _gray_uint8(image)
    light = _SRGB_TO_LINEAR[gray] if srgb else gray.astype(np.float32)
    # Found and decoded in light too: the thin black border survives there (60 of 60 small sRGB
    # views against 59 of 60 in the codes).
    corners, ids, rejected = _detector().detectMarkers(np.rint(light).astype(np.uint8) if srgb else gray)
    widest = max((float(np.max(np.linalg.norm(q.reshape(4, 2) - np.roll(q.reshape(4, 2), 1, axis=0), axis=1)))
                  for q in list(corners) + list(rejected)), default=0.0)
    found: dict[int, np.ndarray] = {}
    if ids is not None:
        smooth = cv2.GaussianBlur(light, (0, 0), _PRE_BLUR_PX)
        for quad, marker_id in zip(corners, ids.ravel()):
            found[int(marker_id)] = _refine_corners(smooth, quad.reshape(4, 2).astype(np.float64)) + 0.5
    return found, widest


def _refine_corners(gray: np.ndarray, quad: np.ndarray) -> np.ndarray:
    """Corners (OpenCV pixel convention) as intersections of lines fitted to the outer edges."""
    start = quad
    max_shift = max(3.0, _MAX_CORNER_SHIFT_CELLS * np.linalg.norm(quad[1] - quad[0]) / MARKER_CELLS)
    for _ in range(_REFINE_PASSES):
        lines = [_fit_edge_line(gray, quad[k], quad[(k + 1) % 4]) for k in range(4)]
        if any(line is None for line in lines):
            break
        refined = np.array([_intersect(lines[(k - 1) % 4], lines[k]) for k in range(4)])
        if not np.all(np.isfinite(refined)) or np.max(np.linalg.norm(refined - start, axis=1)) > max_shift:
            break  # the fit went astray (occlusion, clutter): keep the last good corners
        quad = refined
    return quad


def _fit_edge_line(gray: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """Line (nx, ny, c) with n . p = c through the black-to-white step along edge a -> b."""
    edge = b - a
    length = np.linalg.norm(edge)
    direction = edge / length
    # The corners run clockwise in the image (y down), so this normal points out of the tag.
    outward = np.array([direction[1], -direction[0]])
    band = max(_EDGE_BAND_CELLS * length / MARKER_CELLS, 1.5)
    offsets = np.arange(-band, band + 1e-9, 0.25)
    # Keep clear of the corners, where two edges meet; about one profile per pixel of edge is plenty.
    ts = np.linspace(0.12, 0.88, int(np.clip(length, 8, 256)))
    bases = a + ts[:, None] * edge
    profiles = _bilinear(gray, bases[:, None, :] + offsets[None, :, None] * outward)
    points = [base + step * outward for base, profile in zip(bases, profiles)
              if (step := _edge_offset(profile, offsets)) is not None]
    if len(points) < 5:
        return None
    return _robust_line(np.array(points))


def _bilinear(gray: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Image values at an (rows, cols, 2) grid of OpenCV pixel coordinates."""
    map_x = np.ascontiguousarray(points[..., 0], dtype=np.float32)
    map_y = np.ascontiguousarray(points[..., 1], dtype=np.float32)
    return cv2.remap(gray, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(np.float64)


def _edge_offset(profile: np.ndarray, offsets: np.ndarray, floor: float = 0.2) -> float | None:
    """Where a dark-to-bright profile steps: centroid of its gradient lobe.

    The gradient centroid depends only on the step itself, whereas a
    halfway-level crossing is biased by whatever lies a cell away (white data
    cells inside, the darker floor past the quiet zone).
    """
    if profile[-3:].mean() - profile[:3].mean() < 20.0:
        return None  # too little contrast to place the edge
    gradient = np.gradient(profile)
    peak = int(np.argmax(gradient))
    threshold = floor * gradient[peak]
    lo = peak
    while lo > 0 and gradient[lo - 1] > threshold:
        lo -= 1
    hi = peak
    while hi < len(gradient) - 1 and gradient[hi + 1] > threshold:
        hi += 1
    weights = gradient[lo:hi + 1] - threshold
    return float(weights @ offsets[lo:hi + 1] / weights.sum())


def _robust_line(points: np.ndarray) -> np.ndarray:
    """Total-least-squares line (nx, ny, c), refit once without points beyond 3 robust sigmas."""
    def fit(p):
        mean = p.mean(axis=0)
        _, _, vt = np.linalg.svd(p - mean)
        normal = vt[-1]
        return np.array([normal[0], normal[1], normal @ mean])

    line = fit(points)
    residual = np.abs(points @ line[:2] - line[2])
    sigma = 1.4826 * np.median(residual) + 1e-3
    keep = residual < 3.0 * sigma
    return fit(points[keep]) if keep.sum() >= 5 else line


def _intersect(l1: np.ndarray, l2: np.ndarray) -> np.ndarray:
    a = np.array([l1[:2], l2[:2]])
    if abs(np.linalg.det(a)) < 1e-9:
        return np.full(2, np.nan)  # (near) parallel: no corner; the caller keeps its previous one
    return np.linalg.solve(a, np.array([l1[2], l2[2]]))


# --- triangulation and scale ----------------------------------------------------------------

def projection_matrix(K: np.ndarray, camera_to_world: np.ndarray) -> np.ndarray:
    """3x4 P = K [R | t] mapping world points to our pixel convention."""
    world_to_camera = np.linalg.inv(camera_to_world)
    return np.asarray(K, dtype=float) @ world_to_camera[:3, :]


def project(points: np.ndarray, K: np.ndarray, camera_to_world: np.ndarray) -> np.ndarray:
    """Nx2 pixels (our convention) of Nx3 world points."""
    homogeneous = np.c_[points, np.ones(len(points))] @ projection_matrix(K, camera_to_world).T
    return homogeneous[:, :2] / homogeneous[:, 2:3]


def dlt_point(projections: list[np.ndarray], pixels: list[np.ndarray]) -> np.ndarray:
    rows = []
    for P, (u, v) in zip(projections, pixels):
        rows += [u * P[2] - P[0], v * P[2] - P[1]]
    a = np.array(rows)
    a /= np.linalg.norm(a, axis=1, keepdims=True)  # equal weight per equation, whatever the pixel magnitude
    _, _, vt = np.linalg.svd(a)
    x = vt[-1]
    return x[:3] / x[3]


def triangulate(observations: list[tuple[np.ndarray, np.ndarray]], K: np.ndarray) -> np.ndarray:
    """4x3 world corners from (camera_to_world, 4x2 pixel corners) views: DLT, then reprojection refinement."""
    # scipy.optimize takes 0.1 s to import, and the command line's parser imports this module
    from scipy.optimize import least_squares

    if len(observations) < 2:
        raise TagNotFound(f"triangulation needs at least 2 views; got {len(observations)}")
    K = np.asarray(K, dtype=float)
    projections = [projection_matrix(K, pose) for pose, _ in observations]
    pixels = np.array([np.asarray(corners, dtype=float).reshape(4, 2) for _, corners in observations])
    initial = np.array([dlt_point(projections, pixels[:, k]) for k in range(4)])

    def residuals(flat):
        points = np.c_[flat.reshape(4, 3), np.ones(4)]
        out = []
        for P, observed in zip(projections, pixels):
            h = points @ P.T
            out.append(h[:, :2] / h[:, 2:3] - observed)
        return np.concatenate(out).ravel()

    return least_squares(residuals, initial.ravel(), method="lm", x_scale="jac").x.reshape(4, 3)


def reprojection_rms(points: np.ndarray, observations: list[tuple[np.ndarray, np.ndarray]], K: np.ndarray,
                     ) -> np.ndarray:
    """Per-view RMS reprojection error (pixels) of the 4 corners."""
    return np.array([np.sqrt(np.mean(np.sum((project(points, K, pose) - corners) ** 2, axis=1)))
                     for pose, corners in observations])


def side_estimates(corners_world: np.ndarray) -> np.ndarray:
    """Six estimates of the square's side: the 4 edges and the 2 diagonals / sqrt 2."""
    c = np.asarray(corners_world, dtype=float)
    edges = np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)
    diagonals = np.linalg.norm(c[:2] - c[2:], axis=1) / math.sqrt(2.0)
    return np.r_[edges, diagonals]


def scale_from_corners(corners_world: np.ndarray, size_m: float) -> float:
    """known / reconstructed side, from a robust mean of the six side estimates."""
    sides = side_estimates(corners_world)
    median = np.median(sides)
    spread = 1.4826 * np.median(np.abs(sides - median))
    # A wrongly placed corner corrupts its 2 edges and 1 diagonal; drop such outliers, average the rest.
    keep = np.abs(sides - median) <= max(3.0 * spread, 1e-3 * median)
    return float(size_m / sides[keep].mean())


# --- calibration ----------------------------------------------------------------------------

OUTLIER_TIMES_MEDIAN = 3.0

@dataclass
class TagCalibration:
    """Result of ``calibrate``: multiply the reconstruction's coordinates by ``scale`` to get meters."""

    scale: float
    views: int
    reprojection_px: float
    edge_lengths_m: list  # the 4 reconstructed edges after scaling, TL-TR, TR-BR, BR-BL, BL-TL
    tag_id: int = 0
    size_m: float = 0.0
    view_indices: list = field(default_factory=list)  # which input images saw the tag and were used
    corners_model: list = field(default_factory=list)  # 4x3 triangulated corners, reconstruction units

    @property
    def edge_spread_pct(self) -> float:
        """Largest edge deviation from the known size, in percent: the calibration's own consistency."""
        return float(100.0 * np.max(np.abs(np.array(self.edge_lengths_m) - self.size_m)) / self.size_m)

    def scale_error_pct(self, true_scale: float) -> float:
        """Signed error against a known true scale (for synthetic benchmarks), in percent."""
        return float(100.0 * (self.scale / true_scale - 1.0))

    def to_dict(self) -> dict:
        out = asdict(self)
        out["family"] = FAMILY
        out["edge_spread_pct"] = self.edge_spread_pct
        return out


def _load(image) -> np.ndarray:
    if isinstance(image, (str, Path)):
        loaded = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
        if loaded is None:
            raise UserError(f"'{image}' is not a readable image", field="images")
        return loaded
    return np.asarray(image)


def calibrate(images, K: np.ndarray | list[np.ndarray], camera_to_world: list[np.ndarray], tag_id: int, size_m: float,
              min_views: int = 2, max_reprojection_px: float = 3.0, srgb: bool = True) -> TagCalibration:
    """Scale of a reconstruction from tag ``tag_id`` (black square ``size_m``) seen in posed images.

    ``images`` are arrays or paths, one per pose in ``camera_to_world`` (the
    reconstruction's poses, any scale).  ``K``: one pinhole matrix for every image, or one per image
    (cameras that differ: their corners are taken into the first one's pixels).  Views whose corners
    reproject worse than ``max_reprojection_px`` after a first triangulation are dropped (a bad pose
    or detection) as long as ``min_views`` remain.  ``srgb`` as in ``detect``.  Raises ``TagNotFound`` (a data
    outcome, not a mistake) when the tag is seen in fewer than ``min_views`` images.
    """
    if len(images) != len(camera_to_world):
        raise UserError(f"{len(images)} images but {len(camera_to_world)} poses; need one pose per image",
                        field="camera_to_world")
    if min_views < 2:
        raise UserError(f"{min_views!r} is not allowed; allowed: min_views >= 2 (triangulation)", field="min_views")
    if not size_m > 0:
        raise UserError(f"{size_m!r} is not allowed; allowed: a tag size > 0 m", field="size_m")

    lenses = [np.asarray(K, dtype=float)] * len(images) if np.ndim(K) == 2 else [np.asarray(k, dtype=float) for k in K]
    indices, observations = [], []
    for index, (image, pose) in enumerate(zip(images, camera_to_world)):
        corners = detect(_load(image), tag_id, srgb).get(tag_id)
        if corners is not None:
            indices.append(index)
            observations.append((np.asarray(pose, dtype=float), in_pixels_of(lenses[0], lenses[index], corners)))
    return calibrate_observations(observations, indices, len(images), lenses[0], tag_id, size_m, min_views,
                                  max_reprojection_px)


def in_pixels_of(K: np.ndarray, own_K: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """``pixels`` seen through pinhole ``own_K`` where a camera with ``K`` at the same pose sees them (exact)."""
    if np.array_equal(K, own_K):
        return pixels
    rays = np.c_[pixels, np.ones(len(pixels))] @ np.linalg.inv(own_K).T
    return rays[:, :2] @ K[:2, :2].T + K[:2, 2]


def calibrate_observations(observations: list[tuple[np.ndarray, np.ndarray]], indices: list[int], images: int,
                           K: np.ndarray, tag_id: int, size_m: float, min_views: int = 2,
                           max_reprojection_px: float = 3.0) -> TagCalibration:
    """``calibrate`` from detections made already: (camera_to_world, 4x2 corners in K's pixels) per view,
    ``indices`` naming the views among ``images``."""
    if len(observations) < min_views:
        raise TagNotFound(f"AprilTag {FAMILY} id {tag_id} was found in {len(observations)} of {images} images; "
                          f"at least {min_views} views are needed to triangulate it")

    corners_model = triangulate(observations, K)
    errors = reprojection_rms(corners_model, observations, K)
    # Also far above the others: a view whose edge refinement failed keeps the detector's corners (off by
    # up to a pixel; one such JPEG view among nine put the scale 0.9 % off), and pulls every corner.
    good = (errors <= max_reprojection_px) & (errors <= max(OUTLIER_TIMES_MEDIAN * np.median(errors), 0.3))
    if not good.all() and good.sum() >= min_views:
        indices = [i for i, ok in zip(indices, good) if ok]
        observations = [o for o, ok in zip(observations, good) if ok]
        corners_model = triangulate(observations, K)
        errors = reprojection_rms(corners_model, observations, K)

    scale = scale_from_corners(corners_model, size_m)
    edges = side_estimates(corners_model)[:4] * scale
    return TagCalibration(scale=scale, views=len(observations), reprojection_px=float(np.sqrt(np.mean(errors ** 2))),
                          edge_lengths_m=edges.tolist(), tag_id=tag_id, size_m=size_m, view_indices=indices,
                          corners_model=corners_model.tolist())
