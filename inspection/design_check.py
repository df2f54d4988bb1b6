"""Scan against design: segment, measure diameters and spacings, compare with tolerances, list issues.

The design is a spec (as designed) or an IFC read by ``ifc.read_design``.  The scan is a
point cloud; when it is not in the design's frame (few points on the design's bars) it is
registered first: matched centroids and principal axes turned in 30-degree steps for coarse
starts, each refined by ICP on a few thousand points, the best refined at shrinking distances.  Measured line instances are matched to design bars by their centrelines; a bar's
diameter is the size its outlines in the scan's photographs agree on, where the scan keeps them
(silhouette.py), else the majority of its lines' Hough classes (several lines may show one bar, the
inspection paper's rebar level); a spacing is the mean over the lines of its two bars.

Default tolerances (shared/reference/rebar.md): bar spacing +- max(10 % of the spacing, 15 mm)
(AS/NZS); tie and stirrup spacing +- 1/12 of the member's least dimension (ACI 117); diameter:
the measured standard size must be the designed one.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.spatial import cKDTree

from . import diameter as dia, segment, silhouette, spacing
from ..common.errors import TooLittleSteel, UserError
from ..common.laps import Laps
from ..model import rebar_tables
from ..model.bar_geometry import polyline
from ..model.spec import bar_models
from ..recon.align import icp_refine, transform_points
from ..truth.ground_truth import BarDistance, sample_surface

TIE_ROLES = ("tie", "stirrup")
SPACED_ROLE_SETS = (("main",), ("distribution",), ("splice",), TIE_ROLES)  # chairs are not spaced
MIN_PIECE_M = 0.05
RUN_TURN_DEG = 5.0
SAME_SIZE_MM = 1.0  # JIS D29 (28.6) and CNS D29 (28.7) are one size
MATCH_STATION_M = 0.02
# A line runs along one bar: this share of its stations lie nearest that bar, and their distances
# to it spread over at most this many of its diameters (a fit that crosses several bars' points at
# a slant, as segmentation made once on a 6 m slab, runs along none).
MIN_VOTE_SHARE = 0.5
MAX_SPREAD_DIAMETERS = 2.0
# Of the points the segmenter calls rebar, this share within IN_FRAME_M of a design bar: the scan is in
# the design's frame already.  Rebar points, not all points: a photogrammetric scan is mostly ground.
# Below IN_FRAME_SHARE auto registers; the registered frame is kept only where it puts clearly more rebar on
# the design (REGISTRATION_GAIN).  Registration turns about Z only: scans are Z-up by contract (--up, a tag's
# normal), a slab's two layers fit nearly as well upside down (a walk capture was turned over and 3.4 degrees
# round, 27 mm RMSE, and accepted), and a sparse photogrammetric cloud let free ICP tilt it 2.6 degrees.
IN_FRAME_SHARE = 0.9
NEAR_FRAME_SHARE = 0.5
REGISTRATION_GAIN = 0.05
POOR_FIT_RMSE_MM = 10.0  # a registered scan farther than this (RMS, capped) from the design: flagged
MIN_REGISTRATION_POINTS = 100
IN_FRAME_M = 0.005
# A size other than the design's is an issue only where the data carry it: most sections vote for it and the
# least-squares circles name it too.  Short, sparse or noisy lines (a low-resolution photogrammetric cloud
# voted D10, D16 and D32 for one slab's D13 bars) are reported as uncertain, with their evidence, not as issues.
MIN_DIAMETER_VOTE_SHARE = 0.6
SEEN_REACH_M = 0.05  # a design bar counts as in view where scan points lie this close to its centreline
MIN_SEEN_SHARE = 0.5  # of its stations: below, a bar with no line is "not seen", not "missing"
STEEL_REACH_M = 0.003  # past a bar's radius: scan points this close to its centreline are steel where it is
UNRESOLVED_STEEL_SHARE = 0.7  # of its stations: a bar with no line but steel along it is there, unresolved
# A bar narrower than this in the images the cloud was made from (silhouette.width_px, times the dense step's
# scale) whose outlines in the photographs did not size it is not resolved:
# dense stereo keeps under half of such a bar (the resolution sweep's D13 at 4.5 px; 80 % at 6.7 px) and the
# cloud's circles err by pixels (a 320x240 walk's D13 bars, 4.2-4.6 px wide, came out D10 to D32).  Such a bar
# is never called missing (it is not seen) nor judged a size (uncertain, right or wrong), and the report says
# how to photograph it.  The slab default's D10 bars, 5.7 px and wider at its capture, are resolved.
MIN_RESOLVED_WIDTH_PX = 5.0
TOLERANCE_FLAGS = {"spacing_mm": "--spacing-tolerance-mm", "spacing_ratio": "--spacing-tolerance-ratio",
                   "tie_share_of_member": "--tie-tolerance-share", "match_distance_m": "tolerances.match_distance_m"}


@dataclass(frozen=True)
class Tolerances:
    spacing_mm: float = 15.0
    spacing_ratio: float = 0.10
    tie_share_of_member: float = 1 / 12
    match_distance_m: float = 0.1  # a measured line farther than this from every design bar is unmatched

    def check(self) -> "Tolerances":
        """A ratio of 0 is a plain +- spacing_mm tolerance; a 0 mm floor leaves the ratio alone."""
        for name, low, high, low_allowed in (("spacing_mm", 0.0, 1000.0, True), ("spacing_ratio", 0.0, 1.0, True),
                                             ("tie_share_of_member", 0.0, 1.0, False),
                                             ("match_distance_m", 0.001, 1.0, False)):
            value = getattr(self, name)
            above = low <= value if low_allowed else low < value
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (above and value <= high):
                sign = "<=" if low_allowed else "<"
                raise UserError(f"{value!r} is not allowed; allowed: {low:g} {sign} value <= {high:g}",
                                field=TOLERANCE_FLAGS[name])
        if self.spacing_mm == 0 and self.spacing_ratio == 0:
            raise UserError("0 mm with --spacing-tolerance-ratio 0 leaves no tolerance; allowed: a tolerance in mm "
                            "> 0, or a ratio > 0", field="--spacing-tolerance-mm")
        return self

    def spacing_tolerance_mm(self, design_mm: float, kind: str, member_mm: float) -> float:
        if kind == "tie":
            return self.tie_share_of_member * member_mm
        return max(self.spacing_ratio * design_mm, self.spacing_mm)


POINT_NOT_REBAR, POINT_OK, POINT_ISSUE, POINT_UNMATCHED = 0, 1, 2, 3  # per-point status, for viewers


@dataclass
class Inspection:
    report: dict  # JSON-ready
    point_status: np.ndarray  # (N,) int8: POINT_* of each scan point (in the scan's own order)


@dataclass
class MeasuredLine:
    id: int
    points: int
    piece: spacing.Piece
    diameter: dia.LineDiameter
    bar: int | None = None  # matched design bar
    match_distance_mm: float | None = None
    silhouette: silhouette.Votes | None = None  # radius votes from the photographs

    @property
    def runaway_share(self) -> float:
        """Of its slices, those whose circle fit ran off its Hough circle."""
        slices = self.diameter.slices
        return sum(s.runaway for s in slices) / max(len(slices), 1)


def inspect(design: dict, points: np.ndarray, tolerances: Tolerances = Tolerances(),
            candidates: str | list = "auto", register: str = "auto",
            progress: Callable[[str, float], None] | None = None,
            views: Sequence[silhouette.View] = ()) -> Inspection:
    """The report of one scan against one design, and the status of each scan point.

    ``views``: the scan's calibrated photographs in its own frame, where it keeps them; each bar's size
    is then read from its silhouettes in them (silhouette.py), the cloud's circles standing in elsewhere."""
    tolerances.check()
    laps = Laps()
    report_progress = progress or (lambda what, share: None)

    models = bar_models(design)
    points = np.asarray(points, dtype=float)
    if register not in ("auto", "always", "never"):
        raise UserError(f"{register!r} is not allowed; allowed: auto, always, never", field="--register")
    chosen = _candidates(design, candidates)
    report_progress("segmentation", 0.05)
    seg = segment.segment(points)  # a rigid motion changes no label: segment once, in the scan's frame
    laps.lap("segmentation")
    report_progress("registration", 0.25)
    points, registration = _register(points, seg.instance > 0, models, register)
    seen = _seen_shares(models, points)
    laps.lap("registration")
    order = np.argsort(seg.line, kind="stable")
    bounds = np.searchsorted(seg.line[order], np.arange(len(seg.lines) + 2))
    lines = []
    for k, line in enumerate(seg.lines):
        report_progress("diameters", 0.4 + 0.3 * k / max(1, len(seg.lines)))
        measured = _measure_line(line.id, points[order[bounds[line.id]:bounds[line.id + 1]]], chosen)
        if measured is not None:
            lines.append(measured)
    laps.lap("diameters")
    widths: dict[int, float | None] = {}
    dense_scale = float(np.median([view.dense_scale for view in views])) if views else 1.0
    if views:
        # the fit is recorded where auto then kept the scan's frame: the views move only with the points
        moved_by = registration["scan_to_design"] if registration["registered"] else None
        framed = silhouette.in_frame(views, moved_by)
        _measure_silhouettes(lines, framed, chosen, lambda share: report_progress("silhouettes", 0.7 + 0.2 * share))
        widths = {m.id: silhouette.width_px(_stations(m), 2 * m.radius, framed) for m in models}
        laps.lap("silhouettes")
    _match(lines, models, tolerances.match_distance_m)
    bars = _bar_results(models, lines, seen, chosen, widths, dense_scale)
    spacings = _spacing_results(models, lines, tolerances)
    laps.lap("comparison")
    report_progress("report", 0.95)
    issues = _issues(bars, spacings, {line.id: line for line in lines})
    report = {
        "registration": registration,
        "warnings": registration.get("warnings", []) + _thin_bars_warning(bars, dense_scale),
        "tolerances": asdict(tolerances),
        "candidates": [name for name, _ in chosen],
        "diameters_from": _size_sources(bars, len(views)),
        "segmentation": {"bar_instances": len(seg.scores), "line_instances": len(seg.lines),
                         "ground_points": int(seg.ground.sum()), "points": len(points)},
        **({"cloud_image_scale": round(dense_scale, 4)} if views else {}),  # the dense step's, of the photographs
        "bars": bars,
        "spacings": spacings,
        "lines": [_line_record(line) for line in lines],
        "issues": issues,
        "seconds": laps.seconds | {"segmentation_stages": seg.seconds},
    }
    return Inspection(report, _point_status(seg.line, lines, issues))


