"""Layout rules: a spec from a few parameters and a seed.

Every parameter left out is drawn from the seed within the papers' ranges
(slab: 8-14 bars per direction at 50-250 mm, the synthetic-data paper;
column: D25/D29 mains with D13 ties at 150 mm and lap splices, the
inspection paper).  The resolved parameters are recorded in
``spec["layout"]`` so the spec replays without the rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import appearance, rebar_tables, spec as spec_mod
from .bar_geometry import unit
from ..common.errors import UserError
from ..common.rng import stream
from .spec import LOD_LEVELS, MAX_BEND_RADIUS_M, RIB_TYPES, SCHEMA, VERSION, default_bend_radius_m

LAYOUTS = ("slab", "column", "wall", "beam")
GAP_M = 2e-4  # clearance left where a real cage would have bars touching under a tie


@dataclass(frozen=True)
class Param:
    kind: type  # int, float, bool or str
    low: float | None = None
    high: float | None = None
    choices: tuple = ()
    help: str = ""


def _designations(*names: str) -> tuple:
    return tuple(n for n in names if n in rebar_tables.BAR_SIZES)


SMALL = _designations("D10", "D13", "D16", "D19")
LARGE = _designations("D19", "D22", "D25", "D29", "D32")

PARAMS: dict[str, dict[str, Param]] = {
    "slab": {
        "bars_x": Param(int, 2, 60, help="bars running along x (bottom layer)"),
        "bars_y": Param(int, 2, 60, help="bars running along y (top layer)"),
        "spacing_x_m": Param(float, 0.03, 1.0, help="spacing of the bars running along x"),
        "spacing_y_m": Param(float, 0.03, 1.0, help="spacing of the bars running along y"),
        "designation_x": Param(str, choices=rebar_tables.DESIGNATIONS),
        "designation_y": Param(str, choices=rebar_tables.DESIGNATIONS),
        "overhang_m": Param(float, 0.0, 1.0, help="bar length past the outermost crossing bar"),
        "chairs": Param(bool, help="bent-bar chairs holding the mesh above the ground"),
        "cover_m": Param(float, 0.0, 0.2, help="height of the bottom layer's underside above the ground"),
        "jitter_m": Param(float, 0.0, 0.1, help="largest random lateral shift of a bar"),
        "bow_m": Param(float, 0.0, 0.1, help="largest in-plane bow (sagitta) of a bar: its bending degree"),
        "rotation_deg": Param(float, 0.0, 10.0, help="largest random in-plane rotation of a bar"),
        "rib_type": Param(str, choices=RIB_TYPES),
    },
    "column": {
        "shape": Param(str, choices=("rectangular", "circular")),
        "width_m": Param(float, 0.15, 3.0, help="section size along x (diameter when circular)"),
        "depth_m": Param(float, 0.15, 3.0, help="section size along y (rectangular)"),
        "height_m": Param(float, 0.3, 20.0),
        "cover_m": Param(float, 0.01, 0.1, help="concrete cover to the ties"),
        "main_designation": Param(str, choices=rebar_tables.DESIGNATIONS),
        "bars_per_side": Param(int, 2, 12, help="main bars per side, corners included (rectangular)"),
        "main_count": Param(int, 4, 40, help="main bars (circular)"),
        "tie_designation": Param(str, choices=rebar_tables.DESIGNATIONS),
        "tie_spacing_m": Param(float, 0.05, 1.0),
        "hook_angle_deg": Param(int, 90, 180, choices=rebar_tables.HOOK_ANGLES_DEG,
                                help="bend of the rectangular ties' hooks: 90, 135 (seismic) or 180 degrees"),
        "lap_splices": Param(bool, help="starter bars lapped beside the main bars at the base"),
        "lap_length_m": Param(float, 0.1, 5.0),
        "rib_type": Param(str, choices=RIB_TYPES),
    },
    "wall": {
        "length_m": Param(float, 0.3, 20.0),
        "height_m": Param(float, 0.3, 20.0),
        "thickness_m": Param(float, 0.1, 1.0),
        "cover_m": Param(float, 0.01, 0.1),
        "vertical_designation": Param(str, choices=rebar_tables.DESIGNATIONS),
        "horizontal_designation": Param(str, choices=rebar_tables.DESIGNATIONS),
        "vertical_spacing_m": Param(float, 0.05, 1.0, help="spacing of the vertical bars"),
        "horizontal_spacing_m": Param(float, 0.05, 1.0, help="spacing of the horizontal bars"),
        "jitter_m": Param(float, 0.0, 0.1),
        "bow_m": Param(float, 0.0, 0.1),
        "rotation_deg": Param(float, 0.0, 10.0),
        "rib_type": Param(str, choices=RIB_TYPES),
    },
    "beam": {
        "length_m": Param(float, 0.5, 20.0),
        "width_m": Param(float, 0.15, 2.0),
        "depth_m": Param(float, 0.2, 3.0),
        "cover_m": Param(float, 0.01, 0.1),
        "main_designation": Param(str, choices=rebar_tables.DESIGNATIONS),
        "bars_across": Param(int, 2, 12, help="longitudinal bars across the width, top and bottom"),
        "bars_up": Param(int, 2, 12, help="longitudinal bars up each side, corners included"),
        "stirrup_designation": Param(str, choices=rebar_tables.DESIGNATIONS),
        "stirrup_spacing_m": Param(float, 0.05, 1.0),
        "hook_angle_deg": Param(int, 90, 180, choices=rebar_tables.HOOK_ANGLES_DEG,
                                help="bend of the stirrups' hooks: 90, 135 (seismic) or 180 degrees"),
        "rib_type": Param(str, choices=RIB_TYPES),
    },
}


def _draw_slab(rng) -> dict:
    return {
        "bars_x": int(rng.integers(8, 15)), "bars_y": int(rng.integers(8, 15)),
        "spacing_x_m": round(float(rng.uniform(0.05, 0.25)), 3),
        "spacing_y_m": round(float(rng.uniform(0.05, 0.25)), 3),
        "designation_x": str(rng.choice(SMALL)), "designation_y": str(rng.choice(SMALL)),
        "overhang_m": 0.05, "chairs": True, "cover_m": 0.05,
        "jitter_m": None, "bow_m": None, "rotation_deg": None,
        "rib_type": str(rng.choice(("transverse", "transverse", "bamboo", "helical"))),
    }


def _draw_column(rng) -> dict:
    size = round(float(rng.uniform(0.35, 0.5)), 2)
    return {
        "shape": "rectangular", "width_m": size, "depth_m": size, "height_m": 1.5, "cover_m": 0.04,
        "main_designation": str(rng.choice(_designations("D25", "D29"))), "bars_per_side": 3,
        "main_count": 8, "tie_designation": "D13", "tie_spacing_m": 0.15, "hook_angle_deg": 135,
        "lap_splices": True, "lap_length_m": None, "rib_type": "transverse",
    }


def _draw_wall(rng) -> dict:
    return {
        "length_m": 1.2, "height_m": 1.2, "thickness_m": round(float(rng.uniform(0.15, 0.3)), 2),
        "cover_m": 0.03, "vertical_designation": str(rng.choice(SMALL)),
        "horizontal_designation": str(rng.choice(SMALL)),
        "vertical_spacing_m": round(float(rng.uniform(0.1, 0.25)), 3),
        "horizontal_spacing_m": round(float(rng.uniform(0.1, 0.25)), 3),
        "jitter_m": None, "bow_m": None, "rotation_deg": None, "rib_type": "transverse",
    }


def _draw_beam(rng) -> dict:
    return {
        "length_m": 2.0, "width_m": 0.3, "depth_m": 0.5, "cover_m": 0.04,
        "main_designation": str(rng.choice(_designations("D19", "D22", "D25"))),
        "bars_across": 3, "bars_up": 2, "stirrup_designation": "D10",
        "stirrup_spacing_m": round(float(rng.uniform(0.1, 0.2)), 3), "hook_angle_deg": 135,
        "rib_type": "transverse",
    }


_DRAW: dict[str, Callable] = {"slab": _draw_slab, "column": _draw_column, "wall": _draw_wall, "beam": _draw_beam}


def resolve_params(layout: str, seed: int, overrides: dict | None = None) -> dict:
    """Seeded defaults with the user's overrides, each checked against its range."""
    if layout not in LAYOUTS:
        raise UserError(f"{layout!r} is not a layout; allowed: {', '.join(LAYOUTS)}", field="layout")
    params = _DRAW[layout](stream(seed, "layout"))
    for name, value in (overrides or {}).items():
        if name not in PARAMS[layout]:
            raise UserError(f"unknown parameter for {layout}; allowed: {', '.join(PARAMS[layout])}",
                            field=f"layout.params.{name}")
        params[name] = _checked(PARAMS[layout][name], value, f"layout.params.{name}")
    return params


