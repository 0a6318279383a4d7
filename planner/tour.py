"""Stage 4: the order of the poses, from the start back to it (TSP, LKH-3 via elkai).

Edge weights are collision-free path lengths, cheaply: a pair with a clear straight line
(tested on the distance-transform grid, exact near obstacles) weighs its Euclidean
length; a blocked pair among each node's ``neighbours`` nearest gets a Lazy Theta*
search, whose polyline is kept for stage 5. Blocked pairs beyond the nearest neighbours
(small instances test all pairs) weigh their shortest route through the searched
near-neighbour graph. Most pairs see each other, so the Theta* searches stay few and the
cost grows about linearly with the number of poses; there is no all-pairs Theta*.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import elkai
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path
from scipy.spatial import cKDTree

from mission.clearance import ClearanceIndex
from planner.grid import Grid, segments_clear
from planner.paths import SearchSettings, polyline_length_m, theta_star


@dataclass(frozen=True, slots=True)
class TourSettings:
    """How the tour's distances are built and solved."""

    neighbours: int = 8
    """Nearest neighbours per node whose blocked pairs get a Theta* search."""
    all_pairs_up_to: int = 40
    """Up to this many nodes every pair's straight line is tested."""
    lkh_runs: int = 3
    """LKH-3 runs (each a full local search from a new initial tour)."""
    lkh_max_trials: int = 10
    """LKH-3 trials per run (its default, the node count, takes seconds on the regular
    lattices of poses a wall gives, with many equal edges, for the same tour)."""
    length_unit_m: float = 1e-3
    """LKH takes integer weights: lengths are rounded to this unit."""
    unreachable_factor: float = 100.0
    """A pair with no path found weighs this many times the longest edge."""


@dataclass(frozen=True, slots=True)
class Tour:
    """order (n + 1,) node indices from 0 (the start) back to 0; nodes_m (n, 3);
    distance_m (n, n) the weights solved; detours Theta* polylines of blocked pairs;
    blocked_pairs and searches counts; length_m the tour's weight."""

    order: np.ndarray
    nodes_m: np.ndarray
    distance_m: np.ndarray
    detours: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)
    blocked_pairs: int = 0
    searches: int = 0
    length_m: float = 0.0


def euclidean_matrix(nodes_m: np.ndarray) -> np.ndarray:
    """(n, n) straight-line distances between (n, 3) nodes."""
    diff = nodes_m[:, None, :] - nodes_m[None, :, :]
    return np.sqrt((diff ** 2).sum(axis=2))


def solve_tsp(distance_m: np.ndarray, settings: TourSettings = TourSettings()) -> np.ndarray:
    """(n + 1,) a closed tour over all nodes, from node 0 back to node 0."""
    n = len(distance_m)
    if n <= 3:
        return np.array(list(range(n)) + [0])
    weights = np.rint(distance_m / settings.length_unit_m).astype(np.int64)
    order = _lkh(weights, settings)
    order = np.array(order[:-1])
    k = int(np.flatnonzero(order == 0)[0])
    order = np.roll(order, -k)
    return np.append(order, 0)


def _lkh(weights: np.ndarray, settings: TourSettings) -> list[int]:
    """LKH-3 through elkai, with a bounded number of trials per run."""
    solve = getattr(getattr(elkai, "_elkai", None), "solve_problem", None)
    if solve is None:  # an elkai without the raw entry point: its defaults
        return elkai.DistanceMatrix(weights.tolist()).solve_tsp(runs=settings.lkh_runs)
    n = len(weights)
    params = (f"RUNS = {settings.lkh_runs}\nMAX_TRIALS = {settings.lkh_max_trials}\n"
              f"INITIAL_PERIOD = {settings.lkh_max_trials}\n"
              "PROBLEM_FILE = :stdin:\n")
    rows = "\n".join(" ".join(map(str, row)) for row in weights.tolist())
    problem = (f"TYPE : TSP\nDIMENSION : {n}\nEDGE_WEIGHT_TYPE : EXPLICIT\n"
               f"EDGE_WEIGHT_FORMAT : FULL_MATRIX\nEDGE_WEIGHT_SECTION\n{rows}\n")
    tour = [i - 1 for i in solve(params, problem)]
    return tour + [tour[0]]


def tour_length_m(order: np.ndarray, distance_m: np.ndarray) -> float:
    """Weight of the closed ``order`` under ``distance_m``."""
    return float(distance_m[order[:-1], order[1:]].sum())


def plan_tour(grid: Grid, exact: ClearanceIndex | None, nodes_m: np.ndarray,
              settings: TourSettings = TourSettings(),
              search: SearchSettings = SearchSettings()) -> Tour:  # noqa: B008 (frozen)
    """Order the nodes (node 0 the start) with collision-aware weights."""
    n = len(nodes_m)
    dist = euclidean_matrix(nodes_m)
    if n < 2:
        return Tour(np.array([0, 0]), nodes_m, dist)
    k = min(n - 1, settings.neighbours)
    _, near = cKDTree(nodes_m).query(nodes_m, k=k + 1)
    near_pairs = {(min(i, int(j)), max(i, int(j))) for i in range(n) for j in near[i, 1:]}
    if n <= settings.all_pairs_up_to:
        iu, ju = np.triu_indices(n, 1)
        tested = list(zip(iu.tolist(), ju.tolist(), strict=True))
    else:
        tested = sorted(near_pairs)
    a = np.array([p[0] for p in tested])
    b = np.array([p[1] for p in tested])
    clear = segments_clear(grid, exact, nodes_m[a], nodes_m[b])
    blocked = [(int(i), int(j)) for i, j, c in zip(a, b, clear, strict=True) if not c]
    detours: dict[tuple[int, int], np.ndarray] = {}
    graph = np.zeros((n, n))
    for i, j in zip(a[clear], b[clear], strict=True):
        if (int(i), int(j)) in near_pairs:
            graph[i, j] = graph[j, i] = dist[i, j]
    searches = 0
    big = settings.unreachable_factor * max(float(dist.max()), 1.0)
    for i, j in blocked:
        if (i, j) not in near_pairs:
            continue
        searches += 1
        line = theta_star(grid, exact, nodes_m[i], nodes_m[j], search)
        if line is None:
            dist[i, j] = dist[j, i] = big
            continue
        detours[(i, j)] = line
        dist[i, j] = dist[j, i] = polyline_length_m(line)
        graph[i, j] = graph[j, i] = dist[i, j]
    far_blocked = [(i, j) for i, j in blocked if (i, j) not in near_pairs]
    if far_blocked:
        routed = shortest_path(csr_matrix(graph), directed=False)
        for i, j in far_blocked:
            via = routed[i, j]
            dist[i, j] = dist[j, i] = via if np.isfinite(via) else big
    order = solve_tsp(dist, settings)
    return Tour(order, nodes_m, dist, detours, len(blocked), searches,
                tour_length_m(order, dist))


def straight_line_path_m(plan) -> float | None:
    """Length of the flown path when the poses are ordered on straight-line distances
    (the thesis's approach), joined by the same collision-free paths: for comparison."""
    from planner.paths import build_flight_path  # same stage 5 as the real plan

    nodes = plan.tour.nodes_m
    if len(nodes) < 2:
        return None
    order = solve_tsp(euclidean_matrix(nodes))
    try:
        path = build_flight_path(plan.grid, plan.exact, nodes, order,
                                 plan.poses.poses.yaw_rad, plan.home_yaw_rad, plan.tour.detours,
                                 plan.names)
    except Exception:  # noqa: BLE001 - a comparison only: no path means no number
        return None
    return path.length_m
