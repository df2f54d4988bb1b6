"""The spec: a versioned JSON document describing one scene, in meters.

``normalize`` fills every default (so a written spec.json is complete and
replayable), ``problems`` lists every mistake with its field path and the
allowed range, and ``check`` raises the first one as a ``UserError``.
``bar_models`` turns a valid spec into analytic bars for ground truth.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import appearance, bar_geometry, rebar_tables
from .collisions import interpenetrations
from ..common.errors import UserError

SCHEMA = "rebar_synth/spec"
VERSION = 1
ROLES = ("main", "distribution", "tie", "stirrup", "splice", "chair")
RIB_TYPES = ("plain", "transverse", "bamboo", "helical")
LOD_LEVELS = ("auto", "plain", "coarse", "full")
GROUND_TYPES = ("concrete", "plywood", "soil", "none")
LIGHTING_TYPES = ("hdri", "sky")
STEEL_FINISHES = tuple(appearance.STEEL_FINISHES)
DEFECT_KINDS = ("shift", "diameter", "missing", "tie")  # what model/defects.py injects and records
MAX_BARS = 10_000
MAX_EXTENT_M = 100.0
MAX_DIAMETER_MM = 100.0
MAX_BEND_RADIUS_M = 10_000.0  # a gentle bow of a long bar is a bend of kilometre radius
DEFAULT_GSD_MM = 0.91  # a 26 mm-equivalent phone camera at 1024 x 768 (f = 769 px), 0.7 m away
TOP_LEVEL_FIELDS = ("schema", "version", "seed", "units", "layout", "bars", "geometry",
                    "appearance", "lighting", "ground", "capture", "defects", "markers", "source")
MARKER_FIELDS = ("type", "family", "id", "size_m", "center_m", "yaw_deg", "normal")
APRILTAG_36H11_IDS = 587
BAR_FIELDS = ("id", "role", "designation", "diameter_mm", "centerline_m", "bend_radius_m",
              "ribs", "appearance")
RIB_FIELDS = ("type", "height_mm", "spacing_mm", "angle_deg")


# ---------------------------------------------------------------- files

def load(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"no such file '{path}'", field="spec")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"'{path}' is not valid JSON ({exc})", field="spec") from None
    if not isinstance(data, dict):
        raise UserError(f"'{path}' must hold a JSON object, not {type(data).__name__}", field="spec")
    return data


def dumps(spec: dict) -> str:
    """Stable JSON: indented objects, number lists on one line, floats rounded to 1e-9."""
    def fmt(value, indent):
        pad = "  " * indent
        if isinstance(value, dict):
            if not value:
                return "{}"
            items = [f'{pad}  {json.dumps(k)}: {fmt(v, indent + 1)}' for k, v in value.items()]
            return "{\n" + ",\n".join(items) + f"\n{pad}}}"
        if isinstance(value, list):
            if all(not isinstance(v, (dict, list)) for v in value):
                return "[" + ", ".join(fmt(v, 0) for v in value) + "]"
            if all(isinstance(v, list) and all(not isinstance(w, (dict, list)) for w in v)
                   for v in value):
                return "[" + ", ".join(fmt(v, 0) for v in value) + "]"
            items = [f"{pad}  {fmt(v, indent + 1)}" for v in value]
            return "[\n" + ",\n".join(items) + f"\n{pad}]"
        if isinstance(value, float):
            rounded = round(value, 9)
            return json.dumps(0.0 if rounded == 0 else rounded)
        return json.dumps(value)
    return fmt(spec, 0) + "\n"


# ---------------------------------------------------------------- defaults

def default_ribs(designation: str, diameter_mm: float, rib_type: str = "transverse") -> dict:
    size = rebar_tables.bar_size(designation)
    scale = diameter_mm / size.diameter_mm if size else 1.0
    height = size.rib_height_mm * scale if size else 0.05 * diameter_mm
    spacing = size.rib_spacing_mm * scale if size else 0.7 * diameter_mm
    if rib_type == "plain":
        return {"type": "plain", "height_mm": 0.0, "spacing_mm": spacing, "angle_deg": 90.0}
    angle = {"transverse": 60.0, "bamboo": 90.0, "helical": 80.0}[rib_type]
    return {"type": rib_type, "height_mm": height, "spacing_mm": spacing, "angle_deg": angle}


def default_bend_radius_m(diameter_mm: float, role: str) -> float:
    return rebar_tables.min_inside_bend_radius_m(diameter_mm / 1000.0, role)


def normalize(spec: dict) -> dict:
    """A copy with every default filled in.  Type errors are left for ``problems``."""
    out = copy.deepcopy(spec)
    out.setdefault("schema", SCHEMA)
    out.setdefault("version", VERSION)
    out.setdefault("seed", 0)
    out.setdefault("units", "m")
    out.setdefault("layout", {"rule": "custom", "params": {}})
    out.setdefault("geometry", {})
    if isinstance(out["geometry"], dict):
        out["geometry"].setdefault("level_of_detail", "auto")
        out["geometry"].setdefault("target_gsd_mm", DEFAULT_GSD_MM)
    seed = out["seed"] if isinstance(out["seed"], int) and out["seed"] >= 0 else 0
    out.setdefault("appearance", appearance.random_steel_defaults(seed))
    out.setdefault("lighting", appearance.random_lighting(seed))
    out.setdefault("ground", appearance.random_ground(seed))
    out.setdefault("capture", {})
    out.setdefault("markers", [])
    out.setdefault("defects", [])
    for marker in out["markers"] if isinstance(out["markers"], list) else []:
        if isinstance(marker, dict):
            marker.setdefault("type", "apriltag")
            marker.setdefault("family", "36h11")
            marker.setdefault("yaw_deg", 0.0)
    finish = out["appearance"].get("finish") if isinstance(out["appearance"], dict) else None
    if not (isinstance(finish, str) and finish in appearance.STEEL_FINISHES):
        finish = appearance.DEFAULT_FINISH  # a wrong one is reported by ``problems``
    bars = out.get("bars")
    if isinstance(bars, list):
        for bar in bars:
            if isinstance(bar, dict):
                _normalize_bar(bar, seed, finish)
    return out


def _normalize_bar(bar: dict, seed: int, finish: str) -> None:
    size = rebar_tables.bar_size(bar.get("designation")) if isinstance(bar.get("designation"), str) else None
    if "diameter_mm" not in bar and size:
        bar["diameter_mm"] = size.diameter_mm
    d = bar.get("diameter_mm")
    if isinstance(d, (int, float)) and not isinstance(d, bool) and math.isfinite(d) and d > 0:
        role = bar.get("role") if bar.get("role") in ROLES else "main"
        bar.setdefault("bend_radius_m", default_bend_radius_m(float(d), role))
        ribs = bar.setdefault("ribs", {})
        if isinstance(ribs, dict):
            rib_type = ribs.get("type", "transverse")
            if rib_type in RIB_TYPES:
                for key, value in default_ribs(bar.get("designation", ""), float(d), rib_type).items():
                    ribs.setdefault(key, value)
    if isinstance(bar.get("id"), int):
        bar.setdefault("appearance", appearance.random_bar_appearance(seed, bar["id"], finish))


# ---------------------------------------------------------------- validation

def check(spec: dict) -> dict:
    """Normalize and validate; raise the first problem as a UserError."""
    if not isinstance(spec, dict):
        raise UserError(f"must be a JSON object, not {type(spec).__name__}", field="spec")
    full = normalize(spec)
    found = problems(full)
    if found:
        more = f" (and {len(found) - 1} more problem{'s' if len(found) > 2 else ''})" if len(found) > 1 else ""
        raise UserError(found[0] + more)
    return full


def problems(spec: dict) -> list[str]:
    """Every mistake in a normalized spec, each naming its field and what is allowed."""
    errs: list[str] = []
    for key in spec:
        if key not in TOP_LEVEL_FIELDS:
            errs.append(f"{key}: unknown field; allowed: {', '.join(TOP_LEVEL_FIELDS)}")
    if spec.get("schema") != SCHEMA:
        errs.append(f"schema: {spec.get('schema')!r} is not a Rebar Synth spec; expected {SCHEMA!r}")
    if spec.get("version") != VERSION:
        errs.append(f"version: {spec.get('version')!r} is not supported; supported: {VERSION}")
    if spec.get("units") != "m":
        errs.append(f"units: {spec.get('units')!r} is not allowed; a spec is in meters ('m')")
    _integer(spec.get("seed"), "seed", 0, 2**32 - 1, errs)
    _check_section_types(spec, errs)
    _check_markers(spec.get("markers"), errs)
    _check_defects(spec.get("defects"), errs)
    bars = spec.get("bars")
    if not isinstance(bars, list) or not bars:
        errs.append("bars: must be a non-empty list of bars")
        return errs
    if len(bars) > MAX_BARS:
        errs.append(f"bars: {len(bars)} bars is too many; allowed: 1 to {MAX_BARS}")
        return errs
    seen: dict[int, int] = {}
    bar_errs_before = len(errs)
    for i, bar in enumerate(bars):
        _check_bar(bar, f"bars[{i}]", errs)
        bar_id = bar.get("id") if isinstance(bar, dict) else None
        if isinstance(bar_id, int) and not isinstance(bar_id, bool):
            if bar_id in seen:
                errs.append(f"bars[{i}].id: {bar_id} is already used by bars[{seen[bar_id]}]; ids must be unique")
            seen.setdefault(bar_id, i)
    if len(errs) == bar_errs_before:
        errs.extend(interpenetrations(bar_models(spec)))
    return errs


def _check_section_types(spec: dict, errs: list[str]) -> None:
    for key in ("layout", "geometry", "appearance", "lighting", "ground", "capture"):
        if not isinstance(spec.get(key), dict):
            errs.append(f"{key}: must be a JSON object")
    geometry = spec.get("geometry")
    if isinstance(geometry, dict):
        _choice(geometry.get("level_of_detail"), "geometry.level_of_detail", LOD_LEVELS, errs)
        _number(geometry.get("target_gsd_mm"), "geometry.target_gsd_mm", 0.0, 100.0, errs, low_open=True)
    look = spec.get("appearance")
    if isinstance(look, dict):
        _choice(look.get("finish", appearance.DEFAULT_FINISH), "appearance.finish", STEEL_FINISHES, errs)
    ground = spec.get("ground")
    if isinstance(ground, dict):
        _choice(ground.get("type"), "ground.type", GROUND_TYPES, errs)
        _number(ground.get("size_m", 4.0), "ground.size_m", 0.0, MAX_EXTENT_M, errs, low_open=True)
        if not isinstance(ground.get("texture_follows_capture", True), bool):
            errs.append(f"ground.texture_follows_capture: {ground['texture_follows_capture']!r} is not allowed; "
                        "allowed: true (scale the texture to the capture's GSD) or false")
    lighting = spec.get("lighting")
    if isinstance(lighting, dict):
        _choice(lighting.get("type"), "lighting.type", LIGHTING_TYPES, errs)
        _number(lighting.get("strength", 1.0), "lighting.strength", 0.0, 100.0, errs)
        if lighting.get("type") == "hdri" and not isinstance(lighting.get("file"), str):
            errs.append("lighting.file: an HDRI lighting needs a file (a path or 'builtin:<name>')")


def _unknown_fields(section: dict, path: str, allowed: tuple[str, ...], errs: list[str]) -> None:
    for key in section:
        if key not in allowed:
            errs.append(f"{path}.{key}: unknown field; allowed: {', '.join(allowed)}")


def _check_markers(markers, errs: list[str]) -> None:
    """Calibration targets: AprilTags of family 36h11 where the spec puts them (``center_m``), facing
    ``normal`` (default up: lying flat; a card on a column's face looks sideways)."""
    if not isinstance(markers, list):
        errs.append("markers: must be a list of markers")
        return
    for i, marker in enumerate(markers):
        path = f"markers[{i}]"
        if not isinstance(marker, dict):
            errs.append(f"{path}: must be a JSON object")
            continue
        _unknown_fields(marker, path, MARKER_FIELDS, errs)
        _choice(marker.get("type"), f"{path}.type", ("apriltag",), errs)
        _choice(marker.get("family"), f"{path}.family", ("36h11",), errs)
        _integer(marker.get("id"), f"{path}.id", 0, APRILTAG_36H11_IDS - 1, errs)
        _number(marker.get("size_m"), f"{path}.size_m", 0.0, 2.0, errs, low_open=True)
        _number(marker.get("yaw_deg"), f"{path}.yaw_deg", -360.0, 360.0, errs)
        centre = marker.get("center_m")
        if (not isinstance(centre, list) or len(centre) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                           and abs(v) <= MAX_EXTENT_M for v in centre)):
            errs.append(f"{path}.center_m: {centre!r} is not allowed; allowed: [x, y, z] in meters, "
                        f"each within +-{MAX_EXTENT_M:g}")
        normal = marker.get("normal", [0.0, 0.0, 1.0])
        if (not isinstance(normal, list) or len(normal) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in normal)
                or math.hypot(*normal) < 1e-6):
            errs.append(f"{path}.normal: {normal!r} is not allowed; allowed: [x, y, z], the direction the tag faces "
                        "(not zero)")


