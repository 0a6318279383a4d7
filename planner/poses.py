"""Stage 3: one camera pose per cell, the cheapest that satisfies P1-P5.

Candidates sit in front of each cell: at distances from the one where the image just
holds the cell up to ``max_distance_m``, shifted along and up the wall over the slack
the larger image leaves, yaw facing the cell's centre. P1, P2, P3, P4 and "the cell
lies in the image" are evaluated for all candidates at once; P5 (ray tests, the costly
one) only for the best remaining candidates of each unresolved cell, round by round
(one, then two, four, ... per round: few rounds when a cell needs many tries).

The cost (dimensionless, lower is better) is the sum of the shares of each allowed
budget a pose uses: worst GSD / max GSD (P3), view angle / max view angle (P2), plus a
robustness term ``1 - min(1, m / position_tolerance)`` where ``m`` is the smaller of
the metric margins (P1 clearance, cell-in-image slack): a pose that would break a
constraint when the vehicle hovers ``position_tolerance`` off (the pipeline passes the
larger of ``settle_position_m`` and ``expected_hover_error_m``) is worse than one that
would not. The thesis's ``f = d - a`` adds meters to a cosine that varies by 0.06 over
the allowed angles, so the angle never matters, and it ignores both robustness and the
actual resolution.

A cell without a feasible pose is split 2 x 2 (smaller views can be taken from
closer, e.g. in front of a chandelier); what still fails is reported with the
constraint that failed most, never dropped silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.clearance import ClearanceIndex
from mission.config import Camera, PlannerParams
from planner import constraints as C
from planner.cells import Cells, PlaneSamples, split_cell
from planner.grid import Grid
from planner.plane import Plane

CHEAP = ("P1", "P2", "P3", "P4", "P7")
ALL = ("P1", "P2", "P3", "P4", "P5", "P7")


@dataclass(frozen=True, slots=True)
class CandidateLattice:
    """How densely candidates are laid out in front of each cell."""

    distances: int = 4
    """Candidate distances per cell, evenly from the needed one to max_distance_m."""
    offsets: int = 5
    """Candidate shifts per in-plane axis, evenly over [-slack, +slack]."""
    occlusion_tries: int = 40
    """P5 is tested on at most this many best candidates per cell."""
    split_depth: int = 1
    """How many times a failing cell is split 2 x 2."""
    feasible_tolerance: float = 1e-9
    """Margins above minus this count as met (rounding at the boundary)."""


@dataclass(frozen=True, slots=True)
class Poses:
    """The chosen views and poses (k of them).

    view_centre_uv_m (k, 2), view_half_m (k, 2): the rectangle each image must hold;
    cell (k,) the decomposition cell it belongs to; position_m (k, 3); yaw_rad (k,);
    distance_m (k,) to the plane; cost (k,); margins: constraint -> (k,).
    """

    view_centre_uv_m: np.ndarray
    view_half_m: np.ndarray
    cell: np.ndarray
    position_m: np.ndarray
    yaw_rad: np.ndarray
    distance_m: np.ndarray
    cost: np.ndarray
    margins: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.position_m)


@dataclass(frozen=True, slots=True)
class Rejected:
    """A cell (or part of one) left without a pose, and why."""

    cell: int
    constraint: str
    margin: float
    detail: str


@dataclass(frozen=True, slots=True)
class Fix:
    """A local fix tried on a cell."""

    cell: int
    action: str
    outcome: str


@dataclass(frozen=True, slots=True)
class PoseResult:
    """Stage 3's result: the poses, the rejected cells, the fixes tried, and how many
    candidates were evaluated."""

    poses: Poses
    rejected: tuple[Rejected, ...]
    fixes: tuple[Fix, ...]
    candidates: int


@dataclass(frozen=True, slots=True)
class _Targets:
    centre_uv: np.ndarray
    half: np.ndarray
    ptr: np.ndarray
    members: np.ndarray
    cell: np.ndarray


def cell_corners(plane: Plane, centre_uv: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(n, 4, 3) world corners of rectangles (centre (n, 2), half (n, 2)) on the plane."""
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    uv = centre_uv[:, None, :] + signs[None] * half[:, None, :]
    return plane.to_world(uv.reshape(-1, 2)).reshape(-1, 4, 3)


