"""Any plane orientation: a painted ceiling 9 m up is planned with the camera pitched up,
a floor mosaic looking down; a level camera, or a gimbal that cannot pitch far enough,
is refused with one line naming the limit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from planner.cli import main
from tests.scenes import wall_scene, write_config, write_ply

GIMBAL = {"gimbal_pitch_min_deg": -90.0, "gimbal_pitch_max_deg": 90.0}


def _ceiling(folder: Path, camera: dict) -> Path:
    """The wall scene turned so its wall (8 x 6 m) is the ceiling z = 9 of a 9 m high
    room (x, y, z) -> (x, z, 9 - y); the rest becomes the floor and two walls."""
    scene = wall_scene(seed=3, depth_m=9.0)
    p = scene.points
    points = np.column_stack([p[:, 0], p[:, 2], 9.0 - p[:, 1]])
    folder.mkdir(parents=True, exist_ok=True)
    cloud = write_ply(folder / "ceiling.ply", points)
    return write_config(folder, cloud, (-0.2, 0.9, 8.9), (8.2, 7.1, 9.1), camera=camera,
                        planner={"start_m": [4.0, 4.0, 2.0], "clearance_m": 0.6})


def _floor(folder: Path, camera: dict) -> Path:
    """The wall scene turned so its wall is a floor mosaic z = 0 under a 9 m room:
    (x, y, z) -> (x, z, y)."""
    p = wall_scene(seed=3, depth_m=9.0).points
    folder.mkdir(parents=True, exist_ok=True)
    cloud = write_ply(folder / "floor.ply", np.column_stack([p[:, 0], p[:, 2], p[:, 1]]))
    return write_config(folder, cloud, (-0.2, 0.9, -0.1), (8.2, 7.1, 0.1), camera=camera,
                        planner={"start_m": [4.0, 4.0, 7.0], "clearance_m": 0.6})


def test_floor_planned_looking_down(tmp_path: Path) -> None:
    out = tmp_path / "plan"
    assert main(["--config", str(_floor(tmp_path / "f", GIMBAL)), "--out", str(out)]) == 0
    doc = json.loads((out / "plan.json").read_text())
    assert doc["verification"]["passed"] and doc["verification"]["coverage"] >= 0.995
    assert max(np.degrees(p["pitch_rad"]) for p in doc["poses"]) < -60


def test_a_level_camera_cannot_face_the_floor(tmp_path: Path, capsys) -> None:
    out = tmp_path / "plan"
    assert main(["--config", str(_floor(tmp_path / "f", {})), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "gimbal_pitch_min_deg' = 0 cannot face the plane" in err and "\n" not in err
    assert "needs pitch -90 deg" in err and not out.exists()


def test_ceiling_planned_looking_up(tmp_path: Path) -> None:
    out = tmp_path / "plan"
    assert main(["--config", str(_ceiling(tmp_path / "c", GIMBAL)), "--out", str(out)]) == 0
    doc = json.loads((out / "plan.json").read_text())
    assert doc["verification"]["passed"] and doc["verification"]["coverage"] >= 0.995
    pitch = np.array([p["pitch_rad"] for p in doc["poses"]])
    assert np.degrees(pitch).min() > 60, "every image looks up at the ceiling"
    heights = np.array([p["position_m"][2] for p in doc["poses"]])
    assert heights.max() < 9.0 - 3.5, "from below, at least min_distance_m away"


@pytest.mark.parametrize(("camera", "key"), [({}, "gimbal_pitch_max_deg' = 0"),
                                              ({**GIMBAL, "gimbal_pitch_max_deg": 30.0},
                                               "gimbal_pitch_max_deg' = 30")])
def test_a_gimbal_that_cannot_face_the_ceiling_is_refused(tmp_path: Path, capsys,
                                                          camera: dict, key: str) -> None:
    out = tmp_path / "plan"
    assert main(["--config", str(_ceiling(tmp_path / "c", camera)), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and key in err and "needs pitch 90 deg" in err
    assert not out.exists()


def test_demo_church_ceiling_planned_looking_up(tmp_path: Path) -> None:
    """configs/church_ceiling.yaml: the nave's ceiling, 14 m up, above the chandelier."""
    config = Path(__file__).resolve().parents[2] / "configs" / "church_ceiling.yaml"
    out = tmp_path / "plan"
    assert main(["--config", str(config), "--out", str(out)]) == 0
    doc = json.loads((out / "plan.json").read_text())
    assert doc["verification"]["passed"] and doc["verification"]["coverage"] >= 0.995
    assert not doc["rejected"]
    assert min(np.degrees(p["pitch_rad"]) for p in doc["poses"]) > 60