def _check_defects(defects, errs: list[str]) -> None:
    """Recorded defects (model/defects.py writes them): the truth an inspection is scored against."""
    if not isinstance(defects, list):
        errs.append("defects: must be a list of recorded defects")
        return
    for i, record in enumerate(defects):
        if not isinstance(record, dict):
            errs.append(f"defects[{i}]: must be a JSON object")
            continue
        _choice(record.get("type"), f"defects[{i}].type", DEFECT_KINDS, errs)
        if not isinstance(record.get("bar"), int) or isinstance(record.get("bar"), bool):
            errs.append(f"defects[{i}].bar: {record.get('bar')!r} is not allowed; allowed: a bar id")


def _check_bar(bar, path: str, errs: list[str]) -> None:
    if not isinstance(bar, dict):
        errs.append(f"{path}: must be a JSON object")
        return
    _unknown_fields(bar, path, BAR_FIELDS, errs)
    _integer(bar.get("id"), f"{path}.id", 1, 2**31 - 1, errs)
    _choice(bar.get("role"), f"{path}.role", ROLES, errs)
    designation = bar.get("designation")
    if not isinstance(designation, str) or rebar_tables.bar_size(designation) is None:
        errs.append(f"{path}.designation: {designation!r} is not a known bar size; allowed: "
                    f"{', '.join(rebar_tables.DESIGNATIONS)}")
        if "diameter_mm" not in bar:
            return  # the diameter would have come from the designation: one mistake, one message
    if not _number(bar.get("diameter_mm"), f"{path}.diameter_mm", 0.0, MAX_DIAMETER_MM, errs, low_open=True):
        return
    radius_m = bar["diameter_mm"] / 2000.0
    points = _centreline(bar.get("centerline_m"), f"{path}.centerline_m", errs)
    ribs_ok = _check_ribs(bar.get("ribs"), f"{path}.ribs", bar["diameter_mm"], errs)
    if points is None:
        return
    radii = _bend_radii(bar.get("bend_radius_m"), f"{path}.bend_radius_m", len(points), errs)
    if radii is None or not ribs_ok:
        return
    role = bar.get("role") if bar.get("role") in ROLES else "main"
    minimum = rebar_tables.min_inside_bend_radius_m(2 * radius_m, role)
    fl = bar_geometry.fillets(points, radii + radius_m)
    for k, f in enumerate(fl):
        if f.turn < 1e-9:
            continue
        if radii[k] < minimum - 1e-9:
            errs.append(f"{path}.bend_radius_m: {radii[k] * 1000:.1f} mm at vertex {k + 1} is below the "
                        f"minimum inside bend radius {minimum * 1000:.1f} mm for a {bar['diameter_mm']} mm {role} bar")
            return
        if math.degrees(f.turn) > bar_geometry.MAX_TURN_DEG:
            errs.append(f"{path}.centerline_m: turn of {math.degrees(f.turn):.1f} degrees at vertex {k + 1}; "
                        f"allowed: at most {bar_geometry.MAX_TURN_DEG:.0f} per vertex (split a hairpin in two)")
            return
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    used = np.zeros(len(seg))
    for k, f in enumerate(fl):
        used[k] += f.tangent_length
        used[k + 1] += f.tangent_length
    over = np.nonzero(used > seg + 1e-9)[0]
    if len(over):
        k = int(over[0])
        errs.append(f"{path}.bend_radius_m: the bends at the ends of segment {k} need "
                    f"{used[k] * 1000:.1f} mm but the segment is {seg[k] * 1000:.1f} mm long; "
                    "use a smaller bend radius or a longer segment")