def sample_bounds(samples: PlaneSamples, ptr: np.ndarray, members: np.ndarray,
                  centre_uv: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per target, centre and half size of the box around its samples (pixels included),
    clipped to the target's rectangle."""
    n = len(ptr) - 1
    owner = np.repeat(np.arange(n), np.diff(ptr))
    uv = samples.uv_m[members]
    lo = np.full((n, 2), np.inf)
    hi = np.full((n, 2), -np.inf)
    np.minimum.at(lo, owner, uv - samples.pixel_m / 2)
    np.maximum.at(hi, owner, uv + samples.pixel_m / 2)
    lo = np.maximum(lo, centre_uv - half)
    hi = np.minimum(hi, centre_uv + half)
    return (lo + hi) / 2, (hi - lo) / 2


def _candidates(plane: Plane, targets: _Targets, camera: Camera, params: PlannerParams,
                lattice: CandidateLattice) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (m, 3), owning target (m,) and distance (m,) of all candidates."""
    th, tv = math.tan(camera.hfov_rad / 2), math.tan(camera.vfov_rad / 2)
    need = np.maximum(targets.half[:, 0] / th, targets.half[:, 1] / tv)
    lo = np.maximum(params.min_distance_m, need * (1 + 1e-6))
    frac = np.linspace(0.0, 1.0, lattice.distances) if lattice.distances > 1 else np.zeros(1)
    d = lo[:, None] + (params.max_distance_m - lo)[:, None] * frac[None]  # (t, nd)
    off = np.linspace(-1.0, 1.0, lattice.offsets) if lattice.offsets > 1 else np.zeros(1)
    slack_u = np.maximum(d * th - targets.half[:, :1], 0.0)
    slack_v = np.maximum(d * tv - targets.half[:, 1:], 0.0)
    du = slack_u[:, :, None, None] * off[None, None, :, None]
    dv = slack_v[:, :, None, None] * off[None, None, None, :]
    shape = du.shape[:2] + (len(off), len(off))
    dd = np.broadcast_to(d[:, :, None, None], shape)
    du = np.broadcast_to(du, shape)
    dv = np.broadcast_to(dv, shape)
    owner = np.broadcast_to(np.arange(len(d))[:, None, None, None], shape).ravel()
    uv = targets.centre_uv[owner] + np.column_stack([du.ravel(), dv.ravel()])
    position = plane.to_world(uv, dd.ravel())
    valid = lo[owner] <= params.max_distance_m
    return position[valid], owner[valid], dd.ravel()[valid]


def _place(plane: Plane, targets: _Targets, samples: PlaneSamples, grid: Grid,
           index: ClearanceIndex, camera: Camera, params: PlannerParams,
           tolerance_m: float, lattice: CandidateLattice):
    """Choose per target; returns (chosen (t,) int or -1, cand data, margins, failures)."""
    n_t = len(targets.centre_uv)
    pos, owner, dist = _candidates(plane, targets, camera, params, lattice)
    g = plane.to_world(targets.centre_uv)
    yaw = C.yaw_facing(pos, g[owner])
    m = len(pos)
    margins = {k: np.full(m, np.nan) for k in ALL}
    # one path sampling step more than epsilon: the paths leaving the pose must keep it
    # at every sample (see ``grid.segments_clear``)
    margins["P1"] = C.p1_clearance_margin(index, grid, pos, params.clearance_m + grid.step_m)
    margins["P2"] = C.p2_view_angle_margin(pos, g[owner], plane.normal,
                                           params.max_view_angle_rad)
    margins["P7"] = C.p7_cell_margin(pos, yaw, cell_corners(plane, targets.centre_uv,
                                                            targets.half)[owner],
                                     plane.normal, camera)
    bc, bh = sample_bounds(samples, targets.ptr, targets.members, targets.centre_uv,
                           targets.half)
    corners = cell_corners(plane, bc, bh)[owner].reshape(-1, 3)
    pair = np.repeat(np.arange(m), 4)
    proj = C.project(pos[pair], yaw[pair], corners, plane.normal)
    margins["P3"] = C.p3_resolution_margin(proj, pair, m, camera, params.max_gsd_m)
    margins["P4"] = C.p4_focus_margin(proj, pair, m, camera)
    tol = -lattice.feasible_tolerance
    cheap_ok = np.all([margins[k] >= tol for k in CHEAP], axis=0)
    gsd_worst = params.max_gsd_m - margins["P3"]
    angle = params.max_view_angle_rad - margins["P2"]
    metric = np.minimum(margins["P1"], margins["P7"])
    cost = (gsd_worst / params.max_gsd_m + angle / params.max_view_angle_rad
            + 1.0 - np.clip(metric / tolerance_m, 0.0, 1.0))
    # candidates of each target, cheapest first (infeasible ones last and never tried)
    order = np.lexsort((cost, ~cheap_ok, owner))
    start = np.searchsorted(owner[order], np.arange(n_t + 1))
    feasible_count = np.bincount(owner[cheap_ok], minlength=n_t)
    tries = np.minimum(feasible_count, lattice.occlusion_tries)
    chosen = np.full(n_t, -1)
    skip = C.occlusion_skip_m(params.ransac_distance_m)
    world_samples = plane.to_world(samples.uv_m)
    rank, width = 0, 1  # P5 on the next `width` candidates of each open target
    while True:
        todo = np.flatnonzero((chosen < 0) & (tries > rank))
        if len(todo) == 0:
            break
        take = np.minimum(width, tries[todo] - rank)
        target = np.repeat(todo, take)
        step = np.arange(len(target)) - np.repeat(np.cumsum(take) - take, take)
        cand = order[start[target] + rank + step]
        count = targets.ptr[target + 1] - targets.ptr[target]
        pts = targets.members[_ranges(targets.ptr[target], count)]
        pair_owner = np.repeat(np.arange(len(cand)), count)
        p5 = C.p5_occlusion_margin(grid, pos[cand], world_samples[pts], pair_owner,
                                   len(cand), skip)
        margins["P5"][cand] = p5
        ok = np.flatnonzero(p5 >= 0)  # candidates in cost order within each target
        first_target, first = np.unique(target[ok], return_index=True)
        chosen[first_target] = cand[ok[first]]
        rank += width
        width *= 2
    return chosen, pos, owner, dist, yaw, cost, margins


def _ranges(first: np.ndarray, count: np.ndarray) -> np.ndarray:
    """The concatenated index ranges first[i] .. first[i] + count[i] - 1."""
    start = np.repeat(first - np.concatenate([[0], np.cumsum(count)[:-1]]), count)
    return start + np.arange(int(count.sum()))


def _failure(t: int, owner: np.ndarray, margins: dict[str, np.ndarray],
             lattice: CandidateLattice) -> tuple[str, float, str]:
    mine = owner == t
    if not mine.any():
        return "P7", -math.inf, "the cell needs a distance beyond max_distance_m"
    tested = mine & ~np.isnan(margins["P5"])
    if tested.any():  # some met P1-P4 and P7: occlusion is what failed them all
        vals = margins["P5"][tested]
        best = float(vals.max())
        return "P5", best, (f"{C.NAMES['P5']} failed for all {int(tested.sum())} candidates "
                            f"that met P1-P4 and P7 (of {int(mine.sum())}), best margin "
                            f"{best:.4g} {C.UNITS['P5']}")
    counts = {}
    for k in ALL:
        vals = margins[k][mine]
        known = ~np.isnan(vals)
        counts[k] = int((vals[known] < -lattice.feasible_tolerance).sum())
    worst = max(counts, key=lambda k: counts[k])
    vals = margins[worst][mine]
    best = float(np.nanmax(vals)) if np.isfinite(np.nanmax(vals)) else -math.inf
    total = int(mine.sum())
    detail = (f"{C.NAMES[worst]} failed for {counts[worst]} of {total} candidates, best "
              f"margin {best:.4g} {C.UNITS[worst]}")
    return worst, best, detail


def choose_poses(plane: Plane, cells: Cells, samples: PlaneSamples, grid: Grid,
                 index: ClearanceIndex, camera: Camera, params: PlannerParams,
                 position_tolerance_m: float,
                 lattice: CandidateLattice = CandidateLattice()) -> PoseResult:
    """Pick the cheapest feasible pose for every cell; split and report the rest."""
    targets = _Targets(cells.centre_uv_m, cells.half_m, cells.ptr, cells.members,
                       np.arange(len(cells)))
    views_c, views_h, views_cell = [], [], []
    out_pos, out_yaw, out_dist, out_cost = [], [], [], []
    out_margins: dict[str, list] = {k: [] for k in ALL}
    rejected: list[Rejected] = []
    fixes: list[Fix] = []
    total = 0
    for depth in range(lattice.split_depth + 1):
        if len(targets.centre_uv) == 0:
            break
        chosen, pos, owner, dist, yaw, cost, margins = _place(
            plane, targets, samples, grid, index, camera, params, position_tolerance_m,
            lattice)
        total += len(pos)
        ok = chosen >= 0
        c = chosen[ok]
        views_c.append(targets.centre_uv[ok])
        views_h.append(targets.half[ok])
        views_cell.append(targets.cell[ok])
        out_pos.append(pos[c])
        out_yaw.append(yaw[c])
        out_dist.append(dist[c])
        out_cost.append(cost[c])
        for k in ALL:
            out_margins[k].append(margins[k][c])
        failed = np.flatnonzero(~ok)
        next_c, next_h, next_ptr, next_mem, next_cell = [], [], [0], [], []
        for t in failed:
            cell = int(targets.cell[t])
            constraint, margin, detail = _failure(t, owner, margins, lattice)
            if depth < lattice.split_depth:
                sub_c, sub_h, sub_ptr, sub_mem = split_cell(
                    _as_cells(targets, t), 0, params.overlap_x, params.overlap_y, samples)
                fixes.append(Fix(cell, "split 2x2", f"{len(sub_c)} sub-views with points "
                                 f"after: {detail}"))
                for j in range(len(sub_c)):
                    next_c.append(sub_c[j])
                    next_h.append(sub_h[j])
                    mem = sub_mem[sub_ptr[j]:sub_ptr[j + 1]]
                    next_mem.append(mem)
                    next_ptr.append(next_ptr[-1] + len(mem))
                    next_cell.append(cell)
            else:
                rejected.append(Rejected(cell, constraint, margin,
                                         f"cell {cell}: {constraint} {detail}"))
        targets = _Targets(np.array(next_c).reshape(-1, 2), np.array(next_h).reshape(-1, 2),
                           np.array(next_ptr, dtype=np.int64),
                           (np.concatenate(next_mem) if next_mem
                            else np.zeros(0, dtype=np.int64)),
                           np.array(next_cell, dtype=np.int64))
    poses = Poses(np.concatenate(views_c), np.concatenate(views_h),
                  np.concatenate(views_cell).astype(int), np.concatenate(out_pos),
                  np.concatenate(out_yaw), np.concatenate(out_dist),
                  np.concatenate(out_cost), {k: np.concatenate(v) for k, v in
                                             out_margins.items()})
    for fix_index, fix in enumerate(fixes):
        placed = int((poses.cell == fix.cell).sum())
        fixes[fix_index] = Fix(fix.cell, fix.action, f"{fix.outcome}; {placed} placed")
    return PoseResult(poses, tuple(rejected), tuple(fixes), total)


def _as_cells(targets: _Targets, t: int) -> Cells:
    """A one-cell ``Cells`` view of target ``t`` (for ``split_cell``)."""
    one = np.array([0])
    return Cells(targets.centre_uv[t:t + 1], targets.half[t:t + 1], targets.centre_uv[t:t + 1],
                 targets.centre_uv[t:t + 1], np.zeros((1, 2), int), one, one,
                 np.array([0, 0]), np.zeros(0, np.int64), (0.0, 0.0), (0.0, 0.0))
