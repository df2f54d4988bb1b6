"""Scan against design: segment, measure diameters and spacings, compare with tolerances, list issues.

The design is a spec (as designed) or an IFC read by ``ifc.read_design``.  The scan is a
point cloud; when it is not in the design's frame (few points on the design's bars) it is
registered first: matched centroids and principal axes turned in 30-degree steps for coarse
starts, each refined by ICP on a few thousand points, the best refined at shrinking distances.  Measured line instances are matched to design bars by their centrelines; a bar's
diameter is the majority of its lines' Hough classes (several lines may show one bar, the
inspection paper's rebar level), a spacing the mean over the lines of its two bars.

Default tolerances (shared/reference/rebar.md): bar spacing +- max(10 % of the spacing, 15 mm)
(AS/NZS); tie and stirrup spacing +- 1/12 of the member's least dimension (ACI 117); diameter:
the measured standard size must be the designed one.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from . import diameter as dia, segment, spacing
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
# Of the points the segmenter calls rebar, this share within IN_FRAME_M of a design bar: the scan is in
# the design's frame already.  Rebar points, not all points: a photogrammetric scan is mostly ground.
IN_FRAME_SHARE = 0.5
MIN_REGISTRATION_POINTS = 100
IN_FRAME_M = 0.005


@dataclass(frozen=True)
class Tolerances:
    spacing_mm: float = 15.0
    spacing_ratio: float = 0.10
    tie_share_of_member: float = 1 / 12
    match_distance_m: float = 0.1  # a measured line farther than this from every design bar is unmatched

    def check(self) -> "Tolerances":
        for name, low, high in (("spacing_mm", 0.0, 1000.0), ("spacing_ratio", 0.0, 1.0),
                                ("tie_share_of_member", 0.0, 1.0), ("match_distance_m", 0.001, 1.0)):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not low < value <= high:
                raise UserError(f"{value!r} is not allowed; allowed: {low} < value <= {high}",
                                field=f"tolerances.{name}")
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


def inspect(design: dict, points: np.ndarray, tolerances: Tolerances = Tolerances(),
            candidates: str | list = "auto", register: str = "auto",
            progress: Callable[[str, float], None] | None = None) -> Inspection:
    """The report of one scan against one design, and the status of each scan point."""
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
    laps.lap("registration")
    order = np.argsort(seg.line, kind="stable")
    bounds = np.searchsorted(seg.line[order], np.arange(len(seg.lines) + 2))
    lines = []
    for k, line in enumerate(seg.lines):
        report_progress("diameters", 0.4 + 0.5 * k / max(1, len(seg.lines)))
        measured = _measure_line(line.id, points[order[bounds[line.id]:bounds[line.id + 1]]], chosen)
        if measured is not None:
            lines.append(measured)
    laps.lap("diameters")
    _match(lines, models, tolerances.match_distance_m)
    bars = _bar_results(models, lines)
    spacings = _spacing_results(models, lines, tolerances)
    laps.lap("comparison")
    report_progress("report", 0.95)
    issues = _issues(bars, spacings)
    report = {
        "registration": registration,
        "tolerances": asdict(tolerances),
        "candidates": [name for name, _ in chosen],
        "segmentation": {"bar_instances": len(seg.scores), "line_instances": len(seg.lines),
                         "ground_points": int(seg.ground.sum()), "points": len(points)},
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
    judged = rebar if enough else points
    sample = judged[np.random.default_rng(0).choice(len(judged), min(len(judged), 20_000), replace=False)]
    near = float((np.abs(BarDistance(models).query(sample, exact_within=IN_FRAME_M)[1]) < IN_FRAME_M).mean())
    if mode == "never" or (mode == "auto" and (near >= IN_FRAME_SHARE or not enough)):
        # auto with too little steel to register on: inspect as it is, and the report says so
        return points, {"registered": False, "rebar_share_on_design_bars": round(near, 4),
                        "rebar_points": int(len(rebar))}
    if not enough:
        raise TooLittleSteel(f"the scan holds {len(rebar)} rebar points, too few to register it to the design "
                             f"(--register always needs {MIN_REGISTRATION_POINTS})")
    surface = sample_surface(models, density_per_m2=2e5, rng=np.random.default_rng(0)).points
    rng = np.random.default_rng(0)
    probe = rebar[rng.choice(len(rebar), min(len(rebar), 4000), replace=False)]
    scored = []
    for start in _coarse_starts(rebar, surface):
        matrix = _icp(probe, surface, start, (0.1, 0.03))
        scored.append((_rmse(transform_points(matrix, probe), surface), matrix, start))
    _, matrix, start = min(scored, key=lambda item: item[0])
    fine = rebar[rng.choice(len(rebar), min(len(rebar), 40_000), replace=False)]
    matrix = _icp(fine, surface, matrix, (0.02, 0.008, 0.004))
    return transform_points(matrix, points), {
        "registered": True, "rebar_share_on_design_bars": round(near, 4),
        "coarse_rmse_mm": round(_rmse(transform_points(start, fine), surface) * 1000, 2),
        "fine_rmse_mm": round(_rmse(transform_points(matrix, fine), surface) * 1000, 2),
        "scan_to_design": np.round(matrix, 9).tolist()}


def _icp(points: np.ndarray, surface: np.ndarray, start: np.ndarray, reaches) -> np.ndarray:
    matrix = start
    for reach in reaches:
        step, _ = icp_refine(transform_points(matrix, points), surface, max_distance_m=reach, iterations=30)
        matrix = _compose(step, matrix)
    return matrix


def _rmse(points: np.ndarray, surface: np.ndarray, cap: float = 0.05) -> float:
    """Root mean square distance to the design's surface, each capped (unmodelled points count, not dominate)."""
    return float(np.sqrt(np.mean(np.minimum(_nearest(points, surface), cap) ** 2)))


