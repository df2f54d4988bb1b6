"""Camera models and samplers (bpy-free): intrinsics, poses in both conventions, checks.

Conventions: world is right-handed, Z up, meters.  ``camera_to_world_opencv``
has columns x right, y down, z forward; ``camera_to_world_blender`` has x
right, y up, -z forward.  Pixel (i, j) covers [i, i+1] x [j, j+1] with its
centre at (i + 0.5, j + 0.5), as in COLMAP, so cx = width / 2.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from ..common.errors import UserError
from ..common.rng import stream
from ..truth.ground_truth import sample_surface

SAMPLERS = ("orbit", "hemisphere", "walk", "lanes")
PHONE_EQUIVALENT_FOCAL_MM = 26.0
LANE_ANGLE_DEG = 10.0  # between neighbouring frames of a lane, seen from the mat
WALK_STEP_MM = 75.0  # a person's frames along a walk, unless spread round the loop
LOOP = "loop"
AUTO_VIEWS = "auto"  # as many views as the sampler takes to cover the structure (with_views_for)
DEFAULT_VIEWS = 48  # the synthetic-data paper's 48-79 phone views; a count any orbit spreads over the whole
MIN_AUTO_VIEWS = 24
MAX_VIEWS = 2000
FULL_FRAME_DIAGONAL_MM = math.hypot(36.0, 24.0)
OPENCV_TO_BLENDER = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def per_view(intrinsics: "Intrinsics | list[Intrinsics]", views: int) -> list[Intrinsics]:
    """One camera model per view: a single model is every view's; a list must have one per view."""
    if isinstance(intrinsics, Intrinsics):
        return [intrinsics] * views
    models = list(intrinsics)
    if len(models) != views:
        raise ValueError(f"{len(models)} camera models for {views} views; give one, or one per view")
    return models


def phone_intrinsics(width: int, height: int, equivalent_focal_mm: float = PHONE_EQUIVALENT_FOCAL_MM) -> Intrinsics:
    """A phone main camera: the 35 mm-equivalent focal length refers to the diagonal."""
    f = equivalent_focal_mm / FULL_FRAME_DIAGONAL_MM * math.hypot(width, height)
    return Intrinsics(width, height, f, f, width / 2.0, height / 2.0)


