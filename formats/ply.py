"""PLY point files: this project's labelled binary layout, and any PLY a scanner or a viewer writes.

Written from a numpy structured array so the property types are exactly
x y z float32, red green blue uchar, instance int32, semantic int32, distance float32.
Read: the vertex element of an ASCII, binary little- or big-endian PLY, with any scalar property
names and types.  Every malformed or truncated header or body is a ``UserError`` that names the file
and what is wrong, so a caller needs to catch nothing else.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..common.errors import UserError

POINT_DTYPE = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
                        ("instance", "<i4"), ("semantic", "<i4"), ("distance", "<f4")])
# The same bytes with the coordinates and colours as one field each: rows copy in one pass, not per property.
_PACKED_DTYPE = np.dtype([("xyz", "<f4", 3), ("rgb", "u1", 3), ("instance", "<i4"), ("semantic", "<i4"),
                          ("distance", "<f4")])
assert _PACKED_DTYPE.itemsize == POINT_DTYPE.itemsize
_PLY_TYPES = {"<f4": "float", "u1": "uchar", "<i4": "int", "<f8": "double", "<i8": "int64"}
# The PLY specification's names and the sized names most writers use instead (int64 is this project's own).
_NUMPY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
                "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
                "float": "f4", "float32": "f4", "double": "f8", "float64": "f8", "int64": "i8", "uint64": "u8"}
_BYTE_ORDERS = {"binary_little_endian": "<", "binary_big_endian": ">", "ascii": ""}
_HEADER_CHUNK = 1 << 16
_MAX_HEADER = 1 << 24  # a header is a few hundred bytes; past this it is no PLY header


@dataclass
class Element:
    """One ``element`` of a PLY header: its scalar properties as (name, numpy type), and whether any is a list."""

    name: str
    count: int
    properties: list[tuple[str, str]]
    has_lists: bool = False


@dataclass
class Header:
    format: str
    elements: list[Element]
    body_offset: int

    def element(self, name: str) -> Element | None:
        return next((e for e in self.elements if e.name == name), None)


def write_points(path: Path, xyz, rgb, instance, semantic, distance) -> None:
    packed = np.empty(len(xyz), dtype=_PACKED_DTYPE)
    # Cast before the strided copy: casting inside it is ten times slower.
    packed["xyz"], packed["rgb"] = np.asarray(xyz, dtype=np.float32), np.asarray(rgb, dtype=np.uint8)
    packed["instance"], packed["semantic"], packed["distance"] = instance, semantic, distance
    write(path, packed.view(POINT_DTYPE))


def write(path: Path, data: np.ndarray) -> None:
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(data)}"]
    for name in data.dtype.names:
        header.append(f"property {_PLY_TYPES[data.dtype[name].str.replace('|', '')]} {name}")
    header.append("end_header")
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(memoryview(np.ascontiguousarray(data)).cast("B"))


def read(path: Path, field: str = "points") -> np.ndarray:
    """The vertex element of a PLY as a structured array (binary little-endian files without a copy)."""
    path = Path(path)
    raw = _read_bytes(path, field)
    header = parse_header(raw, path, field)
    vertex = header.element("vertex")
    if vertex is None:
        raise UserError(f"'{path}' has no vertex element; allowed: a PLY with 'element vertex N'", field=field)
    if vertex.has_lists:
        raise UserError(f"'{path}' has a list property in its vertex element; allowed: scalar properties",
                        field=field)
    if header.format == "ascii":
        return _ascii_vertices(raw, header, vertex, path, field)
    return _binary_vertices(raw, header, vertex, path, field)


def read_header(path: Path, field: str = "points") -> Header:
    """Only the header, read from the start of the file (a face count, say, without loading the body)."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            raw = f.read(_HEADER_CHUNK)
            while raw.startswith(b"ply") and _end_of_header(raw) < 0 and len(raw) < _MAX_HEADER:
                if not (chunk := f.read(_HEADER_CHUNK)):
                    break
                raw += chunk
    except OSError as exc:
        raise UserError(f"cannot read '{path}' ({exc.strerror})", field=field) from None
    return parse_header(raw, path, field)