def _centreline(value, path: str, errs: list[str]) -> np.ndarray | None:
    if not isinstance(value, list) or len(value) < 2:
        errs.append(f"{path}: needs at least 2 points [x, y, z] in meters")
        return None
    for i, p in enumerate(value):
        if (not isinstance(p, list) or len(p) != 3
                or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in p)):
            errs.append(f"{path}[{i}]: must be a point [x, y, z] of three numbers in meters")
            return None
        if not all(math.isfinite(c) and abs(c) <= MAX_EXTENT_M for c in p):
            errs.append(f"{path}[{i}]: {p} is outside the allowed range; coordinates must be finite and "
                        f"within +-{MAX_EXTENT_M:.0f} m")
            return None
    points = np.asarray(value, dtype=float)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    short = np.nonzero(seg < 1e-6)[0]
    if len(short):
        errs.append(f"{path}[{int(short[0]) + 1}]: repeats the previous point; segments must be longer than 0")
        return None
    if seg.sum() > MAX_EXTENT_M:
        errs.append(f"{path}: bar length {seg.sum():.1f} m is over the allowed {MAX_EXTENT_M:.0f} m")
        return None
    return points


def _bend_radii(value, path: str, n_points: int, errs: list[str]) -> np.ndarray | None:
    n_inner = n_points - 2
    values = value if isinstance(value, list) else [value] * max(n_inner, 1)
    if isinstance(value, list) and len(value) != n_inner:
        errs.append(f"{path}: a list needs one radius per interior vertex ({n_inner}), got {len(value)}")
        return None
    for i, v in enumerate(values):
        field = f"{path}[{i}]" if isinstance(value, list) else path
        if not _number(v, field, 0.0, MAX_BEND_RADIUS_M, errs, low_open=True):
            return None
    return np.asarray(values[:n_inner], dtype=float)


