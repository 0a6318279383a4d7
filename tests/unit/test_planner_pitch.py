"""Camera pitch: a level camera plans exactly as before; a gimbal's views are checked on
their actual (tilted) frustum by the same constraint functions."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from planner import constraints as C
from planner.cli import main

DATA = Path(__file__).resolve().parents[1] / "data"
CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_level_camera_plans_the_demo_exactly_as_main_did(tmp_path: Path) -> None:
    """gimbal_pitch_min = max = 0 (configs/camera.yaml): main daa9034's demo plan, pose by
    pose, and its path.csv byte for byte (tests/data, written before pitch existed)."""
    out = tmp_path / "plan"
    assert main(["--config", str(CONFIGS / "demo.yaml"), "--out", str(out)]) == 0
    assert (out / "path.csv").read_text() == (DATA / "demo_main_path.csv").read_text()
    want = json.loads((DATA / "demo_main_plan.json").read_text())
    got = json.loads((out / "plan.json").read_text())
    keys = ("cell", "position_m", "yaw_rad", "distance_m", "view_centre_uv_m", "view_half_m",
            "cost")
    assert [{k: p[k] for k in keys} for p in got["poses"]] == want["poses"]
    assert all(p["pitch_rad"] == 0.0 for p in got["poses"])
    assert got["fixes"] == want["fixes"] and got["rejected"] == want["rejected"]
    assert got["tour"]["order"] == want["tour_order"]
    assert got["verification"]["coverage"] == pytest.approx(want["coverage"], abs=1e-12)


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
