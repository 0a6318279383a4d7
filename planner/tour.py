"""Stage 4: the order of the poses, from the start back to it (TSP, LKH-3 via elkai).

Edge weights are collision-free path lengths, computed only for **candidate pairs**:
each node's ``neighbours`` nearest (all pairs up to ``all_pairs_up_to`` nodes). A pair
with a clear straight line (tested on the grid, exact near obstacles) weighs its
Euclidean length; a blocked candidate pair gets a Lazy Theta* search, whose polyline is
kept for stage 5. Any other pair weighs its shortest route through the candidate graph
(never a straight line that was not tested). There is no all-pairs Theta* and no
all-pairs line test beyond small instances.

Solving: up to ``full_matrix_up_to`` nodes, one LKH-3 run on the full matrix (the
route lengths above). Beyond, LKH-3 on the full matrix grows quadratically and, on the
regular lattices of poses a wall gives (many equal edges), erratically (30 s at 1,961
nodes); instead a closed boustrophedon ("comb", ``comb_order``) over the nodes' two
principal axes (near the optimum on a lattice) is improved by LKH-3 on sliding windows of
``window`` consecutive tour nodes with their ends fixed (an open path), over two
offsets so that windows overlap. Cost: linear in the
number of nodes.

LKH-3 is reached through elkai's ``_elkai.solve_problem(params, problem)`` (what elkai's
own ``DistanceMatrix.solve_tsp`` calls) to bound the trials; without it the public
``DistanceMatrix`` is used (its default trials: slower, same tours).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import elkai
import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import shortest_path
from scipy.spatial import cKDTree

from mission.clearance import ClearanceIndex
from mission.errors import InputError
from planner.grid import Grid, segments_clear
from planner.paths import SearchSettings, SearchStatus, polyline_length_m, theta_star


@dataclass(frozen=True, slots=True)
class TourSettings:
    """How the tour's distances are built and solved."""

    neighbours: int = 8
    """Nearest neighbours per node: the candidate pairs whose weights are computed."""
    all_pairs_up_to: int = 40
    """Up to this many nodes every pair's straight line is tested."""
    full_matrix_up_to: int = 150
    """Up to this many nodes one LKH-3 run on the full matrix; beyond, windows."""
    window: int = 100
    """Consecutive tour nodes re-solved together (beyond ``full_matrix_up_to``)."""
    window_passes: int = 2
    """Sweeps of windows, each shifted by half a window."""
    lkh_runs: int = 3
    """LKH-3 runs on the full matrix (each a full local search from a new initial tour)."""
    lkh_max_trials: int = 10
    """LKH-3 trials per run (its default, the node count, takes seconds on the regular
    lattices of poses a wall gives, with many equal edges, for the same tour)."""
    lkh_move_type: int = 3
    """LKH-3's basic move (3-opt); its default 5-opt takes about ten times longer on the
    lattices of poses a wall gives, for the same tours (measured at 100 poses)."""
    length_unit_m: float = 1e-3
    """LKH takes integer weights: lengths are rounded to this unit."""
    unreachable_factor: float = 100.0
    """A pair with no path found weighs this many times the longest edge."""


@dataclass(frozen=True, slots=True)
class Tour:
    """order (n + 1,) node indices from 0 (the start) back to 0; nodes_m (n, 3);
    distance_m (n, n) sparse (CSR) weights of the candidate pairs (m; symmetric);
    detours Theta* polylines of blocked pairs; blocked_pairs and searches counts;
    length_m the tour's weight (m); gave_up the searches stopped at their expansion
    limit (weighted as unreachable like infeasible pairs, but a path may exist)."""

    order: np.ndarray
    nodes_m: np.ndarray
    distance_m: csr_matrix
    detours: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)
    blocked_pairs: int = 0
    searches: int = 0
    length_m: float = 0.0
    gave_up: int = 0


def euclidean_matrix(nodes_m: np.ndarray) -> np.ndarray:
    """(n, n) straight-line distances between (n, 3) nodes."""
    diff = nodes_m[:, None, :] - nodes_m[None, :, :]
    return np.sqrt((diff ** 2).sum(axis=2))


