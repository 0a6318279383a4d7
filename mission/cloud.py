"""Read a site's point cloud and bring it to the planner's frame (meters, z up).

PLY, PCD, XYZ, XYZN, XYZRGB and PTS go through open3d; LAS/LAZ through ``laspy`` when
it is installed. Non-finite points are dropped. The config's 4x4 ``transform`` (or,
without one, its ``up_axis``) is applied before anything else, so every later stage and
every output is in that z-up "cloud frame". With a georeference in a CRS
(``mission.georef``), the transform brings the file to that CRS and the points are then
converted to the local ENU frame at its ``crs_origin``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mission.config import CloudSource
from mission.errors import ConfigError, InputError
from mission.georef import Georef

OPEN3D_SUFFIXES = (".ply", ".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts")
LAS_SUFFIXES = (".las", ".laz")

_AXES = {"+x": (0, 1.0), "-x": (0, -1.0), "+y": (1, 1.0), "-y": (1, -1.0),
         "+z": (2, 1.0), "-z": (2, -1.0)}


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
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def _read_open3d(path: Path) -> np.ndarray:
    import open3d as o3d  # heavy import: only when a cloud is read

    cloud = o3d.io.read_point_cloud(str(path))
    return np.asarray(cloud.points, dtype=float)


def _read_las(path: Path) -> np.ndarray:
    try:
        import laspy
    except ImportError:
        raise InputError(f"{path}: LAS/LAZ needs the 'laspy' package (pip install "
                         "'uav-capture[las]'), or convert the cloud to PLY") from None
    try:
        data = laspy.read(str(path))
    except Exception as error:  # laspy raises many types for a bad file
        raise InputError(f"{path}: cannot read as LAS/LAZ: {error}") from None
    return np.column_stack([np.asarray(data.x), np.asarray(data.y), np.asarray(data.z)])


def read_cloud(path: Path, source: CloudSource, georef: Georef | None = None) -> np.ndarray:
    """The cloud at ``path`` as (n, 3) float64 meters in the z-up cloud frame.

    Missing, unreadable, unsupported or empty files are an ``InputError`` naming the file;
    so is a cloud that does not fit the CRS of ``georef``.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such cloud file")
    if not path.is_file():
        raise InputError(f"{path}: not a file")
    suffix = path.suffix.lower()
    if suffix in OPEN3D_SUFFIXES:
        try:
            with path.open("rb") as handle:
                handle.read(1)
        except OSError as error:
            raise InputError(f"{path}: cannot read: {error.strerror or error}") from None
        points = _read_open3d(path)
    elif suffix in LAS_SUFFIXES:
        points = _read_las(path)
    else:
        raise InputError(f"{path}: unsupported cloud format '{suffix}' (use "
                         f"{', '.join(OPEN3D_SUFFIXES + LAS_SUFFIXES)})")
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"{path}: not a point cloud (no x, y, z)")
    points = points[np.isfinite(points).all(axis=1)]
    if len(points) == 0:
        raise InputError(f"{path}: no points (empty or unreadable cloud)")
    if georef is not None and georef.crs is not None:
        if source.up_axis != "+z" and source.transform is None:
            raise ConfigError(f"{path}: a cloud in {georef.crs} is z-up by definition; "
                              "drop 'up_axis' (or give a 'transform' into the CRS)")
        in_crs = apply_transform(points, source_transform(source))
        return np.ascontiguousarray(georef.crs_to_cloud(in_crs, str(path)))
    return np.ascontiguousarray(apply_transform(points, source_transform(source)))
