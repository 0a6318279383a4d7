"""Photographs and mosaic of a real dry run: fly a small mission in front of the demo
church's first window, render what the camera saw, stitch it, and check the mosaic against
the window's true texture; then take one photograph away and find the hole it leaves."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imaging.mosaic_file import read_mosaic
from imaging.truth import evaluate_dir
from mission.config import load_mission_config
from scenes.church import SceneSpec, ensure_scene

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 150

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "configs" / "demo.yaml"
Y_M = 5.87  # 6.17 m in front of the glass
SHOTS = [(10.3, 5.0), (8.7, 5.0), (8.7, 6.7), (10.3, 6.7)]  # (x, z): a 2 x 2 block
SCALE = "0.2"  # 800 x 600 px photographs: 3.8 mm/px on the glass
GSD_M = 0.004


def _run(*cmd: str, timeout_s: float = 100) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *cmd], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout_s)


def _plan_json(path: Path) -> None:
    plan = {
        "plane": {"origin_m": [9.5, -0.3, 5.85], "u": [-1.0, 0.0, 0.0], "v": [0.0, 0.0, 1.0]},
        "inputs": {"box": {"min_m": [7.8, -0.45, 3.9], "max_m": [11.2, -0.15, 7.8],
                           "yaw_rad": 0.0},
                   "planner": {"max_gsd_m": GSD_M}},
        "cells": [{"tile_uv_m": [[-1.4, -1.7], [1.4, 1.7]]}],
    }
    path.write_text(json.dumps(plan))


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dry run of the four shots, rendered."""
    config = load_mission_config(DEMO)
    ensure_scene(config.cloud_path.parent, SceneSpec(seed=config.cloud.demo_scene_seed))
    base = tmp_path_factory.mktemp("imaging")
    rows = ["x,y,z,yaw,hold_s,capture", f"9.5,{Y_M},3.0,-1.570796,0,0"]
    rows += [f"{x},{Y_M},{z},-1.570796,1.0,1" for x, z in SHOTS]
    rows += [f"9.5,{Y_M},3.0,-1.570796,0,0"]
    (base / "path.csv").write_text("\n".join(rows) + "\n")
    _plan_json(base / "plan.json")
    # An ideal vehicle (--ideal): this tests rendering and registration against known
    # overlaps; with PX4-like hover the logged poses (the estimate) are 0.3 m off the true
    # ones and some photographs were placed by pose, not by features (docs/simulator.md).
    done = _run("link.cli", str(base / "path.csv"), "--config", str(DEMO), "--dry-run",
                "--speedup", "20", "--log-dir", str(base / "flight"), "--sim-arg=--ideal")
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    done = _run("imaging.render_cli", str(base / "flight"), "--config", str(DEMO),
                "--scale", SCALE)
    assert done.returncode == 0, done.stderr
    return base


def _stitch(base: Path, images: Path, out: Path, *extra: str) -> dict:
    done = _run("imaging.stitch_cli", str(images), "--plan", str(base / "plan.json"),
                "--flight", str(base / "flight" / "flight.jsonl"), "-o", str(out), *extra)
    assert done.returncode == 0, done.stderr
    return json.loads((out / "mosaic.json").read_text())


def test_rendered_photographs_carry_exif_and_the_true_pose(flight: Path):
    images = sorted((flight / "flight" / "images").glob("IMG_*.jpg"))
    assert len(images) == len(SHOTS)
    from imaging.exif import read_optics

    optics = read_optics(images[0])
    assert optics.focal_length_m == pytest.approx(0.02463, rel=1e-3)
    assert optics.width_px == 800
    side = json.loads(images[0].with_suffix(".json").read_text())
    assert side["true_pose"]["x_m"] == pytest.approx(SHOTS[0][0], abs=0.2)
    # the demo is georeferenced: EXIF GPS of the true pose, as mission/georef.py puts it
    from imaging.exif import read_gps
    from mission.georef import georef_of

    config = load_mission_config(DEMO)
    georef = georef_of(config.georef, "demo")
    for image in images:
        pose = json.loads(image.with_suffix(".json").read_text())["true_pose"]
        want = georef.to_wgs84(np.array([[pose["x_m"], pose["y_m"], pose["z_m"]]]))[0]
        gps = read_gps(image)
        assert gps is not None and not gps.ellipsoidal  # demo.yaml: altitude_datum amsl
        assert abs(gps.lla[0] - want[0]) < 1e-6 and abs(gps.lla[1] - want[1]) < 1e-6
        assert gps.lla[2] == pytest.approx(want[2], abs=1e-3)
        bearing = float(georef.bearing_rad(pose["yaw_rad"]))
        assert np.cos(gps.bearing_rad - bearing) == pytest.approx(1.0, abs=1e-8)


def test_mosaic_matches_the_true_texture(flight: Path):
    out = flight / "mosaic"
    report = _stitch(flight, flight / "flight" / "images", out)
    assert report["mode"] == "poses+features"
    assert len(report["images_used"]) == len(SHOTS) and not report["images_rejected"]
    assert all(i["placed_by"] == "features" for i in report["images_used"])
    assert report["coverage"]["share_of_area_to_cover"] == pytest.approx(1.0)
    truth = evaluate_dir(out, load_mission_config(DEMO).cloud_path.parent, tile_px=64)
    assert truth["tiles"] >= 20
    assert truth["error_px"]["median"] <= 1.0
    assert truth["error_px"]["max"] <= 3.0
    assert truth["ssim"] > 0.8


def test_the_tiff_mosaic_is_the_png_mosaic(flight: Path):
    # the format a large mosaic gets, forced here on the small one; the truth reads it
    tiff = _stitch(flight, flight / "flight" / "images", flight / "mosaic_tif",
                   "--format", "tiff")
    png = _stitch(flight, flight / "flight" / "images", flight / "mosaic_png")
    assert (tiff["image_file"], png["image_file"]) == ("mosaic.tif", "mosaic.png")
    assert not (flight / "mosaic_tif" / "mosaic.png").exists()
    image = read_mosaic(flight / "mosaic_tif" / "mosaic.tif")
    assert image.shape == (tiff["size_px"][1], tiff["size_px"][0], 3)
    assert np.array_equal(image, read_mosaic(flight / "mosaic_png" / "mosaic.png"))
    truth = evaluate_dir(flight / "mosaic_tif", load_mission_config(DEMO).cloud_path.parent,
                         tile_px=64)
    assert truth["error_px"]["median"] <= 1.0 and truth["ssim"] > 0.8


def test_a_missing_photograph_leaves_a_reported_hole(flight: Path):
    images = flight / "fewer"
    shutil.copytree(flight / "flight" / "images", images)
    for name in ("IMG_0002.jpg", "IMG_0002.json"):  # the top-left shot (x 8.7, z 6.7)
        (images / name).unlink()
    report = _stitch(flight, images, flight / "mosaic_fewer")
    assert len(report["images_used"]) == len(SHOTS) - 1
    holes = report["coverage"]["holes"]
    assert report["coverage"]["share_of_area_to_cover"] < 0.97
    assert len(holes) == 1
    x, _, z = holes[0]["centre_cloud_m"]
    assert 8.0 < x < 9.5 and 6.2 < z < 8.0  # where the missing photograph looked
    assert np.isfinite(holes[0]["area"]) and holes[0]["area"] > 0.05
