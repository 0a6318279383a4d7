"""P1-P5, P7 margins with worked numbers."""

import math

import numpy as np
import pytest

from mission.clearance import clearance_m, segment_clearance_m
from mission.config import load_mission_config
from mission.frames import CloudPose, view_offset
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


def test_p7_axis_margins_and_the_capture_margins(camera):
    # square-on at 5.5 m, a cell 0.4 m narrower and 0.2 m lower than the footprint:
    # 0.2 m of image margin across, 0.1 m up, and P7 the smaller
    pos = np.array([[0.0, 5.5, 0.0]])
    yaw = C.yaw_facing(pos, np.zeros((1, 3)))
    normal = np.array([0.0, 1.0, 0.0])
    w, h = camera.footprint_m(5.5)
    hw, hh = w / 2 - 0.2, h / 2 - 0.1
    corners = np.array([[[-hw, 0, -hh], [hw, 0, -hh], [hw, 0, hh], [-hw, 0, hh]]])
    across, up = C.p7_axis_margins(pos, yaw, corners, normal, camera)
    assert (across[0], up[0]) == pytest.approx((0.2, 0.1))
    assert C.p7_cell_margin(pos, yaw, corners, normal, camera)[0] == pytest.approx(0.1)
    # the margins are what a shift spends: 0.15 m along the wall leaves 0.05 m across;
    # 0.2 m toward the wall shrinks the footprint by tan(hfov / 2) * 0.2 each side
    along = C.p7_axis_margins(pos + [0.15, 0, 0], yaw, corners, normal, camera)[0]
    assert along[0] == pytest.approx(0.05)
    th, tv = math.tan(camera.hfov_rad / 2), math.tan(camera.vfov_rad / 2)
    closer = C.p7_axis_margins(pos - [0, 0.2, 0], yaw, corners, normal, camera)
    assert (closer[0][0], closer[1][0]) == pytest.approx((0.2 - 0.2 * th, 0.1 - 0.2 * tv))
    # depth: the least of the footprint's (0.1 / tv), the focus margin (P4 2.0 m) and
    # the resolution's (P3 0.0002 of a 0.001 m/px worst GSD at 5.5 m: 1.1 m away)
    margins = {"P1": np.array([0.3]), "P3": np.array([0.0002]), "P4": np.array([2.0])}
    m = C.capture_axis_margins_m(across, up, margins, np.array([5.5]), 0.2, 0.0012, camera)
    assert m[0] == pytest.approx([0.2, 0.1, min(0.1 / tv, 2.0, 1.1), 0.5])


def test_the_flight_clients_offset_axes_are_the_projections():
    # mission.frames.view_offset (what fly-mission measures) and project (what the
    # planner's margins are in) agree: moving the camera by an offset moves every point
    # by minus that offset in the image axes, level and pitched
    pos, e, point = np.array([[1.0, 2.0, 3.0]]), np.array([0.07, -0.11, 0.05]), [[2.0, -3.0, 4.5]]
    for pitch in (0.0, 0.3):
        yaw, tilt = np.array([-1.2]), np.array([pitch])
        before = C.project(pos, yaw, np.array(point), np.array([0, 1.0, 0]), tilt)
        after = C.project(pos + e, yaw, np.array(point), np.array([0, 1.0, 0]), tilt)
        o = view_offset(CloudPose(1.0, 2.0, 3.0, -1.2), CloudPose(*(pos + e)[0], 0.0), pitch)
        assert (after.a * after.depth_m)[0] == pytest.approx((before.a * before.depth_m)[0]
                                                             - o.right_m)
        assert (after.b * after.depth_m)[0] == pytest.approx((before.b * before.depth_m)[0]
                                                             - o.up_m)
        assert after.depth_m[0] == pytest.approx(before.depth_m[0] - o.forward_m)
