"""Scans from other tools as metric, Z-up points: the formats site users bring.

- PLY (ASCII or binary, any property names and types) through formats/ply.py; a PLY with faces is a mesh.
- OBJ, GLB/glTF, OFF and STL meshes through trimesh, sampled to one point per ``sample_mm`` squared
  of surface (a grid that fine has the same density).
- XYZ, TXT and PTS point lists: ``x y z`` first on each line, then anything; commas or blanks between;
  ``#`` and ``//`` lines are comments, a first line of names is skipped, PTS starts with its point count.
- LAS and LAZ through laspy (lazrs decompresses LAZ).

Units: glTF is metres by its specification; a LAS file's unit is read from its coordinate system
(GeoTIFF keys or WKT) where it has one; every other file is metres unless ``units`` says otherwise,
which also overrides a unit read from the file.  Up: glTF is Y-up by its specification; everything
else is Z-up unless ``up`` says otherwise.  A cloud whose extent cannot be a rebar cage in the unit
taken (over ``MAX_EXTENT_M``, or under ``MIN_EXTENT_M``) is an error naming the file and the units it
would fit, since a wrong unit silently ruins every spacing and diameter.
"""

from __future__ import annotations

import io
import json
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..common.errors import UserError
from . import ply

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "ft": 0.3048}
UP_AXES = ("z", "y", "x", "-z", "-y", "-x")
MESH_SUFFIXES = (".obj", ".glb", ".gltf", ".off", ".stl")
LIST_SUFFIXES = (".xyz", ".txt", ".pts")
LAS_SUFFIXES = (".las", ".laz")
SUFFIXES = (".ply", *MESH_SUFFIXES, *LIST_SUFFIXES, *LAS_SUFFIXES)
Y_UP_SUFFIXES = (".glb", ".gltf")  # glTF 2.0: "+Y is up"
MAX_EXTENT_M = 100.0  # the spec's own limit on coordinates: no cage is larger
MIN_EXTENT_M = 0.02  # smaller than one bar's diameter across: not a scan of rebar
PLAUSIBLE_EXTENT_M = (0.2, 30.0)  # a unit is suggested when it brings the extent into this range
TYPICAL_EXTENT_M = 2.0  # a slab panel, a column cage: units are suggested nearest this first
DEFAULT_SAMPLE_MM = 1.5  # as a sample's gt_points.ply (pipeline/sample.py GT_SPACING_M): one point per 1.5 x 1.5 mm
MAX_SAMPLES = 20_000_000  # 0.5 GB of float64 points
# EPSG unit codes of the GeoTIFF keys ProjLinearUnits (3076) and VerticalUnits (4099), in metres.
EPSG_UNITS = {9001: ("m", 1.0), 9002: ("ft", 0.3048), 9003: ("US survey ft", 1200 / 3937)}
GEOKEY_LINEAR, GEOKEY_VERTICAL = 3076, 4099
ANGULAR = ("degree", "radian", "grad", "arc")


@dataclass
class Scan:
    """Points in metres, Z up; ``fields`` the file's other per-point values (PLY properties, LAS
    classification and extra dimensions), e.g. ``instance`` and ``semantic`` of this project's files."""

    points: np.ndarray
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    unit: str = "m"


@dataclass
class _Unit:
    """A file's unit: its name, and metres per unit across (x, y) and up (z)."""

    name: str
    horizontal_m: float
    vertical_m: float

    def scale(self) -> np.ndarray:
        return np.array([self.horizontal_m, self.horizontal_m, self.vertical_m])


def points_file(path: Path, field: str = "--scan") -> Path:
    """A sample folder's points.ply, or the file itself."""
    file = path / "points.ply" if path.is_dir() else path
    if path.is_dir() and not file.is_file():
        raise UserError(f"'{path}' holds no points.ply; allowed: a sample folder with points.ply (a failed sample "
                        "has none) or a scan file", field=field)
    return file