def _checked(p: Param, value, field: str):
    if p.kind is bool:
        if not isinstance(value, bool):
            raise UserError(f"{value!r} is not allowed; allowed: true or false", field=field)
        return value
    if p.kind is str or p.choices:
        if isinstance(value, bool) or value not in p.choices:
            raise UserError(f"{value!r} is not allowed; allowed: {', '.join(map(str, p.choices))}", field=field)
        return p.kind(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (p.kind is int and not float(value).is_integer()):
        raise UserError(f"{value!r} is not {'an integer' if p.kind is int else 'a number'}; "
                        f"allowed: {p.low:g} to {p.high:g}", field=field)
    if not math.isfinite(value) or not p.low <= value <= p.high:
        raise UserError(f"{value!r} is out of range; allowed: {p.low:g} to {p.high:g}", field=field)
    return p.kind(value)


def make_spec(layout: str, seed: int, overrides: dict | None = None, *, level_of_detail: str = "auto",
              target_gsd_mm: float | None = None, hdri_files: list[str] | None = None,
              ground_type: str | None = None, lighting_type: str | None = None,
              steel_finish: str = appearance.DEFAULT_FINISH) -> dict:
    """The complete spec of one scene, defaults filled and validated.

    ``ground_type`` and ``lighting_type`` force a choice the seed would otherwise make; ``steel_finish``
    names the ranges the bars' looks are drawn from (appearance.STEEL_FINISHES).
    """
    if level_of_detail not in LOD_LEVELS:
        raise UserError(f"{level_of_detail!r} is not allowed; allowed: {', '.join(LOD_LEVELS)}",
                        field="geometry.level_of_detail")
    if ground_type is not None and ground_type not in spec_mod.GROUND_TYPES:
        raise UserError(f"{ground_type!r} is not allowed; allowed: {', '.join(spec_mod.GROUND_TYPES)}",
                        field="ground.type")
    if lighting_type is not None and lighting_type not in spec_mod.LIGHTING_TYPES:
        raise UserError(f"{lighting_type!r} is not allowed; allowed: {', '.join(spec_mod.LIGHTING_TYPES)}",
                        field="lighting.type")
    params = resolve_params(layout, seed, overrides)
    bars = _BUILD[layout](params, stream(seed, "layout", 1))
    for i, bar in enumerate(bars, start=1):
        bar["id"] = i
    geometry = {"level_of_detail": level_of_detail,
                "target_gsd_mm": spec_mod.DEFAULT_GSD_MM if target_gsd_mm is None else target_gsd_mm}
    document = {
        "schema": SCHEMA, "version": VERSION, "seed": seed, "units": "m",
        "layout": {"rule": layout, "params": params},
        "geometry": geometry,
        "appearance": appearance.random_steel_defaults(seed, steel_finish),
        "lighting": appearance.random_lighting(seed, hdri_files, lighting_type),
        "ground": appearance.random_ground(seed, ground_type),
        "capture": {},
        "bars": [{k: bar[k] for k in ("id", "role", "designation", "centerline_m", "bend_radius_m")}
                 | {"ribs": {"type": bar["rib_type"]}} for bar in bars],
    }
    return spec_mod.check(document)


# ---------------------------------------------------------------- shared pieces

def _diameter_m(designation: str) -> float:
    return rebar_tables.BAR_SIZES[designation].diameter_m


def _bar(role: str, designation: str, points, bend_radius_m: float | list | None, rib_type: str) -> dict:
    d = _diameter_m(designation)
    radius = default_bend_radius_m(d * 1000, role) if bend_radius_m is None else bend_radius_m
    return {"role": role, "designation": designation, "rib_type": rib_type,
            "centerline_m": [[float(c) for c in p] for p in np.asarray(points)],
            "bend_radius_m": radius}


def _bowed_line(length: float, sagitta: float, radius_m: float, segments: int = 6):
    """Local points of a bar of this chord length bowed sideways (+v) by the sagitta.

    Vertices lie on a circle through the ends; filleting them at 0.9 of that
    circle's radius keeps the bar smooth.  Returns (points (n, 2), inside bend radius or None).
    """
    s = abs(sagitta)
    big_r = (length ** 2 / 4 + s ** 2) / (2 * s) if s > 0 else np.inf
    if s < 2e-4 or big_r > MAX_BEND_RADIUS_M / 2:  # too slight to matter: keep the bar straight
        return np.array([[-length / 2, 0.0], [length / 2, 0.0]]), None
    u = np.linspace(-length / 2, length / 2, segments + 1)
    v = np.sqrt(big_r ** 2 - u ** 2) - (big_r - s)
    return np.stack([u, np.sign(sagitta) * v], axis=1), 0.9 * big_r - radius_m


def _grid_layer(rng, *, count: int, spacing: float, length: float, designation: str, role: str,
                along: np.ndarray, across: np.ndarray, origin: np.ndarray, jitter: float, bow: float,
                rotation_deg: float, rib_type: str) -> list[dict]:
    """Parallel bars along ``along``, spaced along ``across``, jittered, bowed and rotated in that plane."""
    d = _diameter_m(designation)
    bars = []
    for i in range(count):
        offset = (i - (count - 1) / 2) * spacing + rng.uniform(-jitter, jitter)
        local, inside_r = _bowed_line(length, rng.uniform(-bow, bow), d / 2)
        angle = math.radians(rng.uniform(-rotation_deg, rotation_deg))
        c, s = math.cos(angle), math.sin(angle)
        a_dir, c_dir = c * along + s * across, -s * along + c * across
        pts = origin + offset * across + local[:, :1] * a_dir + local[:, 1:] * c_dir
        bars.append(_bar(role, designation, pts, inside_r, rib_type))
    return bars


def _deviation_budget(params: dict, spacings: dict[str, float], lengths: list[float]) -> dict:
    """Default jitter, bow and rotation: together under 35 % of the clearance between neighbours.

    ``spacings`` maps each spacing parameter to the diameter of the bars it spaces.
    """
    for name, diameter in spacings.items():
        if params[name] <= diameter:
            raise UserError(f"{params[name]!r} m leaves no room between bars {diameter * 1000:.1f} mm thick; "
                            f"allowed: more than {diameter:.4f} m", field=f"layout.params.{name}")
    clearance = min(params[name] - d for name, d in spacings.items())
    length = max(lengths)
    resolved = dict(params)
    if resolved["jitter_m"] is None:
        resolved["jitter_m"] = round(min(0.01, 0.15 * clearance), 4)
    if resolved["bow_m"] is None:
        resolved["bow_m"] = round(min(0.01, 0.10 * clearance), 4)
    if resolved["rotation_deg"] is None:
        resolved["rotation_deg"] = round(math.degrees(math.asin(min(1.0, 0.2 * clearance / length))), 3)
    return resolved


# ---------------------------------------------------------------- slab

def _slab(params: dict, rng) -> list[dict]:
    dx, dy = _diameter_m(params["designation_x"]), _diameter_m(params["designation_y"])
    nx, ny, sx, sy = params["bars_x"], params["bars_y"], params["spacing_x_m"], params["spacing_y_m"]
    length_x = (ny - 1) * sy + 2 * params["overhang_m"]
    length_y = (nx - 1) * sx + 2 * params["overhang_m"]
    params.update(_deviation_budget(params, {"spacing_x_m": dx, "spacing_y_m": dy}, [length_x, length_y]))
    chair_d = _diameter_m("D10")
    if params["chairs"]:
        minimum = 2 * chair_d + default_bend_radius_m(chair_d * 1000, "chair") + chair_d / 2 + 0.005
        if params["cover_m"] < minimum:
            raise UserError(f"{params['cover_m']!r} is too low for chairs; allowed: at least {minimum:.3f} m "
                            "or chairs off", field="layout.params.cover_m")
    z_bottom = params["cover_m"] + dx / 2
    z_top = z_bottom + dx / 2 + dy / 2
    ex, ey, ez = np.eye(3)
    common = dict(jitter=params["jitter_m"], bow=params["bow_m"], rotation_deg=params["rotation_deg"],
                  rib_type=params["rib_type"])
    bars = _grid_layer(rng, count=nx, spacing=sx, length=length_x, designation=params["designation_x"],
                       role="main", along=ex, across=ey, origin=np.array([0, 0, z_bottom]), **common)
    bars += _grid_layer(rng, count=ny, spacing=sy, length=length_y, designation=params["designation_y"],
                        role="distribution", along=ey, across=ex, origin=np.array([0, 0, z_top]), **common)
    if params["chairs"]:
        bars += _chairs(nx, sx, length_x, z_bottom - dx / 2 - chair_d / 2, chair_d, params["rib_type"])
    return bars


def _chairs(nx: int, sx: float, length_x: float, z_top: float, chair_d: float, rib_type: str) -> list[dict]:
    """Bent D10 chairs under the bottom layer, their tops across two bars, legs in the gaps."""
    bars = []
    xs = np.linspace(-length_x / 2, length_x / 2, max(2, round(length_x / 0.6)) + 2)[1:-1]
    first_bars = range(0, max(1, nx - 1), 4)
    for x in xs:
        for i in first_bars:
            y0 = (i - (nx - 1) / 2) * sx - sx / 2
            y1 = y0 + sx * min(3, nx)
            pts = [[x, y0, 0.0], [x, y0, z_top], [x, y1, z_top], [x, y1, 0.0]]
            bars.append(_bar("chair", "D10", pts, None, rib_type))
    return bars


# ---------------------------------------------------------------- cages (column, beam)

def _rect_tie(a: float, b: float, z: float, designation: str, role: str, rib_type: str,
              hook_angle_deg: int = 135) -> tuple[dict, np.ndarray]:
    """A closed rectangular tie of half sizes a, b with hooks of ``hook_angle_deg`` at the first corner.

    All four corners bend around circles of centreline radius R; the hooks
    wrap the first corner's circle: a 135-degree hook runs diagonally into the
    core, a 90-degree one along the other leg's side, a 180-degree one back
    beside its own side (two 90-degree bends: one vertex cannot turn 180).  The
    tie rises one bar diameter per loop so its overlapping ends lie on each other.
    Returns the tie and the centres of its corner circles.
    """
    tie_d = _diameter_m(designation)
    inside = default_bend_radius_m(tie_d * 1000, role)
    big_r = inside + tie_d / 2
    corners = np.array([[-a, -b], [a, -b], [a, b], [-a, b]])
    centres = corners + big_r * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]])
    o, p = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    u = unit(o + p)
    # The directions the bar runs in through each hook: the start hook ends on the first side (+x), the
    # end hook leaves the last side (-y).
    start_dirs, end_dirs = {90: ([-p, o], [-p, o]), 135: ([-u, o], [-p, u]),
                            180: ([-o, -p, o], [-p, o, p])}[hook_angle_deg]
    turn = math.radians(hook_angle_deg / (len(start_dirs) - 1) / 2)  # half of each vertex's turn
    reach, tangent = big_r / math.cos(turn), big_r * math.tan(turn)
    hook = tangent + rebar_tables.hook_extension_m(tie_d, hook_angle_deg)

    def vertices(dirs):  # where the straight runs meet around the first corner's circle
        return [centres[0] - reach * unit(after - before) for before, after in zip(dirs, dirs[1:])]

    start, end = vertices(start_dirs), vertices(end_dirs)
    plan = np.array([start[0] - start_dirs[0] * hook, *start, corners[1], corners[2], corners[3], *end,
                     end[-1] + end_dirs[-1] * hook])
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(plan, axis=0), axis=1))])
    loop = 4 * (a + b)
    rise = tie_d + 0.002
    zs = z + rise * (along - along[len(start)]) / loop
    pts = np.column_stack([plan, zs])
    return _bar(role, designation, pts, inside, rib_type), centres


