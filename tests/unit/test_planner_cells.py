"""Stage 2: cells of a known wall: count, overlap by construction, holes."""

import numpy as np

from mission.config import load_mission_config
from planner.cells import decompose, on_edge, sample_plane
from planner.plane import fit_plane
from tests.scenes import wall_config, wall_scene


def _setup(tmp_path, scene):
    config = load_mission_config(wall_config(tmp_path, scene))
    plane = fit_plane(scene.points, config.box, config.planner, np.random.default_rng(0))
    samples = sample_plane(plane, config.planner.voxel_size_m)
    return config, plane, samples


def test_known_cells(tmp_path):
    scene = wall_scene(seed=3)
    config, plane, samples = _setup(tmp_path, scene)
    cells = decompose(plane, samples, config.camera, config.planner)
    w, h = config.camera.footprint_m(config.planner.desired_distance_m)
    # 8 m x 6 m, footprint 2.95 x 2.21 stepping 70 %: 4 columns, 4 rows
    assert len(cells) == 16
    steps = np.diff(np.unique(cells.centre_uv_m[:, 0].round(6)))
    assert np.allclose(steps, w * 0.7)
    overlap = 1 - steps / w
    assert (overlap >= config.planner.overlap_x - 1e-5).all()
    # tiles partition the region: every inlier in exactly one tile
    uv = plane.uv_m
    inside = ((uv[:, None, :] >= cells.tile_lo_m[None] - 1e-9)
              & (uv[:, None, :] <= cells.tile_hi_m[None] + 1e-9)).all(axis=2)
    assert inside.any(axis=1).all()
    assert cells.inliers.sum() == len(uv)


def test_hole_drops_cells(tmp_path):
    scene = wall_scene(seed=3, width_m=14.0)
    keep = ~((scene.points[:, 0] > 4.5) & (scene.points[:, 0] < 9.5)
             & (np.abs(scene.points[:, 1]) < 0.05) & (scene.points[:, 2] > 0.95))
    holed = type(scene)(scene.points[keep], 14.0, 6.0, 10.0, None)
    config, plane, samples = _setup(tmp_path, holed)
    cells = decompose(plane, samples, config.camera, config.planner)
    full = decompose(*_setup(tmp_path / "full", scene)[1:], config.camera, config.planner)
    assert len(cells) < len(full)
    assert on_edge(samples, plane.uv_m).mean() < 0.2