def read_scan(path: Path, units: str | None = None, up: str | None = None,
              sample_mm: float = DEFAULT_SAMPLE_MM, field_name: str = "--scan") -> Scan:
    """Read any supported scan file as metric Z-up points, or raise a UserError naming the file."""
    path = Path(path)
    suffix = path.suffix.lower()
    _check_options(units, up, sample_mm)
    _check_file(path, suffix, field_name)
    # A mesh is sampled in its own coordinates: the spacing in the file's unit where --units gives it.
    scan, file_unit = _READERS[suffix](path, sample_mm / UNITS[units] if units else sample_mm, field_name)
    _check_points(scan.points, path, field_name)
    unit = _Unit(units, UNITS[units], UNITS[units]) if units else file_unit or _Unit("m", 1.0, 1.0)
    points = to_z_up(scan.points * unit.scale(), up or ("y" if suffix in Y_UP_SUFFIXES else "z"))
    _check_extent(points, path, unit)
    return Scan(points, scan.fields, unit.name)


def _check_options(units, up, sample_mm) -> None:
    if units is not None and units not in UNITS:
        raise UserError(f"{units!r} is not a unit; allowed: {', '.join(UNITS)}", field="--units")
    if up is not None and up not in UP_AXES:
        raise UserError(f"{up!r} is not an axis; allowed: {', '.join(UP_AXES)}", field="--up")
    if not (np.isfinite(sample_mm) and sample_mm > 0):
        raise UserError(f"{sample_mm!r} is not a spacing; allowed: a spacing > 0 mm", field="--sample-mm")


def _check_file(path: Path, suffix: str, field_name: str) -> None:
    if suffix not in SUFFIXES:
        raise UserError(f"'{path}' is not a scan format this reads ({suffix or 'no suffix'}); "
                        f"allowed: {', '.join(SUFFIXES)}", field=field_name)
    if not path.is_file():
        raise UserError(f"no such file '{path}'", field=field_name)
    if path.stat().st_size == 0:
        raise UserError(f"'{path}' is empty", field=field_name)


def _check_points(points: np.ndarray, path: Path, field_name: str) -> None:
    if not len(points):
        raise UserError(f"'{path}' holds no points", field=field_name)
    finite = np.isfinite(points).all(axis=1)
    if not finite.all():
        raise UserError(f"'{path}' has {int((~finite).sum()):,} points with NaN or infinite coordinates "
                        f"(the first is point {int(np.argmin(finite)):,}); allowed: finite coordinates",
                        field=field_name)


def _check_extent(points: np.ndarray, path: Path, unit: _Unit) -> None:
    extent = float((points.max(axis=0) - points.min(axis=0)).max())
    if MIN_EXTENT_M <= extent <= MAX_EXTENT_M or (extent < MIN_EXTENT_M and len(points) == 1):
        return
    low, high = PLAUSIBLE_EXTENT_M
    sizes = {u: extent / unit.horizontal_m * size for u, size in UNITS.items() if u != unit.name}
    fits = sorted((u for u, size in sizes.items() if low <= size <= high),
                  key=lambda u: abs(np.log(sizes[u] / TYPICAL_EXTENT_M)))  # the likeliest first
    guess = f"; is it in {' or '.join(fits)}? give --units" if fits else "; give --units"
    limit = f"larger than any rebar cage (at most {MAX_EXTENT_M:.0f} m)" if extent > MAX_EXTENT_M else \
        f"smaller than one bar (at least {MIN_EXTENT_M * 1000:.0f} mm)"
    raise UserError(f"'{path}' spans {extent:,.4g} m read in {unit.name}, {limit}{guess}", field="--units")


def to_z_up(points: np.ndarray, up: str) -> np.ndarray:
    """Rotate so that the file's ``up`` axis becomes +Z (a proper rotation: handedness is kept)."""
    x, y, z = np.asarray(points, dtype=float).T
    rotated = {"z": (x, y, z), "-z": (x, -y, -z),
               "y": (x, -z, y), "-y": (x, z, -y),  # y: +90 degrees about X, as glTF to Blender
               "x": (-z, y, x), "-x": (z, y, -x)}[up]  # x: -90 degrees about Y
    return np.column_stack(rotated)


def nearest_within(source: np.ndarray, target: np.ndarray, max_distance_m: float) -> np.ndarray:
    """For each ``target`` point the index of the nearest ``source`` point, or -1 where none is that close."""
    from scipy.spatial import cKDTree  # scipy: a third of a second, only for a prediction on another cloud

    distance, index = cKDTree(source).query(target, distance_upper_bound=max_distance_m)
    return np.where(np.isfinite(distance), index, -1)


# ---------------------------------------------------------------- readers: (points in file units, unit or None)