def _cage(params: dict, rng, *, main_d_name: str, tie_d_name: str, tie_role: str, length: float,
          half_x: float, half_y: float, n_x: int, n_y: int, tie_spacing: float,
          splice_length: float | None) -> list[dict]:
    """Main bars along local z inside rectangular ties; local frame, z = member axis."""
    main_d, tie_d = _diameter_m(main_d_name), _diameter_m(tie_d_name)
    a, b = half_x - params["cover_m"] - tie_d / 2, half_y - params["cover_m"] - tie_d / 2
    inside = default_bend_radius_m(tie_d * 1000, tie_role)
    if 2 * a < 2 * (inside + tie_d / 2) * 2.5 or 2 * b < 2 * (inside + tie_d / 2) * 2.5:
        raise UserError("the section is too small for ties with standard bends; allowed: a wider section "
                        "or thinner ties", field="layout.params.width_m")
    n_ties = int(math.floor((length - 0.1) / tie_spacing)) + 1
    bars, centres = [], None
    for k in range(n_ties):
        tie, centres = _rect_tie(a, b, 0.05 + k * tie_spacing, tie_d_name, tie_role, params["rib_type"],
                                 params["hook_angle_deg"])
        bars.append(tie)
    diag = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) / math.sqrt(2)
    corner_mains = centres + (inside - main_d / 2 - GAP_M) * diag
    offset = tie_d / 2 + main_d / 2 + GAP_M
    positions, side_of = [], []
    for k in range(4):
        positions.append(corner_mains[k])
        side_of.append(k)
        nxt = corner_mains[(k + 1) % 4]
        n_side = (n_x if k % 2 == 0 else n_y) - 2
        for j in range(1, n_side + 1):
            q = corner_mains[k] + (nxt - corner_mains[k]) * j / (n_side + 1)
            if k % 2 == 0:
                q[1] = (-b + offset) if k == 0 else (b - offset)
            else:
                q[0] = (a - offset) if k == 1 else (-a + offset)
            positions.append(q)
            side_of.append(k)
    for q in positions:
        bars.append(_bar("main", main_d_name, [[q[0], q[1], 0.0], [q[0], q[1], length]], None, params["rib_type"]))
    if splice_length:
        # Lapped beside each bar along its side; the bar at the hook corner has the
        # hooks beside it on both sides, so it is joined by a coupler instead.
        sides = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=float)
        for index, (q, k) in enumerate(zip(positions, side_of)):
            if index == 0:
                continue
            s = q + sides[k] * (main_d + GAP_M)
            bars.append(_bar("splice", main_d_name, [[s[0], s[1], 0.0], [s[0], s[1], splice_length]], None,
                             params["rib_type"]))
    return bars