def _check_ribs(ribs, path: str, diameter_mm: float, errs: list[str]) -> bool:
    if not isinstance(ribs, dict):
        errs.append(f"{path}: must be a JSON object")
        return False
    _unknown_fields(ribs, path, RIB_FIELDS, errs)
    ok = _choice(ribs.get("type"), f"{path}.type", RIB_TYPES, errs)
    ok &= _number(ribs.get("height_mm"), f"{path}.height_mm", 0.0, 0.25 * diameter_mm, errs)
    ok &= _number(ribs.get("spacing_mm"), f"{path}.spacing_mm", 0.1 * diameter_mm, 5.0 * diameter_mm, errs)
    ok &= _number(ribs.get("angle_deg"), f"{path}.angle_deg", 30.0, 90.0, errs)
    return bool(ok)


def _number(value, path: str, lo: float, hi: float, errs: list[str], low_open: bool = False) -> bool:
    bracket = "(" if low_open else "["
    allowed = f"a number in {bracket}{lo:g}, {hi:g}]"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        errs.append(f"{path}: {value!r} is not a number; allowed: {allowed}")
        return False
    if not math.isfinite(value) or value > hi or value < lo or (low_open and value == lo):
        errs.append(f"{path}: {value!r} is out of range; allowed: {allowed}")
        return False
    return True


