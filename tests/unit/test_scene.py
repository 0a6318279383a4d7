"""scenes/church.py: the demo church is where its documentation says it is."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from scenes.church import (
    Label,
    SceneFiles,
    SceneSpec,
    SceneSpecError,
    ensure_scene,
    generate_scene,
    write_scene,
)

REPO = Path(__file__).resolve().parents[2]
COARSE = {"spacing_m": 0.15, "glass_spacing_m": 0.05}
"""Coarser sampling keeps the tests fast; the geometry is the same."""


@pytest.fixture(scope="module")
def scene():
    return generate_scene(SceneSpec(seed=7, **COARSE))


@pytest.fixture(scope="module")
def default_scene():
    return generate_scene(SceneSpec(seed=7))


def test_same_seed_gives_identical_arrays():
    a, b = generate_scene(SceneSpec(seed=3, **COARSE)), generate_scene(SceneSpec(seed=3, **COARSE))
    for name in ("points", "colors", "labels", "texture"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_different_seed_gives_different_points(scene):
    other = generate_scene(SceneSpec(seed=8, **COARSE))
    assert other.points.shape != scene.points.shape or not np.array_equal(
        other.points, scene.points
    )
    assert not np.array_equal(other.texture, scene.texture)


def test_default_scene_size_and_densities(default_scene):
    n = len(default_scene.points)
    assert 500_000 <= n <= 1_000_000
    labels = default_scene.labels
    # floor: 24 m x 12 m at 400 /m^2, less what pillars and pews hide
    assert 0.75 * 288 * 400 < np.count_nonzero(labels == Label.FLOOR) < 288 * 400
    # glass: two 3 m x 9 m windows, ~92 % of each rectangle under the arch, 2500 /m^2
    glass = np.count_nonzero(labels == Label.GLASS)
    assert glass == pytest.approx(2 * 27 * 0.92 * 2500, rel=0.02)
    assert default_scene.points.dtype == np.float64 and default_scene.labels.dtype == np.int8
    assert default_scene.colors.min() >= 0.0 and default_scene.colors.max() <= 1.0


def test_window_box_holds_the_glass_and_no_obstacle(scene):
    inside = scene.window_box.contains(scene.points)
    glass = scene.labels == Label.GLASS
    assert glass.any() and inside[glass].all()
    for label in (
        Label.WALL,
        Label.FLOOR,
        Label.CEILING,
        Label.PILLAR,
        Label.PEW,
        Label.CHANDELIER,
    ):
        assert not inside[scene.labels == label].any(), label.name


def test_glass_lies_on_its_plane_inside_the_windows(scene):
    g = scene.points[scene.labels == Label.GLASS]
    sigma = scene.spec.noise_m
    assert np.abs(g[:, 1] - (-0.30)).max() < 6 * sigma
    assert np.std(g[:, 1]) == pytest.approx(sigma, rel=0.1)
    in_rect = np.zeros(len(g), bool)
    in_shape = np.zeros(len(g), bool)
    for (x0, x1), w in zip(((8.0, 11.0), (13.0, 16.0)), scene.windows, strict=True):
        in_rect |= (g[:, 0] >= x0) & (g[:, 0] <= x1) & (g[:, 2] >= 2.5) & (g[:, 2] <= 11.5)
        in_shape |= w.contains(g[:, 0], g[:, 2])
    assert in_rect.all() and in_shape.all()
    # both windows are populated
    assert np.count_nonzero(g[:, 0] < 12.0) == pytest.approx(len(g) / 2, rel=0.05)


def test_wall_has_holes_and_reveals_close_them(scene):
    wall = scene.points[scene.labels == Label.WALL]
    near_y0 = np.abs(wall[:, 1]) < 0.1
    in_window = np.zeros(len(wall), bool)
    for w in scene.windows:
        in_window |= w.contains(wall[:, 0], wall[:, 2])
    assert not (near_y0 & in_window).any()
    rev = scene.points[scene.labels == Label.REVEAL]
    assert rev[:, 1].min() > -0.30 - 0.1 and rev[:, 1].max() < 0.1
    assert np.ptp(rev[:, 1]) > 0.25  # spans the recess depth


def test_pillars_are_where_documented(scene):
    p = scene.points[scene.labels == Label.PILLAR]
    r = np.min([np.hypot(p[:, 0] - x, p[:, 1] - 3.0) for x in (6.0, 12.0, 18.0)], axis=0)
    assert np.abs(r - 0.40).max() < 6 * scene.spec.noise_m
    assert p[:, 2].min() > -0.1 and p[:, 2].max() < 14.1
    for x in (6.0, 12.0, 18.0):  # each pillar is sampled
        assert np.count_nonzero(np.abs(p[:, 0] - x) < 0.5) > 100


def test_chandelier_hangs_from_the_ceiling(scene):
    c = scene.points[scene.labels == Label.CHANDELIER]
    horizontal = np.hypot(c[:, 0] - 14.5, c[:, 1] - 5.5)
    assert horizontal.max() < 0.8 + 0.04 + 0.1
    off_spokes = (np.abs(c[:, 0] - 14.5) > 0.1) & (np.abs(c[:, 1] - 5.5) > 0.1)
    ring = c[off_spokes]
    assert np.abs(ring[:, 2] - 7.5).max() < 0.1
    assert np.abs(np.hypot(ring[:, 0] - 14.5, ring[:, 1] - 5.5) - 0.8).max() < 0.1
    chain = c[horizontal < 0.05]
    assert chain[:, 2].max() > 13.8 and chain[:, 2].min() < 7.6


def test_pews_stand_on_the_floor_clear_of_the_aisle(scene):
    p = scene.points[scene.labels == Label.PEW]
    assert p[:, 2].max() < 0.9 + 0.1 and p[:, 1].min() > 6.0 - 0.1 and p[:, 1].max() < 11.1
    assert not ((p[:, 0] > 11.1) & (p[:, 0] < 12.9)).any()


def test_start_is_clear(default_scene):
    dist, _ = cKDTree(default_scene.points).query(np.array(default_scene.start_m))
    assert default_scene.start_m == (12.0, 9.5, 1.5)
    assert dist >= 0.5


def test_glass_colours_come_from_the_documented_texture_pixel(scene):
    glass = scene.labels == Label.GLASS
    g, colors = scene.points[glass], scene.colors[glass]
    h, w = scene.texture.shape[:2]
    win = scene.windows[1]
    on = g[:, 0] > 12.0
    col = ((g[on, 0] - win.x_min_m) / (win.x_max_m - win.x_min_m) * w).astype(int)
    row = ((win.z_max_m - g[on, 2]) / (win.z_max_m - win.z_min_m) * h).astype(int)
    expected = scene.texture[np.clip(row, 0, h - 1), np.clip(col, 0, w - 1)] / 255.0
    assert np.allclose(colors[on], expected)
    assert len(np.unique(scene.texture.reshape(-1, 3), axis=0)) > 50  # many panes


def test_bad_spec_is_refused():
    with pytest.raises(SceneSpecError, match="spacing"):
        SceneSpec(spacing_m=-1.0)
    with pytest.raises(SceneSpecError, match="noise"):
        SceneSpec(noise_m=float("nan"))


def test_write_scene_round_trip(scene, tmp_path):
    import open3d as o3d

    files = write_scene(scene, tmp_path / "scene")
    assert files == SceneFiles.in_dir(tmp_path / "scene")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene"]  # no temp dir left
    cloud = o3d.io.read_point_cloud(str(files.cloud_ply))
    assert len(cloud.points) == len(scene.points) and cloud.has_colors()
    assert np.allclose(np.asarray(cloud.points), scene.points)
    assert np.array_equal(np.load(files.labels_npy), scene.labels)
    meta = json.loads(files.scene_json.read_text())
    assert meta["window_box"] == {
        "min_m": [7.8, -0.45, 2.3],
        "max_m": [16.2, -0.15, 11.7],
        "yaw_rad": 0.0,
    }
    assert meta["point_count"] == len(scene.points) and meta["seed"] == 7
    assert meta["start_m"] == [12.0, 9.5, 1.5] and len(meta["obstacles"]["pillars"]) == 3
    image = cv2.imread(str(files.texture_png), cv2.IMREAD_COLOR)
    assert np.array_equal(image[..., ::-1], scene.texture)


def test_ensure_scene_generates_once(tmp_path):
    spec = SceneSpec(seed=1, spacing_m=0.5, glass_spacing_m=0.2)
    files = ensure_scene(tmp_path / "s", spec)
    stamp = files.cloud_ply.stat().st_mtime_ns
    again = ensure_scene(tmp_path / "s", SceneSpec(seed=2, spacing_m=0.5, glass_spacing_m=0.2))
    assert again == files and files.cloud_ply.stat().st_mtime_ns == stamp


def _cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run(
        [sys.executable, "-m", "scenes.church", *args],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_cli_writes_the_files(tmp_path):
    out = tmp_path / "scene"
    result = _cli("--out", str(out), "--seed", "5", "--spacing", "0.3")
    assert result.returncode == 0, result.stderr
    assert str(out / "church.ply") in result.stdout and len(result.stdout.splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == [
        "church.ply",
        "labels.npy",
        "scene.json",
        "window_texture.png",
    ]
    assert json.loads((out / "scene.json").read_text())["seed"] == 5


@pytest.mark.parametrize("args", [("--spacing", "-1"), ("--noise", "abc"), ()])
def test_cli_bad_arguments_give_one_line_and_exit_2(tmp_path, args):
    extra = ("--out", str(tmp_path / "scene")) if args else ()
    result = _cli(*extra, *args)
    assert result.returncode == 2
    assert result.stderr.startswith("scenes.church: error: ")
    assert len(result.stderr.splitlines()) == 1 and "Traceback" not in result.stderr
    assert not (tmp_path / "scene").exists()


def test_cli_help_ends_with_an_example():
    result = _cli("--help")
    assert result.returncode == 0
    assert result.stdout.strip().splitlines()[-1].startswith("example: python -m scenes.church")