def _circular_cage(params: dict, rng) -> list[dict]:
    main_d, tie_d = _diameter_m(params["main_designation"]), _diameter_m(params["tie_designation"])
    hoop_r = params["width_m"] / 2 - params["cover_m"] - tie_d / 2
    n_vertices = 8
    # A polygon around the circle filleted at the circle's radius is the circle itself.
    corner_r = hoop_r / math.cos(math.pi / n_vertices)
    inside = 0.995 * hoop_r - tie_d / 2
    bars = []
    n_ties = int(math.floor((params["height_m"] - 0.1) / params["tie_spacing_m"])) + 1
    ext = rebar_tables.seismic_hook_extension_m(tie_d)
    angles = np.arange(n_vertices + 2) * 2 * math.pi / n_vertices  # one loop and a quarter of overlap
    for k in range(n_ties):
        ring = corner_r * np.column_stack([np.cos(angles), np.sin(angles)])
        start = (ring[0] + ring[1]) / 2
        end = (ring[-2] + ring[-1]) / 2
        first_dir, last_dir = unit(ring[1] - ring[0]), unit(ring[-1] - ring[-2])
        plan = np.vstack([start - first_dir * ext, ring[1:-1], end + last_dir * ext])
        along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(plan, axis=0), axis=1))])
        loop = 2 * n_vertices * corner_r * math.sin(math.pi / n_vertices)
        zs = 0.05 + k * params["tie_spacing_m"] + (tie_d + 0.002) * along / loop
        tie = _bar("tie", params["tie_designation"], np.column_stack([plan, zs]), inside, params["rib_type"])
        bars.append(tie)
    main_r = hoop_r - tie_d / 2 - main_d / 2 - GAP_M
    for j in range(params["main_count"]):
        t = 2 * math.pi * (j + 0.5) / params["main_count"]
        x, y = main_r * math.cos(t), main_r * math.sin(t)
        bars.append(_bar("main", params["main_designation"], [[x, y, 0.0], [x, y, params["height_m"]]], None,
                         params["rib_type"]))
    if params["lap_splices"]:
        for j in range(params["main_count"]):
            t = 2 * math.pi * (j + 0.5) / params["main_count"] + (main_d + GAP_M) / main_r
            x, y = main_r * math.cos(t), main_r * math.sin(t)
            bars.append(_bar("splice", params["main_designation"], [[x, y, 0.0], [x, y, params["lap_length_m"]]],
                             None, params["rib_type"]))
    return bars