def look_at(centre: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """camera_to_world (OpenCV) of a camera at ``centre`` looking at ``target``, level with ``up``."""
    forward = target - centre
    forward = forward / np.linalg.norm(forward)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:  # looking straight up or down
        right = np.cross(forward, (0.0, 1.0, 0.0))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, down, forward, centre
    return pose


def jitter_rotation(pose: np.ndarray, rng: np.random.Generator, sigma_deg: float) -> np.ndarray:
    """Small random yaw, pitch and roll about the camera's own axes (a hand-held phone)."""
    if sigma_deg <= 0:
        return pose
    angles = np.radians(rng.normal(0.0, sigma_deg, 3))
    rotation = np.eye(3)
    for axis, angle in zip(range(3), angles):
        c, s = math.cos(angle), math.sin(angle)
        i, j = [k for k in range(3) if k != axis]
        r = np.eye(3)
        r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
        rotation = rotation @ r
    out = pose.copy()
    out[:3, :3] = pose[:3, :3] @ rotation
    return out


def to_blender(camera_to_world_opencv: np.ndarray) -> np.ndarray:
    return camera_to_world_opencv @ OPENCV_TO_BLENDER


def project(points: np.ndarray, camera_to_world_opencv: np.ndarray, intrinsics: Intrinsics):
    """Pixel coordinates (continuous, centres at +0.5) and depth along the optical axis."""
    world_to_camera = np.linalg.inv(camera_to_world_opencv)
    cam = points @ world_to_camera[:3, :3].T + world_to_camera[:3, 3]
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intrinsics.fx * cam[:, 0] / z + intrinsics.cx
        v = intrinsics.fy * cam[:, 1] / z + intrinsics.cy
    return np.stack([u, v], axis=1), z


# ---------------------------------------------------------------- samplers

@dataclass(frozen=True)
class Structure:
    """What the cameras look at: the bars' bounds and their surface samples for coverage checks."""

    low: np.ndarray
    high: np.ndarray
    surface: np.ndarray  # (N, 3) points on the bars

    @property
    def centre(self) -> np.ndarray:
        return (self.low + self.high) / 2

    @property
    def size(self) -> np.ndarray:
        return self.high - self.low

    @property
    def is_tall(self) -> bool:
        return self.size[2] > max(self.size[0], self.size[1])


def bar_bounds(bars) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds of analytic bars (their vertices padded by the radius)."""
    low = np.min([b.points.min(0) - b.radius for b in bars], axis=0)
    high = np.max([b.points.max(0) + b.radius for b in bars], axis=0)
    return low, high


def outline_of(bars) -> Structure:
    """The bars' bounds alone, without surface samples: enough to plan how many views cover them."""
    return Structure(*bar_bounds(bars), np.empty((0, 3)))


def structure_of(bars, rng: np.random.Generator, samples: int = 20_000) -> Structure:
    """The bounds of analytic bars and points on their surfaces."""
    return Structure(*bar_bounds(bars), sample_surface(bars, samples, rng=rng).points)


def sampler_for(bars) -> str:
    """The capture a person would make of these bars: lanes over a flat mat (a slab: every bar seen
    near, from above), an orbit around anything standing (a column, a wall, a beam cage)."""
    low, high = bar_bounds(bars)
    size = high - low
    return "lanes" if size[2] < 0.25 * min(size[0], size[1]) else "orbit"


def sample_for_seed(seed: int, bars, bar_distance, intrinsics: Intrinsics, settings: "CaptureSettings") -> list[dict]:
    """The cameras of a sample: the same seed streams wherever they are drawn (command line or panel)."""
    structure = structure_of(bars, stream(seed, "cameras", 1))
    return sample_cameras(structure, intrinsics, settings, stream(seed, "cameras"), bar_distance)


@dataclass(frozen=True)
class CaptureSettings:
    sampler: str = "orbit"
    views: int | str = DEFAULT_VIEWS  # or AUTO_VIEWS, resolved by with_views_for before sampling
    distance_m: tuple = (0.6, 0.8)  # camera to the structure's bounding box (walk: to its footprint)
    elevation_deg: tuple = (30.0, 60.0)
    step_m: float | str = WALK_STEP_MM / 1000  # walk: path length between frames, or LOOP: round the whole loop
    height_jitter_m: float = 0.005  # walk: per-frame wobble of the phone's height
    rotation_jitter_deg: float = 2.0
    min_clearance_m: float = 0.08  # nearest bar surface
    min_coverage: float = 0.15  # share of image cells that see rebar

    def check(self) -> "CaptureSettings":
        if self.sampler not in SAMPLERS:
            raise UserError(f"{self.sampler!r} is not a sampler; allowed: {', '.join(SAMPLERS)}", field="capture.sampler")
        check_views(self.views, "capture.views")
        lo, hi = self.distance_m
        if not (0.05 <= lo <= hi <= 50.0):
            raise UserError(f"{lo}-{hi} m is not allowed; allowed: 0.05 <= near <= far <= 50 m",
                            field="capture.distance_m")
        if not (-10.0 <= self.elevation_deg[0] <= self.elevation_deg[1] <= 90.0):
            raise UserError(f"{self.elevation_deg} is not allowed; allowed: -10 <= low <= high <= 90 degrees",
                            field="capture.elevation_deg")
        if self.step_m != LOOP:
            check_walk_step(self.step_m * 1000)
        return self


def check_views(views, field: str) -> None:
    if views == AUTO_VIEWS:
        return
    if isinstance(views, bool) or not isinstance(views, int) or not 1 <= views <= MAX_VIEWS:
        raise UserError(f"{views!r} is not allowed; allowed: 1 to {MAX_VIEWS} views, or {AUTO_VIEWS}", field=field)


def check_walk_step(step_mm) -> None:
    allowed = "allowed: 10 to 1000 mm, or loop (the views spread evenly round one whole walk)"
    if step_mm == LOOP:
        return
    if isinstance(step_mm, bool) or not isinstance(step_mm, (int, float)) or not 10.0 <= step_mm <= 1000.0:
        raise UserError(f"{step_mm!r} is not allowed; {allowed}", field="--walk-step-mm")


def _at_distance(structure: Structure, direction: np.ndarray, distance: float) -> np.ndarray:
    """The point along ``direction`` from the centre that is ``distance`` from the bounding box."""
    def gap(r):
        p = structure.centre + r * direction
        return np.linalg.norm(p - np.clip(p, structure.low, structure.high))

    lo, hi = 0.0, distance + np.linalg.norm(structure.size)
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if gap(mid) < distance else (lo, mid)
    return structure.centre + hi * direction


def _orbit(structure: Structure, settings: CaptureSettings, rng, count: int):
    """Rings around the centre at evenly spaced elevations."""
    rings = max(1, min(3, count // 8))
    elevations = np.linspace(*settings.elevation_deg, rings) if rings > 1 else [np.mean(settings.elevation_deg)]
    radius = float(np.mean(settings.distance_m))
    per_ring = np.diff(np.linspace(0, count, rings + 1).round().astype(int))
    poses = []
    for ring, (elevation, n) in enumerate(zip(elevations, per_ring)):
        offset = rng.uniform(0, 2 * np.pi)
        for k in range(n):
            azimuth = offset + 2 * np.pi * k / n
            e = math.radians(elevation)
            direction = np.array([math.cos(e) * math.cos(azimuth), math.cos(e) * math.sin(azimuth), math.sin(e)])
            centre = _at_distance(structure, direction, radius)
            poses.append((look_at(centre, structure.centre), structure.centre))
    return poses


def _hemisphere(structure: Structure, settings: CaptureSettings, rng, count: int):
    """A shell between two radii and elevation limits, spread by a Fibonacci spiral, with jitter."""
    lo, hi = np.radians(settings.elevation_deg)
    golden = math.pi * (3 - math.sqrt(5))
    start = rng.uniform(0, 2 * math.pi)
    poses = []
    for k in range(count):
        z = math.sin(lo) + (math.sin(hi) - math.sin(lo)) * (k + 0.5) / count  # equal area in elevation
        azimuth = start + golden * k
        r_xy = math.sqrt(max(0.0, 1 - z * z))
        direction = np.array([r_xy * math.cos(azimuth), r_xy * math.sin(azimuth), z])
        radius = rng.uniform(*settings.distance_m)
        target = structure.centre + rng.normal(0, 0.05, 3) * structure.size
        pose = jitter_rotation(look_at(_at_distance(structure, direction, radius), target), rng,
                               settings.rotation_jitter_deg)
        poses.append((pose, target))
    return poses


def _walk(structure: Structure, settings: CaptureSettings, rng, count: int):
    """A person with a phone: a path around the structure, frames every step, small wobbles.

    Tall structures (columns, walls): a rising spiral at the distance from the
    footprint, looking level at the axis.  Flat ones (slabs, beams): a loop
    around the footprint, looking down at its nearest part from 45 degrees.
    """
    distance = float(np.mean(settings.distance_m))
    half = structure.size[:2] / 2
    if structure.is_tall:
        standoff, lift = distance, 0.0
    else:
        standoff, lift = distance * math.cos(math.radians(45)), distance * math.sin(math.radians(45))
    a, b = half + standoff
    perimeter = math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))  # Ramanujan
    step = perimeter / settings.views if settings.step_m == LOOP else settings.step_m
    start = rng.uniform(0, 2 * math.pi)
    z_low = structure.low[2] + 0.15 if structure.is_tall else structure.high[2] + lift
    z_high = structure.high[2] - 0.1 if structure.is_tall else z_low
    slope = (z_high - z_low) / perimeter
    step = step / math.sqrt(1 + slope ** 2)  # the spiral's rise is part of the step
    height = 0.0
    poses = []
    for k in range(count):
        angle = start + 2 * math.pi * (k * step) / perimeter
        height = 0.8 * height + rng.normal(0, settings.height_jitter_m)
        rise = (k * step / perimeter) % 1.0 if structure.is_tall else 0.0
        z = z_low + (z_high - z_low) * rise + height
        centre = np.array([structure.centre[0] + a * math.cos(angle), structure.centre[1] + b * math.sin(angle), z])
        nearest = np.clip(centre, structure.low, structure.high)
        target = nearest if not structure.is_tall else np.array([structure.centre[0], structure.centre[1], z])
        if not structure.is_tall:
            target = np.array([nearest[0], nearest[1], structure.high[2]])
        pose = jitter_rotation(look_at(centre, target), rng, settings.rotation_jitter_deg)
        poses.append((pose, target))
    return poses


def _lanes(structure: Structure, settings: CaptureSettings, rng, count: int):
    """A person photographing a mat from above: lanes along it, the phone tilted ahead of the feet.

    Every view looks at a nearby patch from ``distance`` at the upper ``elevation`` (60 degrees: 30
    from straight down), so each bar is seen near, at the pixel size the distance promises, and not
    across the whole mat as from an orbit.  Frames along a lane are ``LANE_ANGLE_DEG`` apart as seen
    from the mat (the dense stereo's preferred triangulation angle); the lanes, every other one
    walked back the other way, share the views out across the mat.
    """
    distance = float(np.mean(settings.distance_m))
    elevation = math.radians(settings.elevation_deg[1])
    reach, lift = distance * math.cos(elevation), distance * math.sin(elevation)
    axis = 0 if structure.size[0] >= structure.size[1] else 1  # along the longer side
    along, across = structure.size[axis], structure.size[1 - axis]
    spacing = 2 * distance * math.tan(math.radians(LANE_ANGLE_DEG) / 2)
    per_lane = min(count, max(1, math.floor(along / spacing) + 1))
    lanes = math.ceil(count / per_lane)
    poses = []
    for lane in range(lanes):
        # Shared out evenly: a last lane of a few frames strung along the whole mat gives its strip no stereo.
        frames = count // lanes + (lane < count % lanes)
        heading = np.zeros(3)
        heading[axis] = 1.0 if lane % 2 == 0 else -1.0
        for k in range(frames):
            target = np.empty(3)
            step = k if heading[axis] > 0 else frames - 1 - k  # walking back along the next lane
            target[axis] = structure.low[axis] + along * (step + 0.5) / frames
            target[1 - axis] = structure.low[1 - axis] + across * (lane + 0.5) / lanes
            target[2] = structure.high[2]
            target[:2] += rng.normal(0, 0.02, 2)
            centre = target - reach * heading + np.array([0.0, 0.0, lift])
            poses.append((jitter_rotation(look_at(centre, target), rng, settings.rotation_jitter_deg), target))
    return poses


_SAMPLE = {"orbit": _orbit, "hemisphere": _hemisphere, "walk": _walk, "lanes": _lanes}


def with_views_for(structure: Structure, intrinsics: Intrinsics, settings: CaptureSettings) -> CaptureSettings:
    """``settings`` with ``views`` AUTO_VIEWS resolved: as many as the sampler takes to go all across
    (lanes) or all round (walk at a step) this structure, at least ``MIN_AUTO_VIEWS``; samplers that
    spread any count over the whole (orbit, hemisphere, a walk round the loop) take ``DEFAULT_VIEWS``."""
    if settings.views != AUTO_VIEWS:
        return settings
    needed = _views_needed(structure, intrinsics, settings)
    views = DEFAULT_VIEWS if needed is None else min(MAX_VIEWS, max(MIN_AUTO_VIEWS, needed[0]))
    return replace(settings, views=views)


def views_to_cover(structure: Structure, intrinsics: Intrinsics, settings: CaptureSettings) -> dict | None:
    """How many views this sampler takes to go all round (walk) or all across (lanes) this structure,
    and how much of that the requested views cover: what a person needs to be told before walking a
    site-size slab with too few photographs.  None for samplers that spread any count over the whole."""
    settings = with_views_for(structure, intrinsics, settings)
    if settings.sampler == "walk" and settings.step_m == LOOP:
        loop_m = _walk_loop_m(structure, settings)
        return {"views": settings.views, "views_to_cover": settings.views, "covered_share": 1.0,
                "what": f"the {loop_m:.1f} m walk round it, a frame every {loop_m / settings.views * 1000:.0f} mm",
                "hint": ""}
    needed = _views_needed(structure, intrinsics, settings)
    if needed is None:
        return None
    needed, what, hint = needed
    return {"views": settings.views, "views_to_cover": needed, "covered_share": round(min(1.0, settings.views / needed), 3),
            "what": what, "hint": hint}


def _walk_loop_m(structure: Structure, settings: CaptureSettings) -> float:
    """The length of the ellipse a walk follows round the structure's footprint (Ramanujan's formula)."""
    half = structure.size[:2] / 2
    distance = float(np.mean(settings.distance_m))
    standoff = distance if structure.is_tall else distance * math.cos(math.radians(45))
    a, b = half + standoff
    return math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))


