"""P1-P5, P7 margins with worked numbers."""

import math

import numpy as np
import pytest

from mission.clearance import clearance_m, segment_clearance_m
from mission.config import load_mission_config
from planner import constraints as C
from tests.scenes import CONFIGS


@pytest.fixture(scope="module")
def camera():
    return load_mission_config(CONFIGS / "demo.yaml").camera


def test_clearance_functions():
    pts = np.array([[0.0, 0.0, 0.0]])
    assert clearance_m(pts, np.array([[3.0, 4.0, 0.0]])) == pytest.approx([5.0])
    lb = segment_clearance_m(pts, np.array([[-2.0, 1.0, 0]]), np.array([[2.0, 1.0, 0]]), 0.1)
    assert 0.95 <= lb[0] <= 1.0


def test_square_on_view(camera):
    pos = np.array([[0.0, 5.5, 0.0]])
    yaw = C.yaw_facing(pos, np.zeros((1, 3)))
    assert yaw[0] == pytest.approx(-math.pi / 2)
    normal = np.array([0.0, 1.0, 0.0])
    proj = C.project(pos, yaw, np.zeros((1, 3)), normal)
    assert proj.depth_m[0] == pytest.approx(5.5)
    assert C.gsd_m(proj, camera)[0] == pytest.approx(camera.gsd_m(5.5))
    assert C.p2_view_angle_margin(pos, np.zeros((1, 3)), normal, 0.3)[0] == pytest.approx(0.3)
    w, h = camera.footprint_m(5.5)
    corners = np.array([[[-w / 2, 0, -h / 2], [w / 2, 0, -h / 2], [w / 2, 0, h / 2],
                         [-w / 2, 0, h / 2]]])
    assert abs(C.p7_cell_margin(pos, yaw, corners, normal, camera)[0]) < 1e-9
    farther = pos + [0, 1.0, 0]
    assert C.p7_cell_margin(farther, yaw, corners, normal, camera)[0] > 0.1
    shifted = pos + [0.5, 0, 0]
    assert C.p7_cell_margin(shifted, C.yaw_facing(shifted, np.zeros((1, 3))), corners,
                            normal, camera)[0] < 0


def test_focus_margin(camera):
    near, far = camera.depth_of_field_m()
    pos = np.array([[0.0, near + 0.5, 0.0]])
    yaw = C.yaw_facing(pos, np.zeros((1, 3)))
    proj = C.project(pos, yaw, np.zeros((1, 3)), np.array([0, 1.0, 0]))
    assert C.p4_focus_margin(proj, np.array([0]), 1, camera)[0] == pytest.approx(0.5)
