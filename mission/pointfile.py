"""PLY and PCD headers, and their binary vertex records read by numpy alone.

A scanner's export is usually a binary PLY (or PCD) of fixed-size records. Reading
those needs no point-cloud library: the header gives the record layout and the count,
``np.memmap`` maps the records, and only x, y, z are converted (colours, normals and
intensities are never touched). This is ~10x faster than open3d's reader on a 6.5 M
point PLY and avoids importing open3d at all (its top level loads its drawing modules).
Text and compressed encodings are left to open3d; their header still gives the count
up front, so a cloud over the memory budget is refused before anything is read.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mission.errors import InputError

HEADER_LIMIT_BYTES = 1 << 16
"""A PLY or PCD header longer than this is not one (it is read whole before parsing)."""

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_PCD_TYPES = {("F", 4): "f4", ("F", 8): "f8", ("I", 1): "i1", ("I", 2): "i2",
              ("I", 4): "i4", ("I", 8): "i8", ("U", 1): "u1", ("U", 2): "u2",
              ("U", 4): "u4", ("U", 8): "u8"}


@dataclass(frozen=True, slots=True)
class PointFile:
    """What a header says: the point count and, when numpy can read the records
    directly, their dtype and byte offset (``record`` None: leave it to open3d)."""

    count: int
    record: np.dtype | None
    offset: int


def _header(path: Path, end: bytes) -> tuple[list[str], int]:
    """The header's lines (ASCII) and the byte offset just after the line ``end``."""
    with path.open("rb") as handle:
        head = handle.read(HEADER_LIMIT_BYTES)
    if end == b"end_header" and head[:4].rstrip(b"\r\n") != b"ply":
        raise InputError(f"{path}: not a PLY file (the first line is not 'ply')")
    lines, pos = [], 0
    while True:
        nl = head.find(b"\n", pos)
        if nl < 0:
            raise InputError(f"{path}: no end of header within {HEADER_LIMIT_BYTES} bytes "
                             "(not a PLY/PCD file, or a damaged one)")
        raw = head[pos:nl].rstrip(b"\r")
        pos = nl + 1
        try:
            line = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            raise InputError(f"{path}: header line {len(lines) + 1} is not text (not a "
                             "PLY/PCD file, or a damaged one)") from None
        lines.append(line)
        if line.split()[:1] == [end.decode()]:
            return lines, pos


def read_ply_header(path: Path) -> PointFile:
    """Parse a PLY header: the vertex count, and the vertex record when binary and every
    element before the vertices has fixed-size records."""
    lines, offset = _header(path, b"end_header")
    fmt = None
    elements: list[tuple[str, int, list[tuple[str, str]] | None]] = []
    for number, line in enumerate(lines[1:-1], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements and len(words) >= 3:
            props = elements[-1][2]
            if words[1] == "list" or words[1] not in _PLY_TYPES or props is None:
                elements[-1] = (elements[-1][0], elements[-1][1], None)  # variable size
            else:
                props.append((words[-1], _PLY_TYPES[words[1]]))
        else:
            raise InputError(f"{path}: PLY header line {number}: cannot read {line!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(f"{path}: PLY format {fmt!r} is not ascii or binary")
    vertex = next((e for e in elements if e[0] == "vertex"), None)
    if vertex is None:
        raise InputError(f"{path}: no 'element vertex' in the PLY header")
    if vertex[2] is not None and not {"x", "y", "z"} <= {n for n, _ in vertex[2]}:
        raise InputError(f"{path}: not a point cloud (the vertices have no x, y, z)")
    if fmt == "ascii":
        return PointFile(vertex[1], None, offset)
    order = "<" if fmt == "binary_little_endian" else ">"
    for name, count, props in elements:
        if props is None:
            return PointFile(vertex[1], None, offset)  # a list before the vertices: open3d
        record = np.dtype([(n, order + t) for n, t in props])
        if name == "vertex":
            return PointFile(count, record, offset)
        offset += count * record.itemsize
    raise AssertionError("unreachable: the vertex element is in the list")


def read_pcd_header(path: Path) -> PointFile:
    """Parse a PCD header: the point count, and the record when the data is binary."""
    lines, offset = _header(path, b"DATA")
    keys: dict[str, list[str]] = {}
    for line in lines:
        words = line.split()
        if words and not words[0].startswith("#"):
            keys[words[0].upper()] = words[1:]
    try:
        fields = keys["FIELDS"]
        sizes = [int(s) for s in keys["SIZE"]]
        types = keys["TYPE"]
        counts = [int(c) for c in keys.get("COUNT", ["1"] * len(fields))]
        points = int(keys["POINTS"][0]) if "POINTS" in keys else (
            int(keys["WIDTH"][0]) * int(keys["HEIGHT"][0]))
        data = keys["DATA"][0].lower()
    except (KeyError, IndexError, ValueError):
        raise InputError(f"{path}: not a PCD file (FIELDS, SIZE, TYPE, POINTS or DATA "
                         "missing or not numbers)") from None
    if not (len(fields) == len(sizes) == len(types) == len(counts)) or points < 0:
        raise InputError(f"{path}: PCD header: FIELDS, SIZE, TYPE and COUNT disagree")
    if not {"x", "y", "z"} <= set(fields):
        raise InputError(f"{path}: not a point cloud (the PCD fields have no x, y, z)")
    if data != "binary":
        return PointFile(points, None, offset)
    parts = []
    for i, (name, size, kind, count) in enumerate(zip(fields, sizes, types, counts,
                                                      strict=True)):
        code = _PCD_TYPES.get((kind.upper(), size))
        if code is None:
            raise InputError(f"{path}: PCD field {name!r}: TYPE {kind} SIZE {size} unknown")
        name = name if name != "_" else f"_pad{i}"  # "_" marks padding, may repeat
        parts.append((name, "<" + code) if count == 1 else (name, "<" + code, (count,)))
    return PointFile(points, np.dtype(parts), offset)


def map_xyz(path: Path, header: PointFile) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The x, y, z columns of the binary records (views into a read-only memory map)."""
    if header.record is None:
        raise ValueError("map_xyz needs a binary record layout")
    need = header.offset + header.count * header.record.itemsize
    size = path.stat().st_size
    if size < need:
        raise InputError(f"{path}: truncated: the header declares {header.count:,} points "
                         f"({need:,} bytes), the file has {size:,}")
    if header.count == 0:
        empty = np.zeros(0)
        return empty, empty, empty
    records = np.memmap(path, dtype=header.record, mode="r", offset=header.offset,
                        shape=(header.count,))
    return records["x"], records["y"], records["z"]