def _point_status(point_line: np.ndarray, lines: list[MeasuredLine], issues: list[dict]) -> np.ndarray:
    flagged = {b for issue in issues for b in issue["bars"]}
    table = np.full(max([l.id for l in lines] + [int(point_line.max(initial=0))]) + 1, POINT_UNMATCHED, np.int8)
    table[0] = POINT_NOT_REBAR
    for line in lines:
        table[line.id] = (POINT_UNMATCHED if line.bar is None
                          else POINT_ISSUE if line.bar in flagged else POINT_OK)
    return table[point_line]


# ---------------------------------------------------------------- registration

def _register(points: np.ndarray, on_rebar: np.ndarray, models, mode: str) -> tuple[np.ndarray, dict]:
    rebar = points[on_rebar]
    enough = len(rebar) >= MIN_REGISTRATION_POINTS
    distance = BarDistance(models)
    near = _share_on_design(rebar if enough else points, distance)
    record = {"registered": False, "rebar_share_on_design_bars": round(near, 4), "rebar_points": int(len(rebar)),
              "warnings": []}
    if mode == "never" or (mode == "auto" and (near >= IN_FRAME_SHARE or not enough)):
        # auto with too little steel to register on: inspect as it is, and the report says so
        record["decision"] = "in the design's frame already" if enough else "too little steel to register on"
        return points, record
    if not enough:
        raise TooLittleSteel(f"the scan holds {len(rebar)} rebar points, too few to register it to the design "
                             f"(--register always needs {MIN_REGISTRATION_POINTS})")
    # Mostly on the design already: refined from where it is, no search (a site slab's search takes a minute).
    matrix, fit = _best_registration(rebar, models, search=mode == "always" or near < NEAR_FRAME_SHARE)
    moved = transform_points(matrix, points)
    after = _share_on_design(moved[on_rebar], distance)
    record.update(fit, rebar_share_after=round(after, 4))
    if mode == "auto" and after < near + REGISTRATION_GAIN:
        record["decision"] = "kept the scan's frame: registration put no more rebar on the design"
        return points, record
    if fit["fine_rmse_mm"] > POOR_FIT_RMSE_MM:
        record["warnings"].append(f"registration is poor: RMSE {fit['fine_rmse_mm']:.1f} mm to the design "
                                  f"(over {POOR_FIT_RMSE_MM:g} mm); issues may be registration errors")
    record.update(registered=True, decision="registered")
    return moved, record