def _column(params: dict, rng) -> list[dict]:
    main_d = _diameter_m(params["main_designation"])
    if params["lap_length_m"] is None:
        params["lap_length_m"] = round(min(40 * main_d, 0.6 * params["height_m"]), 3)
    if params["shape"] == "circular":
        return _circular_cage(params, rng)
    return _cage(params, rng, main_d_name=params["main_designation"], tie_d_name=params["tie_designation"],
                 tie_role="tie", length=params["height_m"], half_x=params["width_m"] / 2,
                 half_y=params["depth_m"] / 2, n_x=params["bars_per_side"], n_y=params["bars_per_side"],
                 tie_spacing=params["tie_spacing_m"],
                 splice_length=params["lap_length_m"] if params["lap_splices"] else None)


def _beam(params: dict, rng) -> list[dict]:
    local = _cage(params, rng, main_d_name=params["main_designation"],
                  tie_d_name=params["stirrup_designation"], tie_role="stirrup", length=params["length_m"],
                  half_x=params["width_m"] / 2, half_y=params["depth_m"] / 2, n_x=params["bars_across"],
                  n_y=params["bars_up"], tie_spacing=params["stirrup_spacing_m"], splice_length=None)
    # local (x across, y up, z along) -> world (y, z, x), resting on the ground
    for bar in local:
        bar["centerline_m"] = [[z - params["length_m"] / 2, x, y + params["depth_m"] / 2]
                               for x, y, z in bar["centerline_m"]]
    return local