def _coarse_starts(source: np.ndarray, target: np.ndarray, turns: int = 12) -> list[np.ndarray]:
    """Centroids matched, principal axes aligned, then turned about the thinnest axis in 30-degree
    steps, both ways up: a square mesh's principal axes in its plane are arbitrary."""
    def frame(p):
        centre = p.mean(0)
        axes = np.linalg.eigh(np.cov((p - centre).T))[1][:, ::-1]
        return centre, axes * np.sign(np.linalg.det(axes))

    cs, axes_s = frame(source)
    ct, axes_t = frame(target)
    starts = []
    for flip in (np.diag([1.0, 1, 1]), np.diag([1.0, -1, -1])):
        for k in range(turns):
            c, s = np.cos(2 * np.pi * k / turns), np.sin(2 * np.pi * k / turns)
            turn = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
            rotation = axes_t @ turn @ flip @ axes_s.T
            starts.append(np.hstack([rotation, (ct - rotation @ cs)[:, None]]))
    return starts


def _compose(step: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return np.hstack([step[:, :3] @ matrix[:, :3], (step[:, :3] @ matrix[:, 3] + step[:, 3])[:, None]])


def _nearest(points: np.ndarray, surface: np.ndarray) -> np.ndarray:
    return cKDTree(surface).query(points, workers=-1)[0]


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


def _measure_line(line_id: int, pts: np.ndarray, candidates) -> MeasuredLine | None:
    measured = dia.inspect_line(pts, candidates)
    if measured.designation_hough is None:
        return None
    origin, direction = measured.centreline_origin, measured.centreline_direction
    t = (pts - origin) @ direction
    low, high = np.percentile(t, [1, 99])
    piece = spacing.Piece(line_id, origin + low * direction, origin + high * direction)
    return MeasuredLine(line_id, len(pts), piece, measured)


def _design_pieces(models) -> list[spacing.Piece]:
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
    pieces = _design_pieces(models)
    if not pieces:
        return
    starts = np.array([p.start for p in pieces])
    ends = np.array([p.end for p in pieces])
    owners = np.array([p.owner for p in pieces])
    directions = np.array([p.direction for p in pieces])
    for line in lines:
        n = max(2, int(line.piece.length / MATCH_STATION_M))
        stations = line.piece.start + np.outer(np.linspace(0, 1, n), line.piece.end - line.piece.start)
        parallel = np.abs(directions @ line.piece.direction) > np.cos(np.radians(spacing.PARALLEL_DEG))
        if not parallel.any():
            continue
        distance = _point_segment_distance(stations, starts[parallel], ends[parallel])
        nearest = distance.argmin(1)
        votes = owners[parallel][nearest]
        winner = int(np.bincount(votes).argmax())
        typical = float(np.median(distance[np.arange(n), nearest][votes == winner]))
        if typical <= max_distance:
            line.bar, line.match_distance_mm = winner, round(typical * 1000, 2)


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


def _bar_results(models, lines: list[MeasuredLine]) -> list[dict]:
    results = []
    for model in models:
        mine = [line for line in lines if line.bar == model.id]
        record = {"id": model.id, "role": model.role, "designation": model.designation,
                  "lines": [line.id for line in mine]}
        if not mine:
            record.update(status="missing", measured=None)
        else:
            votes: dict[str, int] = {}
            for line in mine:
                for s in line.diameter.slices:
                    votes[s.hough.designation] = votes.get(s.hough.designation, 0) + 1
            hough = max(votes, key=votes.get)
            lsq_mm = float(np.median([line.diameter.diameter_lsq_mm for line in mine]))
            record["measured"] = {"hough": hough, "hough_vote_share": round(votes[hough] / sum(votes.values()), 3),
                                  "lsq_mm": round(lsq_mm, 2), "lsq": dia.nearest_designation(lsq_mm, [
                                      (name, size) for name, size in _series_of(hough)])}
            record["status"] = "ok" if same_size(hough, model.designation) else "wrong_diameter"
        if model.role == "chair":  # supports, not designed reinforcement: reported, never an issue
            record["status"] = "not_inspected"
        results.append(record)
    return results


def _series_of(designation: str) -> list[tuple[str, float]]:
    prefix = designation.split(" ")[0] if designation.startswith("CNS") else designation[0]
    return [(name, size.diameter_mm) for name, size in rebar_tables.BAR_SIZES.items()
            if (name.startswith(prefix) and (prefix == "CNS" or not name.startswith("CNS")))]


def _spacing_results(models, lines: list[MeasuredLine], tolerances: Tolerances) -> list[dict]:
    by_id = {m.id: m for m in models}
    pieces = _design_pieces(models)
    results = []
    for roles in SPACED_ROLE_SETS:
        designed = spacing.bar_spacings([p for p in pieces if by_id[p.owner].role in roles])
        kind = "tie" if roles == TIE_ROLES else "bar"
        for (a, b), design_m in designed.items():
            member_mm = _member_size_mm(by_id[a]) if kind == "tie" else 0.0
            tolerance_mm = tolerances.spacing_tolerance_mm(design_m * 1000, kind, member_mm)
            measured = spacing.mean_spacing([l.piece for l in lines if l.bar == a],
                                            [l.piece for l in lines if l.bar == b])
            record = {"bars": [a, b], "kind": kind, "design_mm": round(design_m * 1000, 2),
                      "tolerance_mm": round(tolerance_mm, 2)}
            if measured is None:
                record.update(measured_mm=None, error_mm=None, status="not_measured")
            else:
                error_mm = (measured - design_m) * 1000
                record.update(measured_mm=round(measured * 1000, 2), error_mm=round(error_mm, 2),
                              status="ok" if abs(error_mm) <= tolerance_mm else "out_of_tolerance")
            results.append(record)
    return results


def _member_size_mm(tie) -> float:
    """A tie's least plan dimension (centreline), for the tie-spacing tolerance."""
    extent = np.sort(np.ptp(tie.points, axis=0))
    return float(extent[1] * 1000)


def _issues(bars: list[dict], spacings: list[dict]) -> list[dict]:
    issues = []
    for bar in bars:
        if bar["status"] == "missing":
            issues.append({"key": f"missing:{bar['id']}", "kind": "missing_bar", "bars": [bar["id"]],
                           "design": bar["designation"], "measured": None,
                           "message": f"bar {bar['id']} ({bar['designation']}, {bar['role']}) was not found"})
        elif bar["status"] == "wrong_diameter":
            issues.append({"key": f"diameter:{bar['id']}", "kind": "wrong_diameter", "bars": [bar["id"]],
                           "design": bar["designation"], "measured": bar["measured"]["hough"],
                           "message": f"bar {bar['id']} is {bar['measured']['hough']}, designed "
                                      f"{bar['designation']}"})
    for item in spacings:
        if item["status"] == "out_of_tolerance":
            a, b = item["bars"]
            issues.append({"key": f"spacing:{a}-{b}", "kind": f"{item['kind']}_spacing", "bars": [a, b],
                           "design": item["design_mm"], "measured": item["measured_mm"],
                           "message": f"spacing of bars {a} and {b} is {item['measured_mm']:.1f} mm, designed "
                                      f"{item['design_mm']:.1f} +- {item['tolerance_mm']:.1f} mm"})
    return issues


def _line_record(line: MeasuredLine) -> dict:
    d = line.diameter
    return {"id": line.id, "points": line.points, "bar": line.bar, "match_distance_mm": line.match_distance_mm,
            "hough": d.designation_hough, "hough_vote_share": round(d.vote_share, 3),
            "lsq_mm": round(d.diameter_lsq_mm, 2), "slices": len(d.slices),
            "start_m": np.round(line.piece.start, 5).tolist(), "end_m": np.round(line.piece.end, 5).tolist()}


# ---------------------------------------------------------------- tracking

def track(reports: list[dict], names: list[str]) -> dict:
    """Issues across checkpoints: for each one, its state at every checkpoint, and between
    consecutive checkpoints which persist, which are resolved and which are new."""
    keyed = [{issue["key"]: issue for issue in report["issues"]} for report in reports]
    every = sorted(set().union(*keyed), key=lambda k: (k.split(":")[0], k))
    history = [{"key": key, "kind": next(k[key]["kind"] for k in keyed if key in k),
                "states": ["open" if key in k else "closed" for k in keyed]} for key in every]
    steps = []
    for (before, after), (a, b) in zip(zip(keyed, keyed[1:]), zip(names, names[1:])):
        steps.append({"from": a, "to": b, "persisting": sorted(set(before) & set(after)),
                      "resolved": sorted(set(before) - set(after)), "new": sorted(set(after) - set(before))})
    return {"checkpoints": names, "issues": history, "steps": steps}