def _share_on_design(points: np.ndarray, distance: BarDistance) -> float:
    sample = points[np.random.default_rng(0).choice(len(points), min(len(points), 20_000), replace=False)]
    return float((np.abs(distance.query(sample, exact_within=IN_FRAME_M)[1]) < IN_FRAME_M).mean())


def _best_registration(rebar: np.ndarray, models, search: bool = True) -> tuple[np.ndarray, dict]:
    """The scan's own frame and (``search``) upright coarse starts, each refined by ICP; the best refined
    finely."""
    surface = _design_surface(models)
    tree = cKDTree(surface)
    # The coarse starts need the shape, not every sample; and a point far off a dense surface costs its
    # query every sample within that distance (a site slab's search took most of a minute).
    coarse_surface = surface[::max(COARSE_SURFACE_STEP, len(surface) // MAX_COARSE_SAMPLES)]
    coarse_tree = cKDTree(coarse_surface)
    rng = np.random.default_rng(0)
    probe = rebar[rng.choice(len(rebar), min(len(rebar), 4000), replace=False)]
    scored = []
    for start in [np.hstack([np.eye(3), np.zeros((3, 1))])] + (_coarse_starts(rebar, surface) if search else []):
        matrix = _icp(probe, coarse_surface, start, (0.1, 0.03), coarse_tree)
        scored.append((_rmse(transform_points(matrix, probe), tree), _turn_from_identity_deg(matrix), matrix, start))
    # A grid fits itself turned by a half or quarter turn nearly as well: of the starts that fit about as
    # well as the best, the one that turns the scan least is the scan's own orientation.
    best = min(item[0] for item in scored)
    _, _, matrix, start = min((item for item in scored if item[0] <= 1.1 * best + 0.5e-3), key=lambda item: item[1])
    fine = rebar[rng.choice(len(rebar), min(len(rebar), 40_000), replace=False)]
    matrix = _icp(fine, surface, matrix, (0.02, 0.008, 0.004), tree)
    turn = np.degrees(np.arctan2(matrix[1, 0], matrix[0, 0]))
    return matrix, {"coarse_rmse_mm": round(_rmse(transform_points(start, fine), tree) * 1000, 2),
                    "fine_rmse_mm": round(_rmse(transform_points(matrix, fine), tree) * 1000, 2),
                    "tilt_deg": round(float(np.degrees(np.arccos(np.clip(matrix[2, 2], -1.0, 1.0)))), 3),
                    "turn_deg": round(float(turn), 3), "scan_to_design": np.round(matrix, 9).tolist()}


COARSE_SURFACE_STEP = 4
MAX_COARSE_SAMPLES = 40_000
MAX_SURFACE_SAMPLES = 600_000  # the design's surface for ICP: dense on small members, bounded on site slabs


def _design_surface(models) -> np.ndarray:
    area = sum(2 * np.pi * m.radius * np.linalg.norm(np.diff(m.points, axis=0), axis=1).sum() for m in models)
    density = min(2e5, MAX_SURFACE_SAMPLES / max(area, 1e-9))
    return sample_surface(models, density_per_m2=density, rng=np.random.default_rng(0)).points


def _turn_from_identity_deg(matrix: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(matrix[:, :3]) - 1) / 2, -1.0, 1.0))))