def _read_ply(path: Path, sample_mm: float, field_name: str) -> tuple[Scan, _Unit | None]:
    face = ply.read_header(path, field_name).element("face")
    if face is not None and face.count > 0:
        return _read_mesh(path, sample_mm, field_name)
    data = ply.read(path, field_name)
    by_lower = {name.lower(): name for name in data.dtype.names}
    missing = [axis for axis in "xyz" if axis not in by_lower]
    if missing:
        raise UserError(f"'{path}' has no vertex property {', '.join(missing)} (it has {', '.join(data.dtype.names)}); "
                        "allowed: x, y and z in any case", field=field_name)
    axes = [by_lower[axis] for axis in "xyz"]
    points = np.column_stack([data[name] for name in axes]).astype(float)
    return Scan(points, {name: np.asarray(data[name]) for name in data.dtype.names if name not in axes}), None


def _read_list(path: Path, sample_mm: float, field_name: str) -> tuple[Scan, _Unit | None]:
    raw = path.read_bytes()
    skip, declared, delimiter = _list_preamble(raw, path)
    try:  # numpy's parse of the user's text: its ValueError is a malformed line of that file
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": said as holding no points
            values = np.loadtxt(io.BytesIO(raw), dtype=np.float64, comments=("#", "//"), delimiter=delimiter,
                                skiprows=skip, usecols=(0, 1, 2), ndmin=2).reshape(-1, 3)
    except ValueError as exc:
        raise ply.text_error(raw, path, exc, field_name, "line", "x y z first on every line") from None
    if declared is not None and len(values) < declared:
        raise UserError(f"'{path}' is truncated: its first line declares {declared:,} points, the file holds "
                        f"{len(values):,}", field=field_name)
    return Scan(values), None


def _list_preamble(raw: bytes, path: Path) -> tuple[int, int | None, str | None]:
    """Lines to skip (a PTS count, a line of column names), the count a PTS declares, and the delimiter."""
    lines = raw[:1 << 16].decode("utf-8", "replace").splitlines()
    data = [n for n, line in enumerate(lines) if line.strip() and not line.lstrip().startswith(("#", "//"))]
    if not data:
        return 0, None, None
    first = data[0]
    words = lines[first].replace(",", " ").split()
    declared = int(words[0]) if path.suffix.lower() == ".pts" and len(words) == 1 and words[0].isdigit() else None
    skip = first + 1 if declared is not None or not all(_is_number(w) for w in words[:3]) else 0
    data_line = lines[next((n for n in data if n >= skip), first)]
    return skip, declared, "," if "," in data_line else None


def _is_number(word: str) -> bool:
    return re.fullmatch(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|[-+]?(nan|inf|infinity)", word, re.I) is not None


def _read_las(path: Path, sample_mm: float, field_name: str) -> tuple[Scan, _Unit | None]:
    import laspy  # a sixth of a second to import: only when a laser scan is read
    import lazrs

    try:  # laspy's and lazrs's parse of the user's file: their errors are that file's damage
        _check_las_size(path, laspy, field_name)
        las = laspy.read(path)
    except (laspy.errors.LaspyException, lazrs.LazrsError, ValueError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UserError(f"'{path}' cannot be read as {path.suffix[1:].upper()} ({reason})", field=field_name) from None
    points = np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)]).astype(float)
    names = ["classification", *las.point_format.extra_dimension_names]
    return Scan(points, {name: np.asarray(las[name]) for name in names}), _las_unit(las.header, laspy)


def _check_las_size(path: Path, laspy, field_name: str) -> None:
    """An uncompressed LAS shorter than its header's point count says is truncated (laspy's own error is vague)."""
    with laspy.open(path) as reader:
        header = reader.header
        if header.are_points_compressed:
            return
        needed = header.offset_to_point_data + header.point_count * header.point_format.size
    size = path.stat().st_size
    if size < needed:
        held = max(0, size - header.offset_to_point_data) // header.point_format.size
        raise UserError(f"'{path}' is truncated: its header declares {header.point_count:,} points, the file "
                        f"holds {held:,}", field=field_name)


def _las_unit(header, laspy) -> _Unit | None:
    """The unit of the file's coordinate system: GeoTIFF keys first, then WKT; None where it names none."""
    for vlr in header.vlrs:
        if isinstance(vlr, laspy.vlrs.known.GeoKeyDirectoryVlr):
            codes = {key.id: key.value_offset for key in vlr.geo_keys}
            horizontal = EPSG_UNITS.get(codes.get(GEOKEY_LINEAR))
            if horizontal:
                vertical = EPSG_UNITS.get(codes.get(GEOKEY_VERTICAL), horizontal)
                return _Unit(_unit_name(horizontal[0], vertical[0]), horizontal[1], vertical[1])
        if isinstance(vlr, laspy.vlrs.known.WktCoordinateSystemVlr):
            return _wkt_unit(vlr.string)
    return None