def candidate_pairs(nodes_m: np.ndarray, neighbours: int) -> tuple[np.ndarray, np.ndarray]:
    """(m,), (m,) the pairs i < j where j is among i's ``neighbours`` nearest or i among
    j's, sorted.

    >>> [a.tolist() for a in candidate_pairs(np.array([[0.0, 0, 0], [1, 0, 0], [5, 0, 0]]), 1)]
    [[0, 1], [1, 2]]
    """
    n = len(nodes_m)
    k = min(n - 1, neighbours)
    if k < 1:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    _, near = cKDTree(nodes_m).query(nodes_m, k=k + 1)
    i = np.repeat(np.arange(n), k)
    j = near[:, 1:].ravel()
    keys = np.unique(np.minimum(i, j) * n + np.maximum(i, j))
    return keys // n, keys % n


def solve_tsp(distance_m: np.ndarray, settings: TourSettings = TourSettings()) -> np.ndarray:
    """(n + 1,) a closed tour over all nodes of a full (n, n) matrix, from node 0 back to 0."""
    n = len(distance_m)
    if n <= 3:
        return np.array(list(range(n)) + [0])
    weights = np.rint(distance_m / settings.length_unit_m).astype(np.int64)
    order = np.array(_lkh(weights, settings.lkh_runs, settings.lkh_max_trials,
                          settings.lkh_move_type))
    return _from_zero(order)


def _from_zero(cycle: np.ndarray) -> np.ndarray:
    """A cycle (n,) rotated to start at node 0, closed with a final 0."""
    k = int(np.flatnonzero(cycle == 0)[0])
    return np.append(np.roll(cycle, -k), 0)


def _lkh(weights: np.ndarray, runs: int, trials: int, move_type: int) -> list[int]:
    """A cycle (n,) through LKH-3 (elkai) on integer weights (n, n)."""
    solve = getattr(getattr(elkai, "_elkai", None), "solve_problem", None)
    if solve is None:  # an elkai without the raw entry point: its public API
        return elkai.DistanceMatrix(weights.tolist()).solve_tsp(runs=runs)[:-1]
    n = len(weights)
    params = (f"RUNS = {runs}\nMAX_TRIALS = {trials}\nINITIAL_PERIOD = {trials}\n"
              f"MOVE_TYPE = {move_type}\nPROBLEM_FILE = :stdin:\n")
    rows = "\n".join(" ".join(map(str, row)) for row in weights.tolist())
    problem = (f"TYPE : TSP\nDIMENSION : {n}\nEDGE_WEIGHT_TYPE : EXPLICIT\n"
               f"EDGE_WEIGHT_FORMAT : FULL_MATRIX\nEDGE_WEIGHT_SECTION\n{rows}\n")
    return [i - 1 for i in solve(params, problem)]


def _open_path(weights: np.ndarray, settings: TourSettings) -> np.ndarray:
    """(w,) a Hamiltonian path from node 0 to node w - 1 of integer weights (w, w).

    LKH solves closed tours (and elkai's build crashes on ``FIXED_EDGES_SECTION``), so
    every edge but (0, w - 1) is made dearer by M, more than the path 0, 1, ..., w - 1
    weighs: a tour without that edge then costs more than the worst tour with it.
    """
    w = len(weights)
    m = int(weights[np.arange(w - 1), np.arange(1, w)].sum()) + 1
    lifted = weights + m
    lifted[0, w - 1] = lifted[w - 1, 0] = 0
    np.fill_diagonal(lifted, 0)
    cycle = np.array(_lkh(lifted, 1, settings.lkh_max_trials, settings.lkh_move_type))
    cycle = np.roll(cycle, -int(np.flatnonzero(cycle == 0)[0]))
    if cycle[1] == w - 1:  # walk the free edge last
        cycle = np.append(cycle[:1], cycle[1:][::-1])
    return cycle


def _route_matrix(graph: csr_matrix, nodes: np.ndarray, big: float) -> np.ndarray:
    """(w, w) weights among ``nodes``: the graph's shortest routes between them (the
    candidate pairs' own weights where they are the shortest), ``big`` if unconnected."""
    sub = graph[nodes][:, nodes]
    routes = shortest_path(sub, directed=False)
    return np.where(np.isfinite(routes), routes, big)


