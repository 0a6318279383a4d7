"""Stage 4 and 5: tour over known points, Theta* around an obstacle."""

import numpy as np
import pytest

from mission.clearance import clearance_index, segment_clearance_m
from mission.errors import InputError
from planner.grid import build_grid
from planner.paths import SearchSettings, SearchStatus, build_flight_path, theta_star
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
    search = theta_star(grid, exact, a, b)
    assert search.status is SearchStatus.FOUND and search.expansions > 0
    line = search.path_m
    assert len(line) >= 3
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


def _wall_across():
    """A wall across the whole flight volume: nothing joins its two sides."""
    rng = np.random.default_rng(1)
    wall = np.column_stack([np.zeros(12000), rng.random(12000) * 6 - 3, rng.random(12000) * 5])
    pts = np.vstack([wall, [[-3, -3, 0], [3, 3, 5.0]]])
    lo, hi = np.array([-2.5, -2.0, 1.5]), np.array([2.5, 2.0, 3.5])
    return build_grid(pts, np.zeros(0, int), 0.2, 0.4, lo, hi, lo, hi), \
        clearance_index(pts, lo, hi, 1.2)


def test_theta_star_says_infeasible_or_gave_up():
    a, b = np.array([-2.0, 0.0, 3.0]), np.array([2.0, 0.0, 3.0])
    grid, exact = _wall_across()
    none = theta_star(grid, exact, a, b)
    assert none.status is SearchStatus.INFEASIBLE and none.path_m is None
    assert none.expansions > 300  # the whole side of the wall was searched
    _, grid, exact = _wall_between()  # a way around exists, but not within 50 expansions
    short = theta_star(grid, exact, a, b, SearchSettings(max_expansions=50))
    assert short.status is SearchStatus.GAVE_UP and short.expansions == 51


def test_a_path_the_search_gave_up_on_is_not_called_impossible():
    a, b = np.array([-2.0, 0.0, 3.0]), np.array([2.0, 0.0, 3.0])
    nodes, order, yaw = np.stack([a, b]), np.array([0, 1, 0]), np.zeros(1)
    names = ["the start", "pose 0"]
    _, grid, exact = _wall_between()
    with pytest.raises(InputError, match="the search gave up after 51 expanded voxels"):
        build_flight_path(grid, exact, nodes, order, yaw, 0.0, {}, names,
                          SearchSettings(max_expansions=50))
    grid, exact = _wall_across()
    with pytest.raises(InputError, match="no collision-free path from the start to pose 0"):
        build_flight_path(grid, exact, nodes, order, yaw, 0.0, {}, names)
