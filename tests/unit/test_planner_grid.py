"""The occupancy grid, its free space and the line-of-sight and ray tests."""

import numpy as np

from mission.clearance import clearance_index, clearance_m
from planner.grid import build_grid, rays_blocked, segments_clear
from tests.scenes import recess_scene


def _column_grid():
    rng = np.random.default_rng(0)
    a = rng.random(4000) * 2 * np.pi
    z = rng.random(4000) * 4
    pts = np.column_stack([0.3 * np.cos(a), 0.3 * np.sin(a), z])  # a pillar at the origin
    box = np.array([[-3, -3, 0], [3, 3, 4.0]])
    pts = np.vstack([pts, box])  # two corner points give the bounds
    grid = build_grid(pts, np.zeros(0, dtype=int), 0.1, 0.5, np.array([-2.5, -2.5, 0.5]),
                      np.array([2.5, 2.5, 3.5]), np.array([-2.5, -2.5, 0.5]),
                      np.array([2.5, 2.5, 3.5]))
    return pts, grid


def test_free_space_keeps_clearance():
    pts, grid = _column_grid()
    free = np.argwhere(grid.free)
    centres = grid.centre_of(free)
    assert clearance_m(pts, centres).min() >= 0.5
    assert not grid.lookup(grid.free, np.array([[0.6, 0, 2.0]]), outside=False)[0]


def test_segments_and_rays():
    pts, grid = _column_grid()
    exact = clearance_index(pts, np.array([-2.5, -2.5, 0.5]), np.array([2.5, 2.5, 3.5]), 1.0)
    a = np.array([[-2.0, 0, 2.0], [-2.0, 1.5, 2.0]])
    b = np.array([[2.0, 0, 2.0], [2.0, 1.5, 2.0]])
    assert segments_clear(grid, exact, a, b).tolist() == [False, True]
    assert rays_blocked(grid, a, b, 0.05, 0.015).tolist() == [True, False]


def _recess_grid(with_surround: bool):
    from mission.config import OrientedBox
    from planner.cells import sample_plane
    from planner.constraints import occlusion_surround
    from planner.plane import fit_plane

    scene = recess_scene(seed=2)
    d, w, h = scene.depth_m, scene.width_m, scene.height_m

    class Params:
        ransac_distance_m = 0.04
        min_plane_inliers = 500
        start_m = (1.5, 5.0, 2.5)

    box = OrientedBox(min_m=(-0.2, -d - 0.15, 0.8), max_m=(w + 0.2, -d + 0.15, 1.2 + h))
    plane = fit_plane(scene.points, box, Params(), np.random.default_rng(0))
    surround = occlusion_surround(plane, sample_plane(plane, 0.2), 0.2, 0.04)
    inliers = scene.points[plane.inlier_index]
    lo, hi = np.array([-2.5, 0.5, 0.5]), np.array([w + 2.5, 7.5, h + 2.5])
    grid = build_grid(scene.points, plane.inlier_index, 0.2, 0.5, lo, hi, inliers.min(axis=0),
                      inliers.max(axis=0), surround=surround if with_surround else None)
    return scene, grid


def _glass_at(scene, x_lo, x_hi):
    g = scene.points[scene.glass]
    z = scene.sill_z_m
    return g[(g[:, 0] >= x_lo) & (g[:, 0] <= x_hi) & (g[:, 2] > z + 0.5)
             & (g[:, 2] < z + scene.height_m - 0.5)]


def test_reveal_does_not_hide_the_glass_edge_from_inside():
    """Seen from the window's side of a reveal, the glass right at the reveal is visible:
    the ray runs beside the (noisy) reveal, never through it."""
    scene, grid = _recess_grid(with_surround=True)
    edge = _glass_at(scene, 0.0, 0.02)
    camera = np.array([[0.75, 5.0, 2.5]])  # 0.75 m inside the left reveal
    hidden = rays_blocked(grid, np.repeat(camera, len(edge), 0), edge, 0.12, 0.015)
    assert hidden.mean() < 0.08
    _, naive = _recess_grid(with_surround=False)  # each noisy point a solid sphere
    assert rays_blocked(naive, np.repeat(camera, len(edge), 0), edge, 0.12, 0.015).mean() > 0.25


def test_reveal_hides_the_glass_from_outside():
    """From beyond the reveal (an oblique view into the recess) the strip of glass
    behind it, about 0.11 m wide here, is hidden; the far edge is not. (A ray crossing a
    surface sampled every 3 cm can pass between its points: some hidden rays get through
    a point-sphere test; the surround rule must not add to those.)"""
    scene, grid = _recess_grid(with_surround=True)
    camera = np.array([[-1.5, 4.0, 2.5]])
    behind = _glass_at(scene, 0.03, 0.08)
    open_glass = _glass_at(scene, 0.3, 0.5)
    far_edge = _glass_at(scene, scene.width_m - 0.02, scene.width_m)
    hidden = [rays_blocked(grid, np.repeat(camera, len(p), 0), p, 0.12, 0.015).mean()
              for p in (behind, open_glass, far_edge)]
    assert hidden[0] > 0.85
    assert hidden[1] < 0.02 and hidden[2] < 0.05