def comb_order(nodes_m: np.ndarray, band_m: float) -> np.ndarray:
    """(n,) a closed boustrophedon ("comb") over the nodes' two principal axes.

    The nodes fall in bands ``band_m`` wide across one axis, each sorted along the
    other. The first band is walked up; the others, without their first node, are
    walked in alternating directions (a serpentine); the first nodes of the bands (the
    comb's spine) bring the tour back to its start, so that no edge crosses the whole
    set (as closing a plain serpentine would). Of the two orientations, the one with
    the shorter closed tour is returned.

    >>> grid = np.array([[x, 0.0, z] for z in (0.0, 1.0, 2.0) for x in (0.0, 1.5, 3.0, 4.5)])
    >>> comb_order(grid, 1.0).tolist()
    [0, 4, 8, 9, 5, 6, 10, 11, 7, 3, 2, 1]
    """
    centred = nodes_m - nodes_m.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    best, best_length = np.arange(len(nodes_m)), np.inf
    for along, across in ((0, 1), (1, 0)):
        a, c = centred @ vt[along], centred @ vt[across]
        band = np.floor((c - c.min()) / max(band_m, 1e-9) + 0.5).astype(np.int64)
        _, rank = np.unique(band, return_inverse=True)  # non-empty bands 0, 1, 2, ...
        order = np.lexsort((a, rank))
        rank = rank[order]
        first = np.flatnonzero(np.diff(np.concatenate([[-1], rank])) != 0)
        spine = order[first[1:]]
        up = np.ones(len(order), dtype=bool)
        up[first] = False
        up[rank == 0] = False
        teeth = order[up]
        tooth_rank = rank[up]
        key = np.where(tooth_rank % 2 == 0, a[teeth], -a[teeth])
        teeth = teeth[np.lexsort((key, tooth_rank))]
        cycle = np.concatenate([order[rank == 0], teeth, spine[::-1]])
        length = float(np.linalg.norm(np.diff(nodes_m[np.append(cycle, cycle[0])], axis=0),
                                      axis=1).sum())
        if length < best_length - 1e-9:
            best, best_length = cycle, length
    return best


def improve_by_windows(cycle: np.ndarray, graph: csr_matrix, big: float,
                       settings: TourSettings) -> np.ndarray:
    """(n,) the cycle (n,) improved by LKH-3 on windows of consecutive nodes whose two
    ends stay fixed (an open path from the first to the last), weights from
    ``_route_matrix``; a window's new order is kept only when shorter."""
    n = len(cycle)
    w = min(settings.window, n - 1)
    cycle = cycle.copy()
    if w < 4:
        return cycle
    for sweep in range(settings.window_passes):
        offset = (sweep * w) // 2
        for s in range(offset, offset + n - 1, w - 1):
            pos = np.arange(s, s + w) % n
            members = cycle[pos]
            routes = _route_matrix(graph, members, big)
            now = float(routes[np.arange(len(members) - 1), np.arange(1, len(members))].sum())
            weights = np.rint(routes / settings.length_unit_m).astype(np.int64)
            path = _open_path(weights, settings)
            new = float(routes[path[:-1], path[1:]].sum())
            if path[-1] == len(members) - 1 and new < now - 1e-9:
                cycle[pos] = members[path]
    return cycle


def tour_length_m(order: np.ndarray, distance_m) -> float:
    """Weight of the closed ``order`` under ``distance_m`` ((n, n) dense or sparse)."""
    if isinstance(distance_m, np.ndarray):
        return float(distance_m[order[:-1], order[1:]].sum())
    return float(np.asarray(distance_m[order[:-1], order[1:]]).sum())


def order_nodes(nodes_m: np.ndarray, pair_a: np.ndarray, pair_b: np.ndarray,
                pair_m: np.ndarray, big: float,
                settings: TourSettings = TourSettings()) -> tuple[np.ndarray, csr_matrix]:
    """(n + 1,) the closed tour from node 0, and the (n, n) sparse weight graph, from the
    weights ``pair_m`` (m,) of the pairs (pair_a, pair_b) (m,) alone; any other pair
    weighs its shortest route through them."""
    n = len(nodes_m)
    graph = coo_matrix((np.concatenate([pair_m, pair_m]),
                        (np.concatenate([pair_a, pair_b]), np.concatenate([pair_b, pair_a]))),
                       shape=(n, n)).tocsr()
    if n <= 3:
        return np.array(list(range(n)) + [0]), graph
    if n <= settings.full_matrix_up_to:
        routes = _route_matrix(graph, np.arange(n), big)
        return solve_tsp(routes, settings), graph
    gap, _ = cKDTree(nodes_m).query(nodes_m, k=2)
    band = float(np.median(gap[:, 1]))  # one band per row of a lattice of poses
    cycle = improve_by_windows(comb_order(nodes_m, band), graph, big, settings)
    return _from_zero(cycle), graph


