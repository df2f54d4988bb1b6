"""As-built from as-designed: inject dimensional defects and record them so the truth is known.

A defect request names a kind and, optionally, the bar and the amount; whatever
is left out is drawn from the spec's ``defects`` random stream.  ``apply``
returns the as-built spec with every defect fully resolved in
``spec["defects"]``; ``design_of`` undoes them, so an as-built spec always
carries its design.

Kinds (the inspection paper's defects):
- ``shift``: a bar moved sideways, towards its nearest parallel neighbour (a spacing error);
- ``diameter``: a bar of the wrong size (default: one standard size smaller, or larger for the
  smallest size, moved off the bars it rests on so it still only touches them);
- ``missing``: a bar left out;
- ``tie``: a tie or stirrup displaced along the member (default: the top tie, 60 mm down,
  the paper's checkpoint 1).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from . import rebar_tables
from .bar_geometry import polyline
from .collisions import interpenetrations
from .spec import DEFECT_KINDS as KINDS, bar_models, check, default_ribs
from ..common.errors import UserError
from ..common.rng import stream

REQUEST_FIELDS = {"shift": ("type", "bar", "by_m", "offset_m"), "diameter": ("type", "bar", "designation"),
                  "missing": ("type", "bar"), "tie": ("type", "bar", "by_m")}
SHIFT_SHARE_OF_SPACING = 0.3  # a drawn shift: clearly a spacing error, still clear of the neighbours
MAX_DRAWN_SHIFT_M = 0.04
DEFAULT_TIE_SHIFT_M = -0.06
SHIFTABLE_ROLES = ("main", "distribution")
TIE_ROLES = ("tie", "stirrup")


def parse_requests(text: str) -> list[dict]:
    """``--defects``: ``random``, a JSON list of requests, or a path to a JSON file holding one."""
    text = text.strip()
    if text == "random":
        return [{"type": "random"}]
    path = Path(text)
    if not text.startswith("[") and path.suffix == ".json":
        if not path.is_file():
            raise UserError(f"no such file '{path}'", field="--defects")
        text = path.read_text(encoding="utf-8")
    try:
        requests = json.loads(text)
    except json.JSONDecodeError:
        raise UserError(f"{text[:60]!r} is neither 'random', a JSON list nor a .json file; allowed e.g. "
                        '\'[{"type": "shift", "bar": 3, "by_m": 0.04}]\'', field="--defects") from None
    if not isinstance(requests, list) or not all(isinstance(r, dict) for r in requests):
        raise UserError("must be a JSON list of objects, one per defect", field="--defects")
    return requests


def apply(spec: dict, requests: list[dict]) -> dict:
    """The as-built spec: ``spec`` with the requested defects, each recorded in ``spec["defects"]``.

    Each defect is checked as it is applied, so an error names the defect that caused it."""
    built = copy.deepcopy(spec)
    built["defects"] = list(built.get("defects") or [])
    rng = stream(spec["seed"], "defects", 1)
    used: set[int] = {d["bar"] for d in built["defects"]}
    for index, request in enumerate(_expand_random(built, requests)):
        field = f"defects[{index}]"
        kind = request.get("type")
        if kind not in KINDS:
            raise UserError(f"{kind!r} is not a defect; allowed: {', '.join(KINDS)} or random", field=f"{field}.type")
        for key in request:
            if key not in REQUEST_FIELDS[kind]:
                raise UserError(f"unknown field for a {kind} defect; allowed: {', '.join(REQUEST_FIELDS[kind])}",
                                field=f"{field}.{key}")
        record = _APPLY[kind](built, request, rng, used, field)
        used.add(record["bar"])
        built["defects"].append(record)
    return check(built)


def design_of(spec: dict) -> dict:
    """The as-designed spec of an as-built one: every recorded defect undone."""
    design = copy.deepcopy(spec)
    for record in reversed(design.get("defects") or []):
        bars = design["bars"]
        if record["type"] == "missing":
            bars.append(copy.deepcopy(record["design"]))
            bars.sort(key=lambda b: b["id"])
            continue
        bar = _bar(design, record["bar"], "defects")
        if record["type"] in ("shift", "tie"):
            offset = np.asarray(record["offset_m"])
            bar["centerline_m"] = (np.asarray(bar["centerline_m"]) - offset).tolist()
        else:
            bar.update(copy.deepcopy(record["design"]))
    design["defects"] = []
    return design


# ---------------------------------------------------------------- kinds

def _expand_random(spec: dict, requests: list[dict]) -> list[dict]:
    """``random`` stands for one defect of each kind the layout has."""
    out = []
    for request in requests:
        if request.get("type") != "random":
            out.append(request)
            continue
        has_ties = any(b["role"] in TIE_ROLES for b in spec["bars"])
        out += [{"type": k} for k in KINDS if k != "tie" or has_ties]
    return out


def _shift(spec, request, rng, used, field) -> dict:
    def attempt(spec, bar):
        if "offset_m" in request:
            offset = _vector(request["offset_m"], f"{field}.offset_m")
        else:
            towards, spacing = _nearest_parallel_neighbour(spec, bar)
            by = request.get("by_m", min(MAX_DRAWN_SHIFT_M, SHIFT_SHARE_OF_SPACING * spacing))
            offset = towards * _amount(by, f"{field}.by_m")
        _move(bar, offset)
        _refuse_overlaps(spec, bar, f"{field}.by_m")
        return {"type": "shift", "bar": bar["id"], "offset_m": offset.tolist()}

    return _on_requested_or_drawn_bar(spec, request, rng, used, field, attempt)


def _diameter(spec, request, rng, used, field) -> dict:
    def attempt(spec, bar):
        designation = request.get("designation") or _other_size(bar["designation"])
        return _resize(spec, bar, designation, f"{field}.designation")

    return _on_requested_or_drawn_bar(spec, request, rng, used, field, attempt)


def _on_requested_or_drawn_bar(spec, request, rng, used, field, attempt) -> dict:
    """``attempt(spec, bar)`` on the requested bar, or on the first drawn bar (in seeded order)
    where it leaves steel clear of steel."""
    if "bar" in request:
        return attempt(spec, _chosen_bar(spec, request, rng, used, SHIFTABLE_ROLES, field))
    candidates = _eligible(spec, used, SHIFTABLE_ROLES)
    for index in rng.permutation(len(candidates)):
        trial = copy.deepcopy(spec)
        try:
            record = attempt(trial, _bar(trial, candidates[index]["id"], field))
        except UserError:
            continue
        spec["bars"] = trial["bars"]
        return record
    raise UserError(f"no {' or '.join(SHIFTABLE_ROLES)} bar takes this defect without overlapping its neighbours",
                    field=f"{field}.bar")


def _resize(spec: dict, bar: dict, designation, field: str) -> dict:
    """Another size; a thicker bar moves away from the bars it rests on, so it still only touches them."""
    size = rebar_tables.bar_size(designation) if isinstance(designation, str) else None
    if size is None or designation == bar["designation"]:
        raise UserError(f"{designation!r} is not another standard size; allowed: "
                        f"{', '.join(rebar_tables.DESIGNATIONS)} other than {bar['designation']}", field=field)
    design = {k: copy.deepcopy(bar[k]) for k in ("designation", "diameter_mm", "ribs", "centerline_m")}
    growth = (size.diameter_mm - bar["diameter_mm"]) / 2000
    if growth > 0:
        _move(bar, _away_from_contacts(spec, bar) * growth)
    bar.update(designation=designation, diameter_mm=size.diameter_mm,
               ribs=default_ribs(designation, size.diameter_mm, bar["ribs"]["type"]))
    _refuse_overlaps(spec, bar, field)
    return {"type": "diameter", "bar": bar["id"], "designation": designation, "design": design}


def _refuse_overlaps(spec: dict, bar: dict, field: str) -> None:
    overlaps = interpenetrations(bar_models(spec), limit=1)
    if overlaps:
        raise UserError(f"this defect makes bar {bar['id']} overlap a neighbour ({overlaps[0]}); allowed: a "
                        "defect that leaves steel clear of steel", field=field)


def _away_from_contacts(spec: dict, bar: dict) -> np.ndarray:
    models = {m.id: m for m in bar_models(spec)}
    mine = polyline(list(models[bar["id"]].pieces), 0.005, 1e-5)
    push = np.zeros(3)
    for other_id, other in models.items():
        if other_id == bar["id"]:
            continue
        theirs = polyline(list(other.pieces), 0.005, 1e-5)
        dist, nearest = cKDTree(theirs).query(mine)
        touching = dist < models[bar["id"]].radius + other.radius + 0.003
        if touching.any():
            push += (mine[touching] - theirs[nearest[touching]]).sum(axis=0)
    direction = _direction(bar)
    push -= (push @ direction) * direction
    norm = np.linalg.norm(push)
    return push / norm if norm > 0 else np.zeros(3)


def _missing(spec, request, rng, used, field) -> dict:
    bar = _chosen_bar(spec, request, rng, used, SHIFTABLE_ROLES, field)
    spec["bars"] = [b for b in spec["bars"] if b["id"] != bar["id"]]
    return {"type": "missing", "bar": bar["id"], "design": bar}


def _tie(spec, request, rng, used, field) -> dict:
    ties = [b for b in spec["bars"] if b["role"] in TIE_ROLES]
    if not ties:
        raise UserError("this spec has no ties or stirrups to displace; allowed: shift, diameter, missing",
                        field=f"{field}.type")
    axis = _member_axis(spec)
    if "bar" in request:
        bar = _bar(spec, request["bar"], f"{field}.bar")
        if bar["role"] not in TIE_ROLES:
            raise UserError(f"bar {bar['id']} is a {bar['role']} bar; allowed: a tie or stirrup", field=f"{field}.bar")
    else:
        bar = max(ties, key=lambda b: float(np.mean(np.asarray(b["centerline_m"]) @ axis)))
    offset = axis * _amount(request.get("by_m", DEFAULT_TIE_SHIFT_M), f"{field}.by_m")
    _move(bar, offset)
    _refuse_overlaps(spec, bar, f"{field}.by_m")
    return {"type": "tie", "bar": bar["id"], "offset_m": offset.tolist()}


_APPLY = {"shift": _shift, "diameter": _diameter, "missing": _missing, "tie": _tie}


# ---------------------------------------------------------------- helpers

def _bar(spec: dict, bar_id, field: str) -> dict:
    for bar in spec["bars"]:
        if bar["id"] == bar_id:
            return bar
    raise UserError(f"{bar_id!r} is not a bar of this spec; allowed: ids {_id_range(spec)}", field=field)


def _id_range(spec: dict) -> str:
    ids = sorted(b["id"] for b in spec["bars"])
    return f"{ids[0]}-{ids[-1]}" if ids else "(none)"


def _chosen_bar(spec, request, rng, used, roles, field) -> dict:
    """The requested bar, or one drawn among the inner bars of these roles."""
    if "bar" in request:
        bar = _bar(spec, request["bar"], f"{field}.bar")
        if bar["id"] in used:
            raise UserError(f"bar {bar['id']} already has a defect; allowed: one defect per bar", field=f"{field}.bar")
        return bar
    candidates = _eligible(spec, used, roles)
    if not candidates:
        raise UserError(f"no {' or '.join(roles)} bar is left for this defect", field=f"{field}.bar")
    return candidates[int(rng.integers(len(candidates)))]


def _eligible(spec: dict, used: set[int], roles: tuple[str, ...]) -> list[dict]:
    return [b for b in spec["bars"] if b["role"] in roles and b["id"] not in used and _is_inner(spec, b)]


def _is_inner(spec: dict, bar: dict) -> bool:
    """Not an outermost bar of its set: a drawn defect then changes two measurable spacings."""
    direction = _direction(bar)
    mine = _mid(bar)
    across = [_mid(b) - mine for b in spec["bars"]
              if b["id"] != bar["id"] and b["role"] == bar["role"] and abs(_direction(b) @ direction) > 0.99]
    offsets = [o - (o @ direction) * direction for o in across]
    if len(offsets) < 2:
        return False
    main = offsets[int(np.argmin([np.linalg.norm(o) for o in offsets]))]
    side = np.sign([o @ main for o in offsets])
    return bool((side > 0).any() and (side < 0).any())


def _nearest_parallel_neighbour(spec: dict, bar: dict) -> tuple[np.ndarray, float]:
    direction, mine = _direction(bar), _mid(bar)
    best = None
    for other in spec["bars"]:
        if other["id"] == bar["id"] or other["role"] != bar["role"] or abs(_direction(other) @ direction) < 0.99:
            continue
        offset = _mid(other) - mine
        offset -= (offset @ direction) * direction
        if best is None or np.linalg.norm(offset) < np.linalg.norm(best):
            best = offset
    if best is None:
        raise UserError(f"bar {bar['id']} has no parallel neighbour to shift towards; give offset_m",
                        field="defects")
    return best / np.linalg.norm(best), float(np.linalg.norm(best))


def _member_axis(spec: dict) -> np.ndarray:
    """The direction the main bars run: ties are spaced along it."""
    mains = [b for b in spec["bars"] if b["role"] == "main"] or spec["bars"]
    lengths = [np.linalg.norm(np.ptp(np.asarray(b["centerline_m"]), axis=0)) for b in mains]
    axis = _direction(mains[int(np.argmax(lengths))])
    return axis * np.sign(axis[np.argmax(np.abs(axis))])


def _direction(bar: dict) -> np.ndarray:
    pts = np.asarray(bar["centerline_m"], dtype=float)
    d = pts[-1] - pts[0]
    n = np.linalg.norm(d)
    return d / n if n > 0 else np.array([0.0, 0.0, 1.0])


def _mid(bar: dict) -> np.ndarray:
    return np.asarray(bar["centerline_m"], dtype=float).mean(axis=0)


def _move(bar: dict, offset: np.ndarray) -> None:
    bar["centerline_m"] = (np.asarray(bar["centerline_m"]) + offset).tolist()


def _other_size(designation: str) -> str:
    """One standard size smaller in the same series; the smallest size becomes the next larger."""
    series = [d for d in rebar_tables.DESIGNATIONS if d[0] == designation[0]]
    sizes = sorted(series, key=lambda d: rebar_tables.BAR_SIZES[d].diameter_mm)
    index = sizes.index(designation) if designation in sizes else 0
    return sizes[index - 1] if index > 0 else sizes[1]


def _vector(value, field: str) -> np.ndarray:
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise UserError(f"{value!r} is not allowed; allowed: [x, y, z] in meters", field=field)
    return np.asarray(value, dtype=float)


def _amount(value, field: str) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not 0 < abs(value) <= 1.0:
        raise UserError(f"{value!r} is not allowed; allowed: a distance in meters, 0 < |by_m| <= 1",
                        field=field)
    return float(value)