def parse_header(raw: bytes, path: Path, field: str) -> Header:
    if not raw.startswith(b"ply"):
        raise UserError(f"'{path}' is not a PLY file (it does not start with 'ply')", field=field)
    end = _end_of_header(raw)
    if end < 0:
        raise UserError(f"'{path}' has no end_header line: the PLY header is incomplete", field=field)
    fmt, elements = None, []
    for number, line in enumerate(raw[:end].decode("ascii", "replace").splitlines()[1:-1], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        problem = _header_line(words, elements)
        if problem is None and words[0] == "format":
            fmt = words[1]
        if problem:
            raise UserError(f"'{path}' header line {number} '{line.strip()[:60]}' {problem}", field=field)
    if fmt is None:
        raise UserError(f"'{path}' has no format line; allowed: format ascii|binary_little_endian|"
                        "binary_big_endian 1.0", field=field)
    return Header(fmt, elements, end)


def _header_line(words: list[str], elements: list[Element]) -> str | None:
    """What is wrong with one header line (None: nothing); an element or property line is added to ``elements``."""
    keyword = words[0]
    if keyword == "format":
        if len(words) != 3 or words[1] not in _BYTE_ORDERS:
            return f"is not a format; allowed: {', '.join(_BYTE_ORDERS)}"
    elif keyword == "element":
        if len(words) != 3 or not words[2].isdigit():
            return "is not 'element NAME COUNT' with a whole COUNT"
        elements.append(Element(words[1], int(words[2]), []))
    elif keyword == "property":
        return _property_line(words, elements)
    else:
        return "is not a PLY header line; allowed: format, element, property, comment, obj_info"
    return None


def _property_line(words: list[str], elements: list[Element]) -> str | None:
    if not elements:
        return "comes before any element"
    element = elements[-1]
    if len(words) == 5 and words[1] == "list" and words[2] in _NUMPY_TYPES and words[3] in _NUMPY_TYPES:
        element.has_lists = True
        return None
    if len(words) != 3 or words[1] not in _NUMPY_TYPES:
        return f"is not 'property TYPE NAME'; allowed types: {', '.join(_NUMPY_TYPES)} (or 'list' T1 T2)"
    if any(name == words[2] for name, _ in element.properties):
        return f"repeats the property '{words[2]}' of element {element.name}"
    element.properties.append((words[2], _NUMPY_TYPES[words[1]]))
    return None


def _end_of_header(raw: bytes) -> int:
    """The offset just past the end_header line (LF or CRLF), or -1."""
    at = raw.find(b"end_header")
    if at < 0:
        return -1
    for ending in (b"\n", b"\r\n"):
        if raw.startswith(ending, at + len(b"end_header")):
            return at + len(b"end_header") + len(ending)
    return -1


def _read_bytes(path: Path, field: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise UserError(f"cannot read '{path}' ({exc.strerror})", field=field) from None


def _dtype(element: Element, byte_order: str) -> np.dtype:
    return np.dtype([(name, byte_order + kind) for name, kind in element.properties])


def _binary_vertices(raw: bytes, header: Header, vertex: Element, path: Path, field: str) -> np.ndarray:
    byte_order = _BYTE_ORDERS[header.format]
    offset = header.body_offset
    for element in header.elements[:header.elements.index(vertex)]:
        if element.has_lists:
            raise UserError(f"'{path}' has the list element '{element.name}' before its vertices; allowed: "
                            "vertices first, or elements of scalar properties before them", field=field)
        offset += element.count * _dtype(element, byte_order).itemsize
    dtype = _dtype(vertex, byte_order)
    if len(raw) < offset + vertex.count * dtype.itemsize:
        held = max(0, len(raw) - offset) // max(dtype.itemsize, 1)
        raise UserError(f"'{path}' is truncated: its header declares {vertex.count:,} vertices, the file holds "
                        f"{held:,}", field=field)
    data = np.frombuffer(raw, dtype=dtype, count=vertex.count, offset=offset)
    return data if byte_order == "<" else data.astype(dtype.newbyteorder("="))


def _ascii_vertices(raw: bytes, header: Header, vertex: Element, path: Path, field: str) -> np.ndarray:
    values = _ascii_table(raw, header, vertex, path, field) if vertex.count else np.empty((0, len(vertex.properties)))
    if len(values) < vertex.count:
        raise UserError(f"'{path}' is truncated: its header declares {vertex.count:,} vertices, the file holds "
                        f"{len(values):,}", field=field)
    if values.shape[1] != len(vertex.properties):
        raise UserError(f"'{path}' has vertex lines of {values.shape[1]} values; its header declares "
                        f"{len(vertex.properties)} properties", field=field)
    data = np.empty(vertex.count, dtype=_dtype(vertex, ""))
    for column, (name, _) in enumerate(vertex.properties):
        data[name] = values[:, column]
    return data


def _ascii_table(raw: bytes, header: Header, vertex: Element, path: Path, field: str) -> np.ndarray:
    """The vertex lines as float64 rows (one line per item of each element before them, skipped)."""
    skip = sum(e.count for e in header.elements[:header.elements.index(vertex)])
    try:  # numpy's parse of the user's text: its ValueError is a malformed line of that file
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": said as truncated
            return np.loadtxt(io.BytesIO(raw[header.body_offset:]), dtype=np.float64, skiprows=skip,
                              max_rows=vertex.count, ndmin=2, comments=None)
    except ValueError as exc:
        raise text_error(raw, path, exc, field, "vertex line",
                         f"{len(vertex.properties)} numbers a line, as the header declares") from None


def text_error(raw: bytes, path: Path, error: ValueError, field: str, what: str, allowed: str) -> UserError:
    """numpy's complaint about a text table as one line: a file cut inside its last line is said to be truncated."""
    lines = raw.splitlines()
    if len(lines) > 1 and not raw.endswith((b"\n", b"\r")):
        held, full = (len(line.replace(b",", b" ").split()) for line in lines[-1:-3:-1])
        if held < full:
            return UserError(f"'{path}' is truncated: its last line holds {held} of the {full} values of the line "
                             "before", field=field)
    reason = str(error).splitlines()[0].split(";")[0]  # numpy's advice after the ';' is for programmers
    return UserError(f"'{path}' has a malformed {what} ({reason}); allowed: {allowed}", field=field)


def xyz_of(data: np.ndarray) -> np.ndarray:
    """The ``x y z`` fields of a structured point array as one float64 (n, 3) array."""
    return np.column_stack([data["x"], data["y"], data["z"]]).astype(float)


def read_xyz(path: Path) -> np.ndarray:
    """The coordinates of a PLY's points as a float64 (n, 3) array."""
    return xyz_of(read(path))
