"""Stage 1: the plane of interest (known-answer wall, tilted plane, bad boxes)."""

import math

import numpy as np
import pytest

from mission.config import OrientedBox
from mission.errors import InputError
from planner.plane import box_mask, fit_plane
from tests.scenes import wall_scene


class _Params:
    ransac_distance_m = 0.03
    min_plane_inliers = 500
    start_m = (4.0, 8.0, 2.0)


def test_vertical_wall_known_plane():
    scene = wall_scene(seed=1)
    box = OrientedBox(min_m=(-0.2, -0.1, 0.9), max_m=(8.2, 0.1, 7.1))
    plane = fit_plane(scene.points, box, _Params(), np.random.default_rng(0))
    assert abs(plane.normal @ np.array([0, 1, 0])) > 0.99999  # z = ax+by+c could not
    assert plane.normal[1] > 0  # toward the start (free side)
    assert abs(plane.origin_m[1]) < 0.002
    assert plane.rms_m < 0.007  # the 5 mm noise
    assert np.allclose(plane.v, [0, 0, 1], atol=1e-3)
    assert np.allclose(np.cross(plane.u, plane.v), plane.normal, atol=1e-9)
    extent = np.ptp(plane.uv_m, axis=0)
    assert extent == pytest.approx([8.0, 6.0], abs=0.05)


def test_tilted_plane_and_rotated_box():
    rng = np.random.default_rng(2)
    n = np.array([0.42, -0.12, 0.9])
    n /= np.linalg.norm(n)
    a = np.cross(n, [0, 0, 1.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    st = rng.random((5000, 2)) * 2 - 1
    pts = 5 + st[:, :1] * a + st[:, 1:] * b
    box = OrientedBox(min_m=(4, 4, 4), max_m=(6, 6, 6), yaw_rad=math.radians(30))
    assert box_mask(pts, box).mean() > 0.5
    plane = fit_plane(pts, box, _Params(), np.random.default_rng(0))
    assert abs(abs(plane.normal @ n) - 1) < 1e-9


def test_empty_box_and_no_plane():
    scene = wall_scene(seed=1)
    empty = OrientedBox(min_m=(50, 50, 50), max_m=(51, 51, 51))
    with pytest.raises(InputError, match="no points inside the box"):
        fit_plane(scene.points, empty, _Params(), np.random.default_rng(0))
    blob = np.random.default_rng(0).random((3000, 3))
    with pytest.raises(InputError, match="no plane"):
        fit_plane(blob, OrientedBox(min_m=(0, 0, 0), max_m=(1, 1, 1)), _Params(),
                  np.random.default_rng(0))