def _views_needed(structure: Structure, intrinsics: Intrinsics, settings: CaptureSettings):
    """(views, what they cover, the hint to give) for a walk at a step and for lanes; None otherwise."""
    distance = float(np.mean(settings.distance_m))
    if settings.sampler == "walk" and settings.step_m != LOOP:
        loop_m = _walk_loop_m(structure, settings)
        needed = math.ceil(loop_m / settings.step_m)
        what = f"the {loop_m:.1f} m walk round it at a frame every {settings.step_m * 1000:.0f} mm"
        hint = f"--views {needed} (or auto) covers it all, or --walk-step-mm loop spreads these round it"
    elif settings.sampler == "lanes":
        axis = 0 if structure.size[0] >= structure.size[1] else 1
        along, across = structure.size[axis], structure.size[1 - axis]
        spacing = 2 * distance * math.tan(math.radians(LANE_ANGLE_DEG) / 2)
        footprint_across = distance * intrinsics.width / intrinsics.fx  # the image's width on the mat
        lanes = max(1, math.ceil(across / (LANE_OVERLAP * footprint_across)))
        needed = lanes * (math.floor(along / spacing) + 1)
        what = f"{lanes} lane{'s' if lanes > 1 else ''} across it, each point of the mat in two"
        hint = f"--views {needed} (or auto) covers it all"
    else:
        return None
    return needed, what, hint


