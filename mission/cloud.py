"""Read a site's point cloud and bring it to the planner's frame (meters, z up).

Binary PLY and PCD are read by numpy (``mission/pointfile.py``: only x, y, z, straight
from a memory map of the file); ASCII or compressed PLY/PCD, XYZ, XYZN, XYZRGB and PTS
go through open3d; LAS/LAZ through ``laspy`` when it is installed. The point count is
known before anything is read (the header, or the file's lines), and a cloud above the
config's ``max_points`` is refused then. The config's 4x4 ``transform`` (or, without
one, its ``up_axis``) is applied while the columns are converted to float64 (nothing
for an identity), so every later stage and every output is in that z-up "cloud frame".
Non-finite points are dropped. With a georeference in a CRS (``mission.georef``), the
transform brings the file to that CRS and the points are then converted to the local
ENU frame at its ``crs_origin``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mission.config import CloudSource
from mission.errors import ConfigError, InputError
from mission.georef import Georef
from mission.pointfile import map_xyz, read_pcd_header, read_ply_header

HEADER_SUFFIXES = (".ply", ".pcd")
TEXT_SUFFIXES = (".xyz", ".xyzn", ".xyzrgb", ".pts")
OPEN3D_SUFFIXES = HEADER_SUFFIXES + TEXT_SUFFIXES
LAS_SUFFIXES = (".las", ".laz")

_AXES = {"+x": (0, 1.0), "-x": (0, -1.0), "+y": (1, 1.0), "-y": (1, -1.0),
         "+z": (2, 1.0), "-z": (2, -1.0)}
_CHUNK_BYTES = 1 << 24


def up_axis_rotation(up_axis: str) -> np.ndarray:
    """(3, 3) proper rotation taking the file's ``up_axis`` to +z.

    The file's x axis stays the new x axis unless x is the up axis (then the file's y
    becomes x); the new y completes a right-handed frame. For a camera frame with
    y down (``"-y"``) this maps x right -> x, z forward -> y, -y -> z.

    >>> up_axis_rotation("-y").round(3).tolist()
    [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
    """
    index, sign = _AXES[up_axis]
    new_z = np.zeros(3)
    new_z[index] = sign
    new_x = np.array([0.0, 1.0, 0.0]) if index == 0 else np.array([1.0, 0.0, 0.0])
    new_y = np.cross(new_z, new_x)
    return np.stack([new_x, new_y, new_z])


def source_transform(source: CloudSource) -> np.ndarray:
    """(4, 4) transform from the file's frame to the cloud frame."""
    if source.transform is not None:
        return np.array(source.transform, dtype=float)
    matrix = np.eye(4)
    matrix[:3, :3] = up_axis_rotation(source.up_axis)
    return matrix


def apply_transform(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) homogeneous transform to (n, 3) points."""
    return transform_columns((points[:, 0], points[:, 1], points[:, 2]), matrix)


def transform_columns(columns: Sequence[np.ndarray], matrix: np.ndarray) -> np.ndarray:
    """(n, 3) float64 points from the file's x, y, z columns (any float/int dtype) through
    the (4, 4) transform, column by column: a copy for a unit row, a sum of scaled
    columns otherwise, never a temporary of the whole cloud. The result is column-major
    (Fortran order): the passes over the whole cloud (crops, bounds, voxel indices) read
    one coordinate at a time, two to three times faster than across C-ordered rows."""
    rotation, shift = np.asarray(matrix[:3, :3], float), np.asarray(matrix[:3, 3], float)
    out = np.empty((len(columns[0]), 3), order="F")
    scratch = None
    for i in range(3):
        col = out[:, i]
        terms = np.flatnonzero(rotation[i])
        if len(terms) == 1 and rotation[i, terms[0]] == 1.0:
            col[...] = columns[terms[0]]
        elif len(terms) == 1 and rotation[i, terms[0]] == -1.0:
            np.negative(columns[terms[0]], out=col, dtype=np.float64)
        else:
            col[...] = 0.0
            scratch = np.empty(len(out)) if scratch is None else scratch
            for j in terms:
                np.multiply(columns[j], np.float64(rotation[i, j]), out=scratch)
                col += scratch
        if shift[i] != 0.0:
            col += shift[i]
    return out


def _read_open3d(path: Path) -> np.ndarray:
    import open3d as o3d  # heavy import (its top level loads its drawing modules)

    cloud = o3d.io.read_point_cloud(str(path))
    return np.asarray(cloud.points)


def _read_las(path: Path, max_points: int) -> tuple[np.ndarray, ...]:
    try:
        import laspy
    except ImportError:
        raise InputError(f"{path}: LAS/LAZ needs the 'laspy' package (pip install "
                         "'uav-capture[las]'), or convert the cloud to PLY") from None
    try:
        with laspy.open(str(path)) as reader:
            _check_budget(path, int(reader.header.point_count), max_points)
            data = reader.read()
    except InputError:
        raise
    except Exception as error:  # laspy raises many types for a bad file
        raise InputError(f"{path}: cannot read as LAS/LAZ: {error}") from None
    return np.asarray(data.x), np.asarray(data.y), np.asarray(data.z)


def _count_lines(path: Path) -> int:
    """Lines of a text file (an upper bound on its points), read in 16 MB chunks."""
    lines = 0
    with path.open("rb") as handle:
        while chunk := handle.read(_CHUNK_BYTES):
            lines += chunk.count(b"\n")
    return lines + 1


def _check_budget(path: Path, count: int, max_points: int) -> None:
    if count > max_points:
        raise InputError(f"{path}: {count:,} points is over the memory budget of "
                         f"max_points = {max_points:,} (cloud section of the config): "
                         "thin the scan (e.g. a 2 cm voxel grid) or raise max_points")


def _columns(path: Path, suffix: str, max_points: int) -> Sequence[np.ndarray]:
    """The file's x, y, z columns, after the budget check."""
    if suffix in LAS_SUFFIXES:
        return _read_las(path, max_points)
    if suffix in HEADER_SUFFIXES:
        header = (read_ply_header if suffix == ".ply" else read_pcd_header)(path)
        _check_budget(path, header.count, max_points)
        if header.record is not None:
            return map_xyz(path, header)
    else:
        _check_budget(path, _count_lines(path), max_points)
    points = _read_open3d(path)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"{path}: not a point cloud (no x, y, z)")
    return points[:, 0], points[:, 1], points[:, 2]


