"""Stage 4 and 5: tour over known points, Theta* around an obstacle."""

import numpy as np

from mission.clearance import clearance_index, segment_clearance_m
from planner.grid import build_grid
from planner.paths import theta_star
from planner.tour import euclidean_matrix, plan_tour, solve_tsp, tour_length_m


def test_tsp_on_a_square_grid():
    xy = np.array([[x, y, 0.0] for x in range(4) for y in range(4)], dtype=float)
    order = solve_tsp(euclidean_matrix(xy))
    assert order[0] == 0 and order[-1] == 0 and sorted(order[:-1]) == list(range(16))
    assert tour_length_m(order, euclidean_matrix(xy)) == np.float64(16.0)


def _wall_between():
    rng = np.random.default_rng(0)
    wall = np.column_stack([np.zeros(6000), rng.random(6000) * 4 - 2, rng.random(6000) * 6])
    corners = np.array([[-4, -5, 0], [4, 5, 6.0]])
    pts = np.vstack([wall, corners])
    lo, hi = np.array([-3.5, -4.5, 0.5]), np.array([3.5, 4.5, 5.5])
    grid = build_grid(pts, np.zeros(0, int), 0.2, 0.4, lo, hi, lo, hi)
    exact = clearance_index(pts, lo, hi, 1.2)
    return pts, grid, exact


def test_theta_star_goes_around_and_keeps_clearance():
    pts, grid, exact = _wall_between()
    a, b = np.array([-2.0, 0.0, 3.0]), np.array([2.0, 0.0, 3.0])
    line = theta_star(grid, exact, a, b)
    assert line is not None and len(line) >= 3
    seg = segment_clearance_m(pts, line[:-1], line[1:], 0.05)
    assert seg.min() >= 0.4
    length = np.linalg.norm(np.diff(line, axis=0), axis=1).sum()
    assert 4.0 < length < 9.0


def test_tour_weights_blocked_pairs_by_path_length():
    pts, grid, exact = _wall_between()
    nodes = np.array([[-2.0, 0, 3], [2.0, 0, 3], [-2.0, 1.0, 3.0], [2.0, 1.0, 3.0]])
    tour = plan_tour(grid, exact, nodes)
    assert tour.blocked_pairs >= 4 and tour.searches >= 1
    assert tour.distance_m[0, 1] > 4.5  # around the wall, not through it
    assert sorted(tour.order[:-1].tolist()) == [0, 1, 2, 3]