def _wkt_unit(wkt: str) -> _Unit | None:
    """The first length unit of a WKT (1 or 2) is the horizontal one; a VERT_CS / VERTCRS's, the vertical."""
    linear = [(name, float(factor)) for name, factor in re.findall(r'UNIT\[\s*"([^"]+)"\s*,\s*([0-9.eE+-]+)', wkt)
              if not name.lower().startswith(ANGULAR)]
    if not linear:
        return None
    vertical = linear[-1] if re.search(r"VERT_?CS|VERTCRS", wkt) and len(linear) > 1 else linear[0]
    return _Unit(_unit_name(linear[0][0], vertical[0]), linear[0][1], vertical[1])


def _unit_name(horizontal: str, vertical: str) -> str:
    return horizontal if horizontal == vertical else f"{horizontal} across, {vertical} up"


def _read_mesh(path: Path, sample_mm: float, field_name: str) -> tuple[Scan, _Unit | None]:
    import trimesh  # half a second to import: only when a mesh is read

    _check_container(path, field_name)
    try:  # trimesh's parse of the user's file: these are the errors its loaders raise on a damaged one
        loaded = trimesh.load(path, process=False)
    except FileNotFoundError as exc:  # the file itself exists: a glTF or OBJ names a buffer or texture that does not
        raise UserError(f"'{path}' refers to '{exc}', which is not beside it", field=field_name) from None
    except (ValueError, KeyError, IndexError, TypeError, UnicodeDecodeError) as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UserError(f"'{path}' cannot be read as {path.suffix[1:].upper()} ({reason})", field=field_name) from None
    geometry = loaded.to_geometry() if isinstance(loaded, trimesh.Scene) else loaded
    unit = _Unit("m", 1.0, 1.0) if path.suffix.lower() in Y_UP_SUFFIXES else None  # glTF 2.0: "units are metres"
    if len(getattr(geometry, "faces", ())) == 0 or not geometry.area > 0:  # points, or a mesh of no surface
        return Scan(np.asarray(geometry.vertices, dtype=float).reshape(-1, 3)), unit
    return Scan(sample_surface(geometry, sample_mm)), unit


def sample_surface(mesh, sample_mm: float) -> np.ndarray:
    """One point per ``sample_mm`` squared of the mesh's surface, uniformly at random; seeded, so a file
    always gives the same points (a prediction on them stays valid)."""
    import trimesh  # see _read_mesh

    count = max(1, int(np.ceil(mesh.area / (sample_mm / 1000.0) ** 2)))
    if count > MAX_SAMPLES:
        raise UserError(f"sampling the mesh at this --sample-mm gives {count:,} points; allowed: at most "
                        f"{MAX_SAMPLES:,} (raise --sample-mm, or give --units if the mesh is not in metres)",
                        field="--sample-mm")
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=0)
    return np.asarray(points, dtype=float)


def _check_container(path: Path, field_name: str) -> None:
    """What trimesh would say vaguely or not at all: a glTF that is no JSON, a binary STL or a GLB shorter than
    its own header says (trimesh reads a short STL as empty)."""
    if path.suffix.lower() == ".gltf":
        try:  # the standard library's parse of the user's file: its errors are that file's damage
            json.loads(path.read_bytes())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise UserError(f"'{path}' is not glTF JSON ({exc})", field=field_name) from None
        return
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(84)
    suffix = path.suffix.lower()
    if suffix == ".stl" and not head.startswith(b"solid") and size >= 84:
        declared = 84 + 50 * int.from_bytes(head[80:84], "little")
    elif suffix == ".glb" and head.startswith(b"glTF") and size >= 12:
        declared = int.from_bytes(head[8:12], "little")
    else:
        return
    if size < declared:
        raise UserError(f"'{path}' is truncated: its header declares {declared:,} bytes, the file holds {size:,}",
                        field=field_name)


_READERS = {".ply": _read_ply, **{s: _read_mesh for s in MESH_SUFFIXES}, **{s: _read_list for s in LIST_SUFFIXES},
            **{s: _read_las for s in LAS_SUFFIXES}}
