"""Stage 5: collision-free paths between consecutive poses (Lazy Theta* on the grid).

The search runs over voxel centres (26-connected) that are free on the grid's bound,
or, near obstacles and near the poses, whose centre keeps epsilon exactly (KD-tree);
every edge it keeps passed ``segments_clear``, so every segment of the result keeps
epsilon and stays in the flight volume. Lazy Theta* (Nash, Koenig, Tovey 2010) tests
line of sight once per expansion instead of once per neighbour. A greedy shortcut pass
then joins each waypoint to the farthest later one it can see.
"""

from __future__ import annotations

import enum
import heapq
import math
from dataclasses import dataclass
from itertools import product

import numpy as np

from mission.clearance import ClearanceIndex, clearance_m
from mission.errors import InputError
from planner.grid import Grid, segments_clear


@dataclass(frozen=True, slots=True)
class SearchSettings:
    """Limits of one path search."""

    max_expansions: int = 150_000
    """Give up (no path) after this many expanded voxels."""
    detour_radii: tuple[float, ...] = (1.0, 2.0, 3.0, 4.5)
    """Before a search, one-via-point detours are tried: via points this many
    clearances (at least a voxel) from the segment's midpoint, in 26 directions."""


class SearchStatus(enum.Enum):
    """Why a path search stopped (as OMPL's planner status says it)."""

    FOUND = "found"
    """A collision-free polyline joins the two ends."""
    INFEASIBLE = "infeasible"
    """Every voxel reachable from the start was expanded (or an end lies off the grid):
    there is no path on the grid inside the flight volume."""
    GAVE_UP = "gave up"
    """The search stopped at ``max_expansions``: a path may exist, none was found."""


@dataclass(frozen=True, slots=True)
class PathSearch:
    """The outcome of one search: status, the polyline (p, 3) when found, and how many
    voxels were expanded (0 when the straight line or a one-via-point detour did)."""

    status: SearchStatus
    path_m: np.ndarray | None
    expansions: int


@dataclass(frozen=True, slots=True)
class FlightPath:
    """The whole flight: waypoints_m (w, 3); yaw_rad (w,); capture (w,) bool;
    pose (w,) the pose index of capture rows, -1 elsewhere; leg (w,) the tour leg a
    waypoint ends (0 for the first row)."""

    waypoints_m: np.ndarray
    yaw_rad: np.ndarray
    capture: np.ndarray
    pose: np.ndarray
    leg: np.ndarray

    @property
    def length_m(self) -> float:
        """Total length of the polyline (m)."""
        return float(np.linalg.norm(np.diff(self.waypoints_m, axis=0), axis=1).sum())


def polyline_length_m(points_m: np.ndarray) -> float:
    """Length (m) of the polyline through (p, 3) points."""
    return float(np.linalg.norm(np.diff(points_m, axis=0), axis=1).sum())


def shortcut(grid: Grid, exact: ClearanceIndex | None, points_m: np.ndarray) -> np.ndarray:
    """Greedy string pulling: from each kept waypoint jump to the farthest visible one."""
    if len(points_m) <= 2:
        return points_m
    kept = [0]
    i = 0
    while i < len(points_m) - 1:
        later = np.arange(len(points_m) - 1, i, -1)
        clear = segments_clear(grid, exact, np.repeat(points_m[i:i + 1], len(later), 0),
                               points_m[later])
        j = int(later[np.argmax(clear)]) if clear.any() else i + 1
        kept.append(j)
        i = j
    return points_m[kept]


_OFFSETS = [o for o in product((-1, 0, 1), repeat=3) if o != (0, 0, 0)]
_DIRECTIONS = np.array(_OFFSETS, dtype=float) / np.linalg.norm(np.array(_OFFSETS, float),
                                                                axis=1)[:, None]


def quick_detour(grid: Grid, exact: ClearanceIndex | None, a_m: np.ndarray, b_m: np.ndarray,
                 settings: SearchSettings) -> np.ndarray | None:
    """The shortest clear path a -> via -> b over a small set of via points, or None.

    One vectorised segment test instead of a search: most blocked pairs only need to
    pass beside one obstacle.
    """
    unit = max(grid.clearance_m, grid.voxel_m)
    mid = (a_m + b_m) / 2
    via = (mid[None, None, :] + np.asarray(settings.detour_radii)[:, None, None] * unit
           * _DIRECTIONS[None]).reshape(-1, 3)
    length = np.linalg.norm(via - a_m, axis=1) + np.linalg.norm(b_m - via, axis=1)
    order = np.argsort(length)
    via = via[order]
    first = segments_clear(grid, exact, np.repeat(a_m[None], len(via), 0), via)
    if not first.any():
        return None
    via = via[first]
    second = segments_clear(grid, exact, via, np.repeat(b_m[None], len(via), 0))
    if not second.any():
        return None
    return np.stack([a_m, via[int(np.argmax(second))], b_m])


