"""The occupancy grid, its free space and the line-of-sight and ray tests."""

import numpy as np

from mission.clearance import clearance_index, clearance_m
from planner.grid import build_grid, rays_blocked, segments_clear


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
