"""The demo mission file must describe the scene that scenes/church.py generates."""

from pathlib import Path

import pytest

from mission.config import load_mission_config
from scenes.church import SceneSpec

REPO = Path(__file__).resolve().parents[2]


def test_demo_box_and_start_match_the_generated_scene():
    config = load_mission_config(REPO / "configs" / "demo.yaml")
    spec = SceneSpec(seed=config.cloud.demo_scene_seed)
    assert config.box.min_m == pytest.approx(spec.window_box_min_m)
    assert config.box.max_m == pytest.approx(spec.window_box_max_m)
    assert config.box.yaw_rad == pytest.approx(spec.window_box_yaw_rad)
    assert config.planner.start_m == pytest.approx(spec.start_m)
    assert config.cloud_path.name == "church.ply"


def test_demo_camera_gives_thesis_like_footprint():
    """30 deg horizontal FOV at 5.5 m: a footprint about 2.95 m x 2.21 m (4:3)."""
    config = load_mission_config(REPO / "configs" / "demo.yaml")
    width_m, height_m = config.camera.footprint_m(config.planner.desired_distance_m)
    assert width_m == pytest.approx(2 * 5.5 * 0.267949, rel=1e-4)
    assert height_m == pytest.approx(width_m * 0.75, rel=1e-3)
    assert config.camera.gsd_m(5.5) < config.planner.max_gsd_m