def _icp(points: np.ndarray, surface: np.ndarray, start: np.ndarray, reaches, tree: cKDTree) -> np.ndarray:
    matrix = start
    for reach in reaches:
        step, _ = icp_refine(transform_points(matrix, points), surface, max_distance_m=reach, iterations=30,
                             tree=tree, upright=True)
        matrix = _compose(step, matrix)
    return matrix


def _rmse(points: np.ndarray, tree: cKDTree, cap: float = 0.05) -> float:
    """Root mean square distance to the design's surface, each capped (unmodelled points count, not dominate)."""
    return float(np.sqrt(np.mean(np.minimum(tree.query(points, workers=-1)[0], cap) ** 2)))


def _coarse_starts(source: np.ndarray, target: np.ndarray, turns: int = 12) -> list[np.ndarray]:
    """Centroids matched, then turned about the vertical in 30-degree steps, upright only: scans are
    Z-up (--up), and a square mesh's principal axes in its plane are arbitrary anyway."""
    cs, ct = source.mean(0), target.mean(0)
    starts = []
    for k in range(turns):
        c, s = np.cos(2 * np.pi * k / turns), np.sin(2 * np.pi * k / turns)
        rotation = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        starts.append(np.hstack([rotation, (ct - rotation @ cs)[:, None]]))
    return starts


