"""Camera pitch: a level camera plans exactly as before; a gimbal's views are checked on
their actual (tilted) frustum by the same constraint functions."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from mission.config import Camera, load_camera
from planner import constraints as C
from planner.cli import main
from planner.plane import Plane
from planner.verify import footprint_corners, image_footprints
from tests.numbers import assert_same_numbers

DATA = Path(__file__).resolve().parents[1] / "data"
CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _demo_config_without_hover_margin(tmp_path: Path) -> Path:
    """The demo mission with ``expected_hover_error_m`` no larger than the settle error
    and no ``hover_margin_m``: main daa9034 planned its robustness for
    ``settle_position_m`` alone, so only with this does the comparison below isolate
    what pitch changed."""
    configs = tmp_path / "configs"
    shutil.copytree(CONFIGS, configs)
    for name, key, value in (("vehicle.yaml", "expected_hover_error_m", "0.1"),
                             ("planner.yaml", "hover_margin_m", "0.0")):
        path = configs / name
        text, count = re.subn(rf"(?m)^{key}:.*$", f"{key}: {value}", path.read_text())
        assert count == 1, f"{name} has no {key} line"
        path.write_text(text)
    return configs / "demo.yaml"


def test_level_camera_plans_the_demo_exactly_as_main_did(tmp_path: Path) -> None:
    """gimbal_pitch_min = max = 0 (configs/camera.yaml): main daa9034's demo plan, pose by
    pose, and its path.csv's columns byte for byte (tests/data, written before pitch and
    the tolerance column existed)."""
    out = tmp_path / "plan"
    config = _demo_config_without_hover_margin(tmp_path)
    assert main(["--config", str(config), "--out", str(out)]) == 0
    header, *rows = (out / "path.csv").read_text().splitlines()
    assert header == ("x,y,z,yaw,hold_s,capture,tolerance_m,margin_along_m,margin_up_m,"
                      "margin_depth_m,margin_clear_m")  # no pitch column
    six = "\n".join(",".join(r.split(",")[:6]) for r in [header, *rows]) + "\n"
    assert six == (DATA / "demo_main_path.csv").read_text()
    want = json.loads((DATA / "demo_main_plan.json").read_text())
    got = json.loads((out / "plan.json").read_text())
    keys = ("cell", "position_m", "yaw_rad", "distance_m", "view_centre_uv_m", "view_half_m",
            "cost")
    assert_same_numbers([{k: p[k] for k in keys} for p in got["poses"]], want["poses"], "poses")
    assert all(p["pitch_rad"] == 0.0 for p in got["poses"])
    assert_same_numbers(got["fixes"], want["fixes"], "fixes")
    assert_same_numbers(got["rejected"], want["rejected"], "rejected")
    assert got["tour"]["order"] == want["tour_order"]
    # the verification's own sample may change (i12: 30 k points), not the plan's images
    assert got["verification"]["coverage"] == pytest.approx(want["coverage"], abs=1e-3)


def test_pitched_projection_matches_a_rotated_camera() -> None:
    """A camera pitched up 30 deg sees a point straight along its axis at the centre, and
    one at 30 deg above the horizon at image y 0; the level camera sees it at tan 30."""
    pos = np.zeros((2, 3))
    yaw = np.array([0.0, 0.0])
    pitch = np.array([math.radians(30), 0.0])
    point = np.array([[math.cos(math.radians(30)), 0, math.sin(math.radians(30))]] * 2) * 5
    proj = C.project(pos, yaw, point, np.array([-1.0, 0, 0]), pitch)
    assert proj.a == pytest.approx([0, 0], abs=1e-12)
    assert proj.b == pytest.approx([0, math.tan(math.radians(30))], abs=1e-12)
    assert proj.depth_m == pytest.approx([5, 5 * math.cos(math.radians(30))])
    forward, right, up = C.camera_axes(yaw, pitch)
    assert np.einsum("ij,ij->i", forward, up) == pytest.approx([0, 0], abs=1e-12)
    assert np.cross(right, forward) == pytest.approx(up)


def _plane(normal, u, v) -> Plane:
    return Plane(np.zeros(3), np.array(normal, float), np.array(u, float),
                 np.array(v, float), np.zeros(0, np.int64), np.zeros((0, 2)), 0.0, 0)


WALL = ((0.0, 1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
"""The wall y = 0 seen from +y: u = -x (a viewer's right), v = +z."""
CEILING = ((0.0, 0.0, -1.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
"""A ceiling z = 0 seen from below: v = +y (the planner's rule), u = v x n = -x."""


def _gimbal(lo_deg: float, hi_deg: float) -> Camera:
    cam = load_camera(CONFIGS / "camera.yaml")
    return dataclasses.replace(cam, gimbal_pitch_min_rad=math.radians(lo_deg),
                               gimbal_pitch_max_rad=math.radians(hi_deg))


def test_aim_looks_down_at_a_low_target_and_up_at_a_ceiling() -> None:
    wall = _plane(*WALL)
    pos = np.array([[0.0, 5.0, 3.0], [0.0, 5.0, 3.0]])
    target = np.array([[0.0, 0.0, 3.0 - 5.0 * math.tan(math.radians(20))], [0, 0, 3.0]])
    yaw, pitch, wanted = C.aim(pos, target, wall, _gimbal(-90, 30))
    assert np.degrees(yaw) == pytest.approx([-90, -90])
    assert np.degrees(pitch) == pytest.approx([-20, 0])
    level = C.aim(pos, target, wall, _gimbal(0, 0))
    assert (level[1] == 0).all() and np.degrees(level[2]) == pytest.approx([-20, 0])
    clipped = C.aim(pos, target, wall, _gimbal(-10, 30))
    assert np.degrees(clipped[1]) == pytest.approx([-10, 0])
    ceiling = _plane(*CEILING)
    up = C.aim(np.array([[0.3, 0.2, -5.0]]), np.zeros((1, 3)), ceiling, _gimbal(-90, 90))
    assert math.degrees(up[0][0]) == pytest.approx(math.degrees(C.plane_yaw(ceiling)))
    assert math.degrees(up[1][0]) == pytest.approx(90 - math.degrees(math.atan(0.2 / 5)))
    # the image's x axis runs along the ceiling's u: footprints stay axis-aligned
    right = C.camera_axes(up[0], up[1])[1][0]
    assert abs(right @ ceiling.u) == pytest.approx(1.0)


def test_pitched_footprint_is_a_trapezoid_and_the_rectangle_lies_inside() -> None:
    """A camera 5 m from the wall pitched up 20 deg: the image's bottom edge meets the
    wall at 5 tan(20 - vfov/2) m above it, the top at 5 tan(20 + vfov/2), and the top
    edge is wider (farther); the inner rectangle spans the bottom edge's width."""
    cam = _gimbal(-90, 30)
    wall = _plane(*WALL)
    pos, yaw, pitch = np.array([[0.0, 5.0, 0.0]]), np.array([-math.pi / 2]), np.radians([20])
    quad = footprint_corners(wall, pos, yaw, cam.hfov_rad, cam.vfov_rad, pitch)[0]
    half_v = cam.vfov_rad / 2
    bottom, top = (5 * math.tan(math.radians(20) + s * half_v) for s in (-1, 1))
    assert quad[:, 1] == pytest.approx([bottom, bottom, top, top])
    width_bottom = abs(quad[1, 0] - quad[0, 0])
    assert abs(quad[2, 0] - quad[3, 0]) > width_bottom * 1.1
    rect = image_footprints(wall, pos, yaw, cam.hfov_rad, cam.vfov_rad, pitch)[0]
    assert rect[2] - rect[0] == pytest.approx(width_bottom)
    assert (rect[1], rect[3]) == pytest.approx((bottom, top))