LANE_OVERLAP = 0.5  # lanes half an image width apart: every point of the mat in two lanes' views


@dataclass
class Check:
    clearance_m: float
    coverage: float
    ok: bool
    reason: str = ""


def check_view(pose: np.ndarray, structure: Structure, intrinsics: Intrinsics, settings: CaptureSettings,
               bar_distance) -> Check:
    """BlenderProc-style checks: not in or too near steel, above the ground, enough rebar in view."""
    centre = pose[:3, 3]
    _, clearance = bar_distance.query(centre[None])
    clearance = float(clearance[0])
    if centre[2] < 0.05:
        return Check(clearance, 0.0, False, "below the ground")
    if clearance < settings.min_clearance_m:
        return Check(clearance, 0.0, False, "too close to steel")
    uv, z = project(structure.surface, pose, intrinsics)
    seen = (z > 0.01) & (uv[:, 0] >= 0) & (uv[:, 0] < intrinsics.width) & (uv[:, 1] >= 0) & (uv[:, 1] < intrinsics.height)
    cells = np.zeros((6, 8), dtype=bool)
    if seen.any():
        gx = (uv[seen, 0] / intrinsics.width * 8).astype(int)
        gy = (uv[seen, 1] / intrinsics.height * 6).astype(int)
        cells[gy, gx] = True
    coverage = float(cells.mean())
    if coverage < settings.min_coverage:
        return Check(clearance, coverage, False, "too little rebar in view")
    return Check(clearance, coverage, True)