def plan_tour(grid: Grid, exact: ClearanceIndex | None, nodes_m: np.ndarray,
              settings: TourSettings = TourSettings(),
              search: SearchSettings = SearchSettings()) -> Tour:  # noqa: B008 (frozen)
    """Order the nodes (node 0 the start) with collision-aware weights."""
    n = len(nodes_m)
    if n < 2:
        return Tour(np.array([0, 0]), nodes_m, csr_matrix((n, n)))
    near_a, near_b = candidate_pairs(nodes_m, settings.neighbours)
    if n <= settings.all_pairs_up_to:
        a, b = np.triu_indices(n, 1)
    else:
        a, b = near_a, near_b
    length = np.linalg.norm(nodes_m[a] - nodes_m[b], axis=1)
    clear = segments_clear(grid, exact, nodes_m[a], nodes_m[b])
    near = np.zeros(len(a), dtype=bool)
    near[np.searchsorted(a * n + b, near_a * n + near_b)] = True
    big = settings.unreachable_factor * max(float(length.max()), 1.0)
    weight = np.where(clear, length, np.nan)
    detours: dict[tuple[int, int], np.ndarray] = {}
    searches = gave_up = 0
    for e in np.flatnonzero(~clear & near):
        i, j = int(a[e]), int(b[e])
        searches += 1
        found = theta_star(grid, exact, nodes_m[i], nodes_m[j], search)
        if found.status is not SearchStatus.FOUND:
            gave_up += found.status is SearchStatus.GAVE_UP
            weight[e] = big
            continue
        detours[(i, j)] = found.path_m
        weight[e] = polyline_length_m(found.path_m)
    known = ~np.isnan(weight)  # far blocked pairs: their route through the graph
    order, graph = order_nodes(nodes_m, a[known], b[known], weight[known], big, settings)
    return Tour(order, nodes_m, graph, detours, int((~clear).sum()), searches,
                tour_length_m(order, _route_lookup(graph, order, big)), gave_up)


def _route_lookup(graph: csr_matrix, order: np.ndarray, big: float) -> csr_matrix:
    """The graph plus, for each tour edge missing from it, its shortest route."""
    edges = np.column_stack([order[:-1], order[1:]])
    present = np.asarray(graph[edges[:, 0], edges[:, 1]]).ravel() > 0
    missing = edges[~present & (edges[:, 0] != edges[:, 1])]
    if len(missing) == 0:
        return graph
    sources = np.unique(missing[:, 0])
    routes = shortest_path(graph, directed=False, indices=sources)
    row = np.searchsorted(sources, missing[:, 0])
    value = routes[row, missing[:, 1]]
    value = np.where(np.isfinite(value), value, big)
    extra = coo_matrix((np.concatenate([value, value]),
                        (np.concatenate([missing[:, 0], missing[:, 1]]),
                         np.concatenate([missing[:, 1], missing[:, 0]]))), shape=graph.shape)
    return (graph + extra).tocsr()


def straight_line_path_m(plan) -> float | None:
    """Length of the flown path when the poses are ordered on straight-line distances
    (the thesis's approach), joined by the same collision-free paths: for comparison."""
    from planner.paths import build_flight_path  # same stage 5 as the real plan

    nodes = plan.tour.nodes_m
    if len(nodes) < 2:
        return None
    a, b = candidate_pairs(nodes, TourSettings().neighbours)
    if len(nodes) <= TourSettings().all_pairs_up_to:
        a, b = np.triu_indices(len(nodes), 1)
    length = np.linalg.norm(nodes[a] - nodes[b], axis=1)
    order, _ = order_nodes(nodes, a, b, length, 100.0 * max(float(length.max()), 1.0))
    try:
        path = build_flight_path(plan.grid, plan.exact, nodes, order,
                                 plan.poses.poses.yaw_rad, plan.home_yaw_rad, plan.tour.detours,
                                 plan.names)
    except InputError:  # no path (none exists, or the search gave up): no number
        return None
    return path.length_m