# ---------------------------------------------------------------- wall

def _wall(params: dict, rng) -> list[dict]:
    dv, dh = _diameter_m(params["vertical_designation"]), _diameter_m(params["horizontal_designation"])
    sv, sh = params["vertical_spacing_m"], params["horizontal_spacing_m"]
    length, height = params["length_m"], params["height_m"]
    nv = int(math.floor((length - 0.1) / sv)) + 1
    nh = int(math.floor((height - 0.1) / sh)) + 1
    params.update(_deviation_budget(params, {"vertical_spacing_m": dv, "horizontal_spacing_m": dh}, [length, height]))
    ex, ey, ez = np.eye(3)
    bars = []
    for side in (-1.0, 1.0):
        y_h = side * (params["thickness_m"] / 2 - params["cover_m"] - dh / 2)
        y_v = y_h - side * (dh / 2 + dv / 2)
        common = dict(jitter=params["jitter_m"], bow=params["bow_m"], rotation_deg=params["rotation_deg"],
                      rib_type=params["rib_type"])
        bars += _grid_layer(rng, count=nv, spacing=sv, length=height, designation=params["vertical_designation"],
                            role="main", along=ez, across=ex, origin=np.array([0.0, y_v, height / 2]), **common)
        bars += _grid_layer(rng, count=nh, spacing=sh, length=length + 0.1,
                            designation=params["horizontal_designation"], role="distribution", along=ex,
                            across=ez, origin=np.array([0.0, y_h, 0.05 + (nh - 1) * sh / 2]), **common)
    return bars


_BUILD: dict[str, Callable] = {"slab": _slab, "column": _column, "wall": _wall, "beam": _beam}