def _integer(value, path: str, lo: int, hi: int, errs: list[str]) -> bool:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        errs.append(f"{path}: {value!r} is not allowed; allowed: an integer in [{lo}, {hi}]")
        return False
    return True


def _choice(value, path: str, allowed: tuple[str, ...], errs: list[str]) -> bool:
    if value not in allowed:
        errs.append(f"{path}: {value!r} is not allowed; allowed: {', '.join(allowed)}")
        return False
    return True


# ---------------------------------------------------------------- analytic bars

@dataclass(frozen=True)
class BarModel:
    id: int
    role: str
    designation: str
    radius: float  # m, nominal
    points: np.ndarray  # the spec's centreline vertices
    bend_radii: np.ndarray  # inside radii, one per interior vertex
    pieces: tuple  # Line | Arc, travel order
    rib_type: str
    rib_height: float  # m
    rib_spacing: float  # m
    rib_angle_deg: float

    @property
    def centreline_bend_radii(self) -> np.ndarray:
        return self.bend_radii + self.radius


def bar_models(spec: dict) -> list[BarModel]:
    models = []
    for bar in spec["bars"]:
        points = np.asarray(bar["centerline_m"], dtype=float)
        n_inner = len(points) - 2
        radii = bar["bend_radius_m"]
        radii = np.asarray(radii if isinstance(radii, list) else [radii] * n_inner, dtype=float)[:n_inner]
        radius = bar["diameter_mm"] / 2000.0
        ribs = bar["ribs"]
        models.append(BarModel(
            id=bar["id"], role=bar["role"], designation=bar["designation"], radius=radius,
            points=points, bend_radii=radii,
            pieces=tuple(bar_geometry.build_path(points, radii + radius)),
            rib_type=ribs["type"], rib_height=ribs["height_mm"] / 1000.0,
            rib_spacing=ribs["spacing_mm"] / 1000.0, rib_angle_deg=ribs["angle_deg"],
        ))
    return models
