"""Binary little-endian PLY point files with the label properties the datasets need.

Written from a numpy structured array so the property types are exactly
x y z float32, red green blue uchar, instance int32, semantic int32, distance float32.
"""

from __future__ import annotations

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
_NUMPY_TYPES = {"float": "<f4", "float32": "<f4", "uchar": "u1", "uint8": "u1", "int": "<i4", "int32": "<i4",
                "double": "<f8", "float64": "<f8"}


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


def read(path: Path) -> np.ndarray:
    """The vertex element of a binary little-endian PLY as a structured array."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise UserError(f"cannot read '{path}' ({exc.strerror})", field="points") from None
    end = raw.find(b"end_header\n")
    if not raw.startswith(b"ply\n") or end < 0:
        raise UserError(f"'{path}' is not a PLY file", field="points")
    fields, count = [], None
    for line in raw[:end].decode("ascii", "replace").splitlines():
        parts = line.split()
        if parts[:1] == ["format"] and parts[1] != "binary_little_endian":
            raise UserError(f"'{path}' is {parts[1]} PLY; allowed: binary_little_endian", field="points")
        if parts[:2] == ["element", "vertex"]:
            count = int(parts[2])
        elif parts[:1] == ["property"] and count is not None:
            fields.append((parts[2], _NUMPY_TYPES[parts[1]]))
    return np.frombuffer(raw, dtype=np.dtype(fields), count=count, offset=end + len(b"end_header\n"))


def xyz_of(data: np.ndarray) -> np.ndarray:
    """The ``x y z`` fields of a structured point array as one float64 (n, 3) array."""
    return np.column_stack([data["x"], data["y"], data["z"]]).astype(float)


def read_xyz(path: Path) -> np.ndarray:
    """The coordinates of a PLY's points as a float64 (n, 3) array."""
    return xyz_of(read(path))