def read_cloud(path: Path, source: CloudSource, georef: Georef | None = None) -> np.ndarray:
    """The cloud at ``path`` as (n, 3) float64 meters in the z-up cloud frame
    (column-major, see ``transform_columns``).

    Missing, unreadable, unsupported, empty or over-budget files are an ``InputError``
    naming the file; so is a cloud that does not fit the CRS of ``georef``.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such cloud file")
    if not path.is_file():
        raise InputError(f"{path}: not a file")
    suffix = path.suffix.lower()
    if suffix not in OPEN3D_SUFFIXES + LAS_SUFFIXES:
        raise InputError(f"{path}: unsupported cloud format '{suffix}' (use "
                         f"{', '.join(OPEN3D_SUFFIXES + LAS_SUFFIXES)})")
    try:
        with path.open("rb") as handle:
            handle.read(1)
    except OSError as error:
        raise InputError(f"{path}: cannot read: {error.strerror or error}") from None
    points = transform_columns(_columns(path, suffix, source.max_points),
                               source_transform(source))
    if not np.isfinite(points.sum()):  # one cheap pass; rows only when something is off
        points = points[np.isfinite(points).all(axis=1)]
    if len(points) == 0:
        raise InputError(f"{path}: no points (empty or unreadable cloud)")
    if georef is not None and georef.crs is not None:
        if source.up_axis != "+z" and source.transform is None:
            raise ConfigError(f"{path}: a cloud in {georef.crs} is z-up by definition; "
                              "drop 'up_axis' (or give a 'transform' into the CRS)")
        return np.asfortranarray(georef.crs_to_cloud(points, str(path)))
    return points