def _compose(step: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return np.hstack([step[:, :3] @ matrix[:, :3], (step[:, :3] @ matrix[:, 3] + step[:, 3])[:, None]])


# ---------------------------------------------------------------- measuring

def _candidates(design: dict, candidates) -> tuple:
    """``auto``: the standard series the design's bars come from (JIS/CNS D10-D32 or ASTM #3-#11)."""
    if candidates != "auto":
        return _chosen_candidates(candidates)
    names = [bar["designation"] for bar in design["bars"]]
    if names and all(n.startswith("#") for n in names):
        return dia.CANDIDATE_SETS["astm"]
    if names and all(n.startswith("CNS") for n in names):
        return dia.CANDIDATE_SETS["cns"]
    return dia.resolve_candidates([d for d in ("D10", "D13", "D16", "D19", "D22", "D25", "D29", "D32")
                                   if d in rebar_tables.BAR_SIZES])


def _chosen_candidates(candidates) -> tuple:
    """A set name (cns, astm) or a list of designations (or (designation, diameter_mm) pairs)."""
    allowed = f"allowed: auto, {', '.join(dia.CANDIDATE_SETS)} or designations like D10,D13"
    if isinstance(candidates, str):
        if candidates.lower() not in dia.CANDIDATE_SETS:
            raise UserError(f"{candidates!r} is not a set of sizes; {allowed}", field="--diameters")
        return dia.CANDIDATE_SETS[candidates.lower()]
    unknown = [c for c in candidates if isinstance(c, str) and rebar_tables.bar_size(c) is None]
    if unknown or not candidates:
        raise UserError(f"{', '.join(map(repr, unknown)) or 'no size'} is not a known bar size; {allowed}",
                        field="--diameters")
    return dia.resolve_candidates(candidates)


def _measure_silhouettes(lines: list[MeasuredLine], views, candidates, progress) -> None:
    """Each line's radius votes from its silhouettes, about the centreline its slice circles gave."""
    radii = [size / 2000.0 for _, size in candidates]
    axes = []
    for line in lines:
        direction = line.piece.end - line.piece.start
        length = float(np.linalg.norm(direction))
        # the cloud's size, kept to the candidates' range, only scales the profile's reach
        radius = float(np.clip(line.diameter.diameter_lsq_mm / 2000.0, min(radii), max(radii)))
        axes.append(silhouette.Axis(line.piece.start, direction / max(length, 1e-9), 0.0, length,
                                    radius if np.isfinite(radius) else min(radii)))
    for line, votes in zip(lines, silhouette.radii(axes, views, radii, progress)):
        line.silhouette = votes


def _measure_line(line_id: int, pts: np.ndarray, candidates) -> MeasuredLine | None:
    measured = dia.inspect_line(pts, candidates)
    if measured.designation_hough is None:
        return None
    origin, direction = measured.centreline_origin, measured.centreline_direction
    t = (pts - origin) @ direction
    low, high = np.percentile(t, [1, 99])
    piece = spacing.Piece(line_id, origin + low * direction, origin + high * direction)
    return MeasuredLine(line_id, len(pts), piece, measured)


def design_pieces(models) -> list[spacing.Piece]:
    """Each design bar's straight runs: its centreline cut where it turns by more than
    RUN_TURN_DEG (a tie's corners), so a gently bowed bar stays one run, as it stays one line."""
    pieces = []
    for model in models:
        points = polyline(list(model.pieces), 0.02, 1e-4)
        start = 0
        for k in range(1, len(points)):
            if k == len(points) - 1 or _turn_deg(points[start], points[start + 1], points[k], points[k + 1]) > RUN_TURN_DEG:
                if np.linalg.norm(points[k] - points[start]) > MIN_PIECE_M:
                    pieces.append(_fitted_piece(model.id, points[start:k + 1]))
                start = k
    return pieces


def _fitted_piece(owner: int, run: np.ndarray) -> spacing.Piece:
    """The least-squares line through a run, as a measured line is one through its slice centres
    (a chord would sit off a bowed bar by its whole sagitta)."""
    dense = np.vstack([np.linspace(a, b, 5, endpoint=False) for a, b in zip(run[:-1], run[1:])] + [run[-1:]])
    centre = dense.mean(0)
    direction = np.linalg.eigh(np.cov((dense - centre).T))[1][:, -1]
    t = (run - centre) @ direction
    return spacing.Piece(owner, centre + t.min() * direction, centre + t.max() * direction)


def _turn_deg(a0, a1, b0, b1) -> float:
    u, v = a1 - a0, b1 - b0
    cos = u @ v / max(np.linalg.norm(u) * np.linalg.norm(v), 1e-18)
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def _match(lines: list[MeasuredLine], models, max_distance: float) -> None:
    """Each line to the design bar whose parallel pieces its centreline runs closest to (vote over stations)."""
    pieces = design_pieces(models)
    if not pieces:
        return
    radius = {m.id: m.radius for m in models}
    for line in lines:
        _match_line(line, pieces, radius, max_distance)
    _drop_lines_beside_their_bar(lines, radius)
    _match_moved_bars(lines, pieces, radius, max_distance)


def _match_line(line: MeasuredLine, pieces: list[spacing.Piece], radius: dict, max_distance: float) -> None:
    """``line`` to the owner of ``pieces`` it runs along, where that lies within ``max_distance``."""
    parallel = [p for p in pieces if abs(p.direction @ line.piece.direction) > np.cos(np.radians(spacing.PARALLEL_DEG))]
    if not parallel:
        return
    n = max(2, int(line.piece.length / MATCH_STATION_M))
    stations = line.piece.start + np.outer(np.linspace(0, 1, n), line.piece.end - line.piece.start)
    distance = _point_segment_distance(stations, np.array([p.start for p in parallel]), np.array([p.end for p in parallel]))
    nearest = distance.argmin(1)
    votes = np.array([p.owner for p in parallel])[nearest]
    counts = np.bincount(votes)
    winner = int(counts.argmax())
    mine = distance[np.arange(n), nearest][votes == winner]
    typical = float(np.median(mine))
    runs_along = counts[winner] >= MIN_VOTE_SHARE * n and np.ptp(mine) <= MAX_SPREAD_DIAMETERS * 2 * radius[winner]
    if typical <= max_distance and runs_along:
        line.bar, line.match_distance_mm = winner, round(typical * 1000, 2)


def _match_moved_bars(lines: list[MeasuredLine], pieces: list[spacing.Piece], radius: dict,
                      max_distance: float) -> None:
    """Lines left unmatched, each to the nearest bar within reach that no line matched.

    A bar moved past half its spacing (a tie slid along the column) lies nearer its neighbour's place
    than its own, and the neighbour's own lines hold that place, so its lines were dropped there.  A
    bar that is truly missing has no steel near its place to give it a line.
    """
    held = {line.bar for line in lines if line.bar is not None}
    free = [p for p in pieces if p.owner not in held]
    if not free:
        return
    for line in lines:
        if line.bar is None:
            _match_line(line, free, radius, max_distance)


def _drop_lines_beside_their_bar(lines: list[MeasuredLine], radius: dict) -> None:
    """Unmatch the lines of a bar that lie two bar diameters or more farther off it than its nearest
    lines, and everything farther still: a bar's pieces lie on one line, so those are something else.
    On a site slab that was a fit across two neighbours' points, which paired with the next bar's
    line took the spacing several centimetres off; on a column, a tie slid past half its spacing,
    whose lines outnumbered the neighbour's own."""
    for bar in {line.bar for line in lines if line.bar is not None}:
        mine = sorted((line for line in lines if line.bar == bar), key=lambda line: line.match_distance_mm)
        gaps = np.diff([line.match_distance_mm for line in mine])
        beyond = np.flatnonzero(gaps >= 4000 * radius[bar])
        for line in mine[beyond[0] + 1:] if len(beyond) else []:
            line.bar, line.match_distance_mm = None, None


def _point_segment_distance(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    d = ends - starts
    t = np.clip(np.einsum("pk,sk->ps", points, d) - np.einsum("sk,sk->s", starts, d), 0, None)
    t = np.minimum(t / np.einsum("sk,sk->s", d, d), 1.0)
    closest = starts[None] + t[..., None] * d[None]
    return np.linalg.norm(points[:, None] - closest, axis=2)


# ---------------------------------------------------------------- comparing

def same_size(a: str, b: str) -> bool:
    sa, sb = rebar_tables.bar_size(a), rebar_tables.bar_size(b)
    return sa is not None and sb is not None and abs(sa.diameter_mm - sb.diameter_mm) < SAME_SIZE_MM


def _seen_shares(models, points: np.ndarray) -> dict[int, tuple[float, float]]:
    """Per design bar, (share of its centreline's stations with scan points of any kind within
    SEEN_REACH_M, share with points where its own surface would be).  The first is what the capture
    saw there, steel or ground: a bar absent from a region the cameras saw leaves the ground or its
    neighbours in view; one never in view leaves nothing.  The second tells a bar that is there but
    was not told apart from a neighbour it touches (a lap splice beside its main bar) from one that is
    absent, where only the neighbours' contact lines and crossing bars come that close."""
    tree = cKDTree(points[:: max(1, len(points) // 400_000)])
    shares = {}
    for model in models:
        stations = _stations(model)
        if not len(stations):
            shares[model.id] = (0.0, 0.0)
            continue
        seen = tree.query_ball_point(stations, SEEN_REACH_M, return_length=True)
        steel = tree.query_ball_point(stations, model.radius + STEEL_REACH_M, return_length=True)
        shares[model.id] = (float(np.mean(seen > 0)), float(np.mean(steel > 0)))
    return shares


def _stations(model) -> np.ndarray:
    return polyline(list(model.pieces), MATCH_STATION_M, 1e-4)


def _bar_results(models, lines: list[MeasuredLine], seen: dict[int, tuple[float, float]], candidates,
                 widths: dict[int, float | None], dense_scale: float = 1.0) -> list[dict]:
    """``widths``: each bar's width in pixels in the scan's photographs, where it keeps them; ``dense_scale``:
    the size the cloud's dense step read them at, over theirs."""
    results = []
    for model in models:
        mine = [line for line in lines if line.bar == model.id]
        seen_share, steel_share = seen.get(model.id, (0.0, 0.0))
        record = {"id": model.id, "role": model.role, "designation": model.designation,
                  "lines": [line.id for line in mine], "seen_share": round(seen_share, 3),
                  "steel_share": round(steel_share, 3)}
        width = widths.get(model.id)
        resolved = width is None or width * dense_scale >= MIN_RESOLVED_WIDTH_PX
        if widths:
            record["width_px"] = None if width is None else round(width, 1)
        if not mine:
            record.update(status=_unmatched_status(seen_share, steel_share, resolved), measured=None)
        else:
            votes: dict[str, int] = {}
            for line in mine:
                for s in line.diameter.slices:
                    votes[s.hough.designation] = votes.get(s.hough.designation, 0) + 1
            hough = max(votes, key=votes.get)
            lsq_mm = float(np.median([line.diameter.diameter_lsq_mm for line in mine]))
            record["measured"] = {"hough": hough, "hough_vote_share": round(votes[hough] / sum(votes.values()), 3),
                                  "lsq_mm": round(lsq_mm, 2), "lsq": dia.nearest_designation(lsq_mm, [
                                      (name, size) for name, size in _series_of(hough)]),
                                  "points": sum(line.points for line in mine), "slices": sum(votes.values())}
            record["measured"].update(_silhouette_size(mine, candidates) or {"designation": hough, "source": "cloud"})
            resolved = resolved or record["measured"]["source"] == "silhouettes"  # its outlines measured it
            record["status"] = _diameter_status(record["measured"], model.designation, resolved)
        if widths:
            record["resolved"] = resolved
        if model.role == "chair":  # supports, not designed reinforcement: reported, never an issue
            record["status"] = "not_inspected"
        results.append(record)
    return results


def _unmatched_status(seen_share: float, steel_share: float, resolved: bool = True) -> str:
    """A design bar no measured line matched: never in view (or too thin in the photographs to tell),
    there but not told apart, or missing."""
    if seen_share < MIN_SEEN_SHARE:
        return "not_seen"
    if steel_share >= UNRESOLVED_STEEL_SHARE:
        return "unresolved"
    return "missing" if resolved else "not_seen"


def _thin_bars_warning(bars: list[dict], dense_scale: float = 1.0) -> list[str]:
    """The report's word on bars the cloud's images were too coarse for, with what would resolve them."""
    judged = [bar for bar in bars if bar["role"] != "chair" and bar.get("width_px") is not None]
    thin = [bar for bar in judged if not bar["resolved"]]
    if not thin:
        return []
    narrowest = min(thin, key=lambda bar: bar["width_px"])
    short = narrowest["width_px"] / MIN_RESOLVED_WIDTH_PX  # in the photographs
    where = "the photographs" if dense_scale == 1 else f"the images the cloud was made from ({dense_scale:.0%} size)"
    if short >= 1:  # the photographs resolve it: the cloud was made too small
        advice = f"make the cloud from {1 / (short * dense_scale):.1f}x larger images (reconstruct --max-image-size)"
    else:
        advice = f"photograph from {short:.0%} as far away or at {1 / short:.1f}x the resolution"
        advice += ", and make the cloud at their full size (reconstruct --max-image-size)" if dense_scale < 1 else ""
    return [f"{len(thin)} of {len(judged)} bars are under {MIN_RESOLVED_WIDTH_PX:g} px wide in {where} and not "
            f"sized by their outlines (narrowest: bar {narrowest['id']}, {narrowest['designation']}, "
            f"{narrowest['width_px'] * dense_scale:.1f} px): whether they are there and their sizes are not judged; "
            f"{advice}"]


def _size_sources(bars: list[dict], photographs: int) -> dict:
    """How many bars the photographs' silhouettes sized, and how many the cloud's circles."""
    sources = [bar["measured"]["source"] for bar in bars if bar["measured"] is not None]
    return {"photographs": photographs, "silhouettes": sources.count("silhouettes"), "cloud": sources.count("cloud")}


def _silhouette_size(lines: list[MeasuredLine], candidates) -> dict | None:
    """The size the bar's silhouettes agree on, where enough stations of its lines were measured."""
    votes = silhouette.Votes.pooled([line.silhouette for line in lines if line.silhouette is not None])
    size_mm = silhouette.diameter_mm(votes)
    if size_mm is None:
        return None
    return {"designation": dia.nearest_designation(size_mm, candidates), "source": "silhouettes",
            "silhouette_mm": round(size_mm, 2), "silhouette_stations": votes.stations}


def _diameter_status(measured: dict, designation: str, resolved: bool = True) -> str:
    """ok where the judged size is the design's, uncertain wherever the photographs do not resolve the bar
    (a size there is the cloud's noise, right or wrong).  A wrong size is an issue only where the cloud
    bears it out too, its sections mostly voting for it and its circles naming it: the silhouettes then
    agree with it, never stand in for it, so they can clear a bar but not accuse one alone."""
    judged = measured["designation"]
    if not resolved:
        return "diameter_uncertain"
    if same_size(judged, designation):
        return "ok"
    supported = (measured["hough_vote_share"] >= MIN_DIAMETER_VOTE_SHARE
                 and same_size(measured["hough"], judged) and same_size(measured["lsq"], judged))
    return "wrong_diameter" if supported else "diameter_uncertain"


def _series_of(designation: str) -> list[tuple[str, float]]:
    prefix = designation.split(" ")[0] if designation.startswith("CNS") else designation[0]
    return [(name, size.diameter_mm) for name, size in rebar_tables.BAR_SIZES.items()
            if (name.startswith(prefix) and (prefix == "CNS" or not name.startswith("CNS")))]


def designed_spacings(models) -> dict[tuple[int, int], tuple[str, float]]:
    """(kind, spacing in m) per pair of neighbouring bars of one role set: what a report's spacings are
    judged against, and (of an as-built's bar models) what they truly are."""
    by_id = {m.id: m for m in models}
    pieces = design_pieces(models)
    designed = {}
    for roles in SPACED_ROLE_SETS:
        kind = "tie" if roles == TIE_ROLES else "bar"
        for pair, value in spacing.bar_spacings([p for p in pieces if by_id[p.owner].role in roles]).items():
            designed[pair] = (kind, value)
    return designed


def _spacing_results(models, lines: list[MeasuredLine], tolerances: Tolerances) -> list[dict]:
    by_id = {m.id: m for m in models}
    results = []
    for (a, b), (kind, design_m) in designed_spacings(models).items():
        member_mm = _member_size_mm(by_id[a]) if kind == "tie" else 0.0
        tolerance_mm = tolerances.spacing_tolerance_mm(design_m * 1000, kind, member_mm)
        lines_a, lines_b = (_lines_for_spacing([l for l in lines if l.bar == bar]) for bar in (a, b))
        towards = np.mean(by_id[b].points, axis=0) - np.mean(by_id[a].points, axis=0)  # where b lies from a
        found = spacing.measured_spacing([l.piece for l in lines_a], [l.piece for l in lines_b], towards)
        record = {"bars": [a, b], "kind": kind, "design_mm": round(design_m * 1000, 2),
                  "tolerance_mm": round(tolerance_mm, 2), "lines": [[l.id for l in lines_a],
                                                                    [l.id for l in lines_b]]}
        if found is None:
            record.update(measured_mm=None, error_mm=None, overlap_m=None, status="not_measured")
        else:
            measured_mm = round(found[0] * 1000, 2)
            # Judged on the values the report prints, so a spacing shown at the limit is within it.
            error_mm = round(measured_mm - record["design_mm"], 2)
            record.update(measured_mm=measured_mm, error_mm=error_mm, overlap_m=round(found[1], 3),
                          status="ok" if abs(error_mm) <= record["tolerance_mm"] else "out_of_tolerance")
        results.append(record)
    return results


def _lines_for_spacing(lines: list[MeasuredLine]) -> list[MeasuredLine]:
    """A bar's lines less those running beside a better one of its own: a line through stray points
    and ground beside a bar, most of whose slices' fits ran away, sat 18 mm off the bar's own line
    on a 6 m slab and took the spacing 20 mm off.  Where a bar has no other line there, it stays (a
    column's half-seen mains run away in most slices yet hold their axis)."""
    def shadowed(line: MeasuredLine) -> bool:
        return line.runaway_share > 0.5 and any(
            other.runaway_share < line.runaway_share
            and spacing.overlap_share(line.piece, other.piece) > 0.5 for other in lines if other is not line)
    return [line for line in lines if not shadowed(line)]


def _member_size_mm(tie) -> float:
    """A tie's least plan dimension (centreline), for the tie-spacing tolerance."""
    extent = np.sort(np.ptp(tie.points, axis=0))
    return float(extent[1] * 1000)


def _issues(bars: list[dict], spacings: list[dict], lines: dict[int, MeasuredLine]) -> list[dict]:
    """Every issue with the evidence it rests on: the lines and their points, the fitted circles, the
    measured and designed values.  A bar never in view is not an issue: it is listed as not_seen; nor
    is one with steel all along it that no line was told apart for (unresolved)."""
    issues = []
    for bar in bars:
        if bar["status"] == "missing":
            issues.append({"key": f"missing:{bar['id']}", "kind": "missing_bar", "bars": [bar["id"]],
                           "design": bar["designation"], "measured": None,
                           "evidence": {"lines": [], "seen_share": bar["seen_share"],
                                        "steel_share": bar["steel_share"]},
                           "message": f"bar {bar['id']} ({bar['designation']}, {bar['role']}) was not found, "
                                      f"though {bar['seen_share']:.0%} of it was in view"})
        elif bar["status"] == "wrong_diameter":
            measured = bar["measured"]
            issues.append({"key": f"diameter:{bar['id']}", "kind": "wrong_diameter", "bars": [bar["id"]],
                           "design": bar["designation"], "measured": measured["designation"],
                           "evidence": {"lines": [_circle_evidence(lines[i]) for i in bar["lines"]],
                                        "points": measured["points"], "slices": measured["slices"],
                                        "hough_vote_share": measured["hough_vote_share"],
                                        "lsq_mm": measured["lsq_mm"], "silhouette_mm": measured.get("silhouette_mm"),
                                        "silhouette_stations": measured.get("silhouette_stations")},
                           "message": f"bar {bar['id']} is {measured['designation']} ({_size_evidence(measured)}), "
                                      f"designed {bar['designation']}"})
    for item in spacings:
        if item["status"] == "out_of_tolerance":
            a, b = item["bars"]
            issues.append({"key": f"spacing:{a}-{b}", "kind": f"{item['kind']}_spacing", "bars": [a, b],
                           "design": item["design_mm"], "measured": item["measured_mm"],
                           "evidence": {"lines": item["lines"], "overlap_m": item["overlap_m"],
                                        "error_mm": item["error_mm"], "tolerance_mm": item["tolerance_mm"],
                                        "points": sum(lines[i].points for side in item["lines"] for i in side)},
                           "message": f"spacing of bars {a} and {b} is {item['measured_mm']:g} mm, designed "
                                      f"{item['design_mm']:g} +- {item['tolerance_mm']:g} mm (over "
                                      f"{item['overlap_m']:.2f} m)"})
    return issues


def _size_evidence(measured: dict) -> str:
    cloud = (f"{measured['hough_vote_share']:.0%} of {measured['slices']} sections, LSQ {measured['lsq_mm']:g} mm "
             f"over {measured['points']:,} points")
    if measured["source"] != "silhouettes":
        return cloud
    return f"silhouettes {measured['silhouette_mm']:g} mm at {measured['silhouette_stations']:,} stations; {cloud}"


def _circle_evidence(line: MeasuredLine) -> dict:
    """A line's fitted circles: the median slice circle's centre (3D) and diameter, and its points."""
    trusted = [s for s in line.diameter.slices if not s.runaway] or line.diameter.slices
    middle = trusted[len(trusted) // 2]
    return {"line": line.id, "points": line.points, "slices": len(line.diameter.slices),
            "runaway_slices": sum(s.runaway for s in line.diameter.slices),
            "hough": line.diameter.designation_hough, "lsq_mm": round(line.diameter.diameter_lsq_mm, 2),
            "circle": {"centre_m": np.round(middle.centre_3d, 5).tolist(), "diameter_mm": round(middle.lsq.diameter_mm, 2),
                       "rms_mm": round(middle.lsq.rms_m * 1000, 3) if np.isfinite(middle.lsq.rms_m) else None,
                       "inliers": middle.lsq.inliers}}


def _line_record(line: MeasuredLine) -> dict:
    d = line.diameter
    return {"id": line.id, "points": line.points, "bar": line.bar, "match_distance_mm": line.match_distance_mm,
            "hough": d.designation_hough, "hough_vote_share": round(d.vote_share, 3),
            "lsq_mm": round(d.diameter_lsq_mm, 2), "slices": len(d.slices),
            "runaway_slices": sum(s.runaway for s in d.slices),
            "start_m": np.round(line.piece.start, 5).tolist(), "end_m": np.round(line.piece.end, 5).tolist()}


# ---------------------------------------------------------------- tracking

def track(reports: list[dict], names: list[str]) -> dict:
    """Issues across checkpoints: for each one, its state at every checkpoint (open, closed, or not
    checked where that checkpoint's scan could not tell: its bar not seen or its size not judged, its
    spacing not measured), and between consecutive checkpoints which persist, which are resolved,
    which went unchecked and which are new."""
    keyed = [{issue["key"]: issue for issue in report["issues"]} for report in reports]
    every = sorted(set().union(*keyed), key=lambda k: (k.split(":")[0], k))
    unchecked = [_unchecked(every, report) for report in reports]
    history = [{"key": key, "kind": next(k[key]["kind"] for k in keyed if key in k),
                "states": ["open" if key in k else "not_checked" if key in blind else "closed"
                           for k, blind in zip(keyed, unchecked)]} for key in every]
    steps = []
    for (before, after), (a, b), blind in zip(zip(keyed, keyed[1:]), zip(names, names[1:]), unchecked[1:]):
        gone = set(before) - set(after)
        steps.append({"from": a, "to": b, "persisting": sorted(set(before) & set(after)),
                      "resolved": sorted(gone - blind), "not_checked": sorted(gone & blind),
                      "new": sorted(set(after) - set(before))})
    return {"checkpoints": names, "issues": history, "steps": steps}


def _unchecked(keys: list[str], report: dict) -> set[str]:
    """The issue keys ``report`` could not tell.  A report without bars or spacings (an older one) is
    taken at its word."""
    spacings = {"-".join(map(str, s["bars"])): s["status"] for s in report.get("spacings", [])}
    bars = {str(bar["id"]): bar["status"] for bar in report.get("bars", [])}
    return {key for key in keys if not _told(key, spacings, bars)}


def _told(key: str, spacings: dict[str, str], bars: dict[str, str]) -> bool:
    """Whether a report with these spacing and bar statuses could tell the issue ``key``: its bar seen
    (and, for a size, judged), its spacing measured."""
    kind, _, subject = key.partition(":")
    if kind == "spacing":
        return spacings.get(subject) != "not_measured"
    if kind == "missing":
        return bars.get(subject) != "not_seen"
    return bars.get(subject) not in ("not_seen", "unresolved", "missing", "diameter_uncertain")