def sample_cameras(structure: Structure, intrinsics: Intrinsics, settings: CaptureSettings, rng: np.random.Generator,
                   bar_distance, max_rounds: int = 20) -> list[dict]:
    """``settings.views`` poses that pass the checks, or a UserError saying why not.

    A walk keeps walking: a rejected frame is skipped and the path goes on.
    Orbit and hemisphere replace rejected views by fresh draws in the same shell.
    """
    settings = with_views_for(structure, intrinsics, settings.check())
    accepted, rejected = [], {}

    def consider(candidates):
        for pose, target in candidates:
            if len(accepted) == settings.views:
                return
            verdict = check_view(pose, structure, intrinsics, settings, bar_distance)
            if verdict.ok:
                accepted.append({"camera_to_world_opencv": pose, "target": np.asarray(target),
                                 "clearance_m": verdict.clearance_m, "coverage": verdict.coverage})
            else:
                rejected[verdict.reason] = rejected.get(verdict.reason, 0) + 1

    if settings.sampler == "walk":
        consider(_walk(structure, settings, rng, settings.views * 3))
    else:
        consider(_SAMPLE[settings.sampler](structure, settings, rng, settings.views))
        for _ in range(max_rounds):
            if len(accepted) == settings.views:
                break
            consider(_hemisphere(structure, settings, rng, settings.views - len(accepted)))
    if len(accepted) < settings.views:
        reasons = ", ".join(f"{n} {r}" for r, n in sorted(rejected.items(), key=lambda x: -x[1])[:3])
        raise UserError(f"placed only {len(accepted)} of {settings.views} views with the {settings.sampler} sampler "
                        f"at {settings.distance_m[0]}-{settings.distance_m[1]} m (rejected: {reasons}); allowed: a "
                        "distance that keeps rebar in view and the camera clear of the steel",
                        field="capture.distance_m")
    return accepted


def intrinsics_for_blender(intrinsics: Intrinsics) -> dict:
    """Lens and sensor of a Blender camera with these intrinsics (horizontal sensor fit, square pixels)."""
    sensor_width = 36.0
    return {"sensor_width": sensor_width, "sensor_fit": "HORIZONTAL",
            "lens": intrinsics.fx * sensor_width / intrinsics.width,
            "shift_x": -(intrinsics.cx - intrinsics.width / 2) / intrinsics.width,
            "shift_y": (intrinsics.cy - intrinsics.height / 2) / intrinsics.width}