def theta_star(grid: Grid, exact: ClearanceIndex | None, start_m: np.ndarray,
               goal_m: np.ndarray,
               settings: SearchSettings = SearchSettings()) -> PathSearch:
    """A collision-free polyline from start to goal, and why the search stopped.

    Start and goal must themselves keep epsilon (poses satisfy P1). The straight line
    and one-via-point detours are tried first; a detour found that way is not always
    the shortest path, but within the few percent the tour can tell apart.
    """
    start_m = np.asarray(start_m, dtype=float)
    goal_m = np.asarray(goal_m, dtype=float)
    if segments_clear(grid, exact, start_m[None], goal_m[None])[0]:
        return PathSearch(SearchStatus.FOUND, np.stack([start_m, goal_m]), 0)
    detour = quick_detour(grid, exact, start_m, goal_m, settings)
    if detour is not None:
        return PathSearch(SearchStatus.FOUND, detour, 0)
    nx, ny, nz = grid.shape
    sx, sy = ny * nz, nz
    si = grid.index_of(start_m[None])[0]
    gi = grid.index_of(goal_m[None])[0]
    if not (grid.in_grid(si) and grid.in_grid(gi)):
        return PathSearch(SearchStatus.INFEASIBLE, None, 0)
    s_node = int((si[0] * ny + si[1]) * nz + si[2])
    g_node = int((gi[0] * ny + gi[1]) * nz + gi[2])
    free = grid.free.ravel().tobytes()
    need = grid.clearance_m
    voxel = grid.voxel_m
    origin = grid.origin_m + voxel / 2
    flight_lo, flight_hi = grid.flight_min_m, grid.flight_max_m
    offsets = [(dx * sx + dy * sy + dz, voxel * math.sqrt(dx * dx + dy * dy + dz * dz),
                dx, dy, dz) for dx, dy, dz in _OFFSETS]
    exact_ok: dict[int, bool] = {}

    def position(node: int) -> np.ndarray:
        if node == s_node:
            return start_m
        if node == g_node:
            return goal_m
        ix, rest = divmod(node, sx)
        iy, iz = divmod(rest, sy)
        return origin + voxel * np.array([ix, iy, iz], dtype=float)

    def usable(node: int) -> bool:
        if free[node] or node == g_node:
            return True
        known = exact_ok.get(node)
        if known is None:
            p = position(node)
            inside = bool(((p >= flight_lo) & (p <= flight_hi)).all())
            known = inside and exact is not None and float(clearance_m(exact, p[None])[0]) >= need
            exact_ok[node] = known
        return known

    def los(a: int, b: int) -> bool:
        return bool(segments_clear(grid, exact, position(a)[None], position(b)[None])[0])

    def h(node: int) -> float:
        return float(np.linalg.norm(position(node) - goal_m))

    g = {s_node: 0.0}
    parent = {s_node: s_node}
    closed: set[int] = set()
    heap = [(h(s_node), s_node)]
    expansions = 0
    while heap:
        _, s = heapq.heappop(heap)
        if s in closed:
            continue
        if s != s_node and not los(parent[s], s):
            best = None
            for delta, step, *_ in offsets:
                n = s - delta
                if n in closed and (best is None or g[n] + step < best[0]) and los(n, s):
                    best = (g[n] + step, n)
            if best is None:
                closed.add(s)
                continue
            g[s], parent[s] = best
        if s == g_node:
            chain = [s]
            while chain[-1] != s_node:
                chain.append(parent[chain[-1]])
            points = np.array([position(n) for n in reversed(chain)])
            return PathSearch(SearchStatus.FOUND, shortcut(grid, exact, points), expansions)
        closed.add(s)
        expansions += 1
        if expansions > settings.max_expansions:
            return PathSearch(SearchStatus.GAVE_UP, None, expansions)
        ps = parent[s]
        p_pos = position(ps)
        ix, rest = divmod(s, sx)
        iy, iz = divmod(rest, sy)
        for delta, _, dx, dy, dz in offsets:
            n = s + delta
            jx, jy, jz = ix + dx, iy + dy, iz + dz
            if not (0 <= jx < nx and 0 <= jy < ny and 0 <= jz < nz):
                continue
            if n in closed or not usable(n):
                continue
            cand = g[ps] + float(np.linalg.norm(position(n) - p_pos))
            if cand < g.get(n, math.inf):
                g[n] = cand
                parent[n] = ps
                heapq.heappush(heap, (cand + h(n), n))
    return PathSearch(SearchStatus.INFEASIBLE, None, expansions)


def build_flight_path(grid: Grid, exact: ClearanceIndex | None, nodes_m: np.ndarray,
                      order: np.ndarray, yaw_rad: np.ndarray, home_yaw_rad: float,
                      detours: dict[tuple[int, int], np.ndarray], names: list[str],
                      settings: SearchSettings = SearchSettings()) -> FlightPath:
    """Join the tour ``order`` (node 0 = the start, node i = pose i - 1) leg by leg.

    ``detours`` holds polylines the tour stage already searched (key (i, j), i < j).
    No path between two consecutive nodes is an ``InputError`` naming them, and saying
    whether none exists or the search gave up at its limit.
    """
    points = [nodes_m[order[0]]]
    yaws = [home_yaw_rad]
    capture = [False]
    pose = [-1]
    leg = [0]
    for k in range(1, len(order)):
        a, b = int(order[k - 1]), int(order[k])
        key = (min(a, b), max(a, b))
        if key in detours:
            line = detours[key] if a < b else detours[key][::-1]
        else:
            search = theta_star(grid, exact, nodes_m[a], nodes_m[b], settings)
            if search.status is SearchStatus.GAVE_UP:
                raise InputError(f"no path found from {names[a]} to {names[b]}: the search "
                                 f"gave up after {search.expansions:,} expanded voxels "
                                 "(SearchSettings.max_expansions); a path may exist")
            if search.status is SearchStatus.INFEASIBLE:
                raise InputError(f"no collision-free path from {names[a]} to {names[b]} "
                                 "inside the flight volume")
            line = search.path_m
        target_yaw = home_yaw_rad if b == 0 else float(yaw_rad[b - 1])
        for p in line[1:-1]:
            points.append(p)
            yaws.append(target_yaw)
            capture.append(False)
            pose.append(-1)
            leg.append(k)
        points.append(nodes_m[b])
        yaws.append(target_yaw)
        capture.append(b != 0)
        pose.append(b - 1 if b != 0 else -1)
        leg.append(k)
    return FlightPath(np.array(points), np.array(yaws), np.array(capture), np.array(pose),
                      np.array(leg))
