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

With a gimbal (``camera.pitches``) each cell also gets tilted candidates, moved off its
normal and pitched/turned back at it (``constraints.aim``); every margin is evaluated on
the pitched view. A cell without a feasible pose climbs the repair ladder (``RUNGS``):
its view re-cut around what hides part of it, or split 2 x 2 (smaller views can be taken
from closer, e.g. in front of a chandelier); what still fails is reported with the
constraint that failed most, its best margin, area and outline, never dropped silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mission.clearance import ClearanceIndex
from mission.config import Camera, PlannerParams
from planner import constraints as C
from planner.cells import Cells, PlaneSamples, members_of, split_cell
from planner.grid import Grid, rays_blocked
from planner.plane import Plane

GIMBAL_SLACK_RAD = math.radians(1.0)
"""A view needing a pitch beyond the gimbal's range by more than this names the limit."""
SQUARE, TILT, RECUT, SPLIT = 0, 1, 2, 3
RUNGS = ("square-on (moved within the slack, distance within [min, max])",
         "tilt and move (gimbal)", "re-cut view", "split 2x2")
"""The repair ladder, in the order it is tried: a cell's candidates square-on to it
first (shifted along the plane within the slack a larger image leaves, at distances from
the needed one to max_distance_m), then the gimbal's tilted ones; then, for a cell that
something hides from every pose, its view re-cut (the best pose keeps the largest part
of the rectangle it sees whole, the rest becomes a view of its own, so the images still
hold every sample and overlap as verified on their actual footprints); then the split.
A level camera splits before it re-cuts, so its plans stay exactly what they were
before the ladder had this rung (re-cutting only what splitting left)."""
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
    tilts: int = 3
    """With a gimbal: view angles per direction, evenly up to max_view_angle (the camera
    moved off the cell's normal and pitched/turned back at its centre)."""
    tilt_directions: int = 8
    """With a gimbal: directions in the plane the camera is moved toward (from +u, CCW)."""
    tilt_share: float = 0.97
    """The largest tilt is this share of max_view_angle (a margin left for P2)."""
    recut_depth: int = 2
    """How many times a cell's view may be re-cut around what hides part of it."""
    feasible_tolerance: float = 1e-9
    """Margins above minus this count as met (rounding at the boundary)."""
    margin_shortfall: float = 0.1
    """With a hover margin: a cell whose best view holds an error short of it (its capture
    radius, ``C.capture_radius_m``) by more than this share is split 2 x 2 when that
    brings every sub-view within this share of it (a split costs three more images; a
    view 10 % short of a 0.2 m margin, 2 cm, is kept)."""


@dataclass(frozen=True, slots=True)
class Poses:
    """The chosen views and poses (k of them).

    view_centre_uv_m (k, 2), view_half_m (k, 2): the rectangle each image must hold;
    cell (k,) the decomposition cell it belongs to; position_m (k, 3); yaw_rad (k,);
    distance_m (k,) to the plane; cost (k,); margins: constraint -> (k,); pitch_rad
    (k,) the camera's pitch (0 for a level camera).
    """

    view_centre_uv_m: np.ndarray
    view_half_m: np.ndarray
    cell: np.ndarray
    position_m: np.ndarray
    yaw_rad: np.ndarray
    distance_m: np.ndarray
    cost: np.ndarray
    margins: dict[str, np.ndarray]
    pitch_rad: np.ndarray

    def __len__(self) -> int:
        return len(self.position_m)


@dataclass(frozen=True, slots=True)
class Rejected:
    """A cell (or part of one) left without a pose, and why."""

    cell: int
    constraint: str
    margin: float
    detail: str
    polygon_uv_m: tuple[tuple[float, float], ...] = ()
    """The part left without a view: its rectangle's corners on the plane (u, v)."""
    area_m2: float = 0.0
    """The object's area inside it."""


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
    rung: np.ndarray
    """(k,) per pose, the rung of the repair ladder that placed it (``RUNGS``)."""
    hover_margin_m: float = 0.0
    """The error every pose was to hold in its worst direction (``C.capture_radius_m``)
    where any candidate allowed it."""


@dataclass(frozen=True, slots=True)
class _Targets:
    centre_uv: np.ndarray
    half: np.ndarray
    ptr: np.ndarray
    members: np.ndarray
    cell: np.ndarray
    origin: np.ndarray
    """(t,) the rung a target came from (SQUARE: an original cell, RECUT, SPLIT)."""
    splits: np.ndarray
    recuts: np.ndarray


@dataclass
class _Next:
    """The targets the fixes of one round hand to the next."""

    centre: list = field(default_factory=list)
    half: list = field(default_factory=list)
    ptr: list = field(default_factory=lambda: [0])
    members: list = field(default_factory=list)
    cell: list = field(default_factory=list)
    origin: list = field(default_factory=list)
    splits: list = field(default_factory=list)
    recuts: list = field(default_factory=list)

    def add(self, centre: np.ndarray, half: np.ndarray, members: np.ndarray, cell: int,
            origin: int, splits: int, recuts: int) -> None:
        """Queue one target."""
        self.centre.append(centre)
        self.half.append(half)
        self.members.append(members)
        self.ptr.append(self.ptr[-1] + len(members))
        self.cell.append(cell)
        self.origin.append(origin)
        self.splits.append(splits)
        self.recuts.append(recuts)

    def targets(self) -> _Targets:
        """As arrays."""
        return _Targets(np.array(self.centre).reshape(-1, 2),
                        np.array(self.half).reshape(-1, 2),
                        np.array(self.ptr, dtype=np.int64),
                        (np.concatenate(self.members) if self.members
                         else np.zeros(0, dtype=np.int64)),
                        np.array(self.cell, dtype=np.int64),
                        np.array(self.origin, dtype=np.int64),
                        np.array(self.splits, dtype=np.int64),
                        np.array(self.recuts, dtype=np.int64))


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
                lattice: CandidateLattice, margin_m: float = 0.0
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions (m, 3), owning target (m,), distance (m,) and "tilted" (m,) bool (a
    gimbal's candidate off the cell's normal) of all candidates.

    ``margin_m`` grows each target's rectangle by that much on every side: the distances
    then start where the image holds the cell plus the margin, and the shifts stay
    within the slack that leaves, so a square-on candidate keeps the cell at least
    ``margin_m`` inside its image (a level camera: P7 >= margin_m)."""
    th, tv = math.tan(camera.hfov_rad / 2), math.tan(camera.vfov_rad / 2)
    half = targets.half + margin_m
    need = np.maximum(half[:, 0] / th, half[:, 1] / tv)
    lo = np.maximum(params.min_distance_m, need * (1 + 1e-6))
    frac = np.linspace(0.0, 1.0, lattice.distances) if lattice.distances > 1 else np.zeros(1)
    d = lo[:, None] + (params.max_distance_m - lo)[:, None] * frac[None]  # (t, nd)
    off = np.linspace(-1.0, 1.0, lattice.offsets) if lattice.offsets > 1 else np.zeros(1)
    slack_u = np.maximum(d * th - half[:, :1], 0.0)
    slack_v = np.maximum(d * tv - half[:, 1:], 0.0)
    du = slack_u[:, :, None, None] * off[None, None, :, None]
    dv = slack_v[:, :, None, None] * off[None, None, None, :]
    shape = du.shape[:2] + (len(off), len(off))
    dd = np.broadcast_to(d[:, :, None, None], shape)
    du = np.broadcast_to(du, shape)
    dv = np.broadcast_to(dv, shape)
    owner = np.broadcast_to(np.arange(len(d))[:, None, None, None], shape).ravel()
    uv = targets.centre_uv[owner] + np.column_stack([du.ravel(), dv.ravel()])
    position = plane.to_world(uv, dd.ravel())
    dist = dd.ravel()
    square = len(position)
    if camera.pitches and lattice.tilts > 0:
        position, owner, dist = _tilted(plane, targets, d, params, lattice, position, owner,
                                        dist)
    tilted = np.arange(len(position)) >= square
    valid = lo[owner] <= params.max_distance_m
    return position[valid], owner[valid], dist[valid], tilted[valid]


def _tilted(plane: Plane, targets: _Targets, d: np.ndarray, params: PlannerParams,
            lattice: CandidateLattice, position: np.ndarray, owner: np.ndarray,
            dist: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Add the gimbal's candidates: at each range ``d`` (t, nd) from the cell's centre,
    moved off its normal by a view angle toward each in-plane direction (from above a
    low cell looking down, from beside a canopy looking past it), appended after the
    square-on ones."""
    theta = (params.max_view_angle_rad * lattice.tilt_share
             * np.arange(1, lattice.tilts + 1) / lattice.tilts)
    phi = 2 * math.pi * np.arange(lattice.tilt_directions) / lattice.tilt_directions
    t, nd = d.shape
    shape = (t, nd, len(theta), len(phi))
    rng = np.broadcast_to(d[:, :, None, None], shape)
    th = np.broadcast_to(theta[None, None, :, None], shape)
    ph = np.broadcast_to(phi[None, None, None, :], shape)
    tilt_owner = np.broadcast_to(np.arange(t)[:, None, None, None], shape).ravel()
    along = (rng * np.sin(th)).ravel()
    uv = targets.centre_uv[tilt_owner] + np.column_stack([along * np.cos(ph.ravel()),
                                                          along * np.sin(ph.ravel())])
    normal_m = (rng * np.cos(th)).ravel()
    tilted = plane.to_world(uv, normal_m)
    return (np.vstack([position, tilted]), np.concatenate([owner, tilt_owner]),
            np.concatenate([dist, normal_m]))


def _lattices(plane: Plane, targets: _Targets, camera: Camera, params: PlannerParams,
              lattice: CandidateLattice, hover_m: float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The candidates of ``_candidates`` and (m,) bool "plain"; with a hover margin, also
    those of the rectangles grown by it (distinct positions only, the plain lattice's
    first, plain False): the plain ones stay, so a cell placed without the margin is
    still placed with it."""
    pos, owner, dist, tilted = _candidates(plane, targets, camera, params, lattice)
    plain = np.ones(len(pos), dtype=bool)
    if hover_m <= 0:
        return pos, owner, dist, tilted, plain
    grown = _candidates(plane, targets, camera, params, lattice, hover_m)
    pos, owner, dist, tilted = (np.concatenate([a, b]) for a, b in
                                zip((pos, owner, dist, tilted), grown, strict=True))
    plain = np.arange(len(pos)) < len(plain)
    _, first = np.unique(np.column_stack([owner, pos]), axis=0, return_index=True)
    keep = np.sort(first)
    return pos[keep], owner[keep], dist[keep], tilted[keep], plain[keep]


def _place(plane: Plane, targets: _Targets, samples: PlaneSamples, grid: Grid,
           index: ClearanceIndex, camera: Camera, params: PlannerParams,
           tolerance_m: float, lattice: CandidateLattice, hover_m: float = 0.0):
    """Choose per target; returns (chosen (t,) int or -1, cand data, margins, spare).

    With ``hover_m`` > 0 the candidates whose per-axis margins hold an error of it in
    every direction (their radius ``C.capture_radius_m``, ``spare`` (m,); zeros without
    a hover margin) go first, cheapest first; a target none of them serves (P5) falls
    back to the cheapest of the plain lattice's candidates and of the grown lattice's
    others (``occlusion_tries`` each), taking the one with the largest radius."""
    n_t = len(targets.centre_uv)
    pos, owner, dist, tilted, plain = _lattices(plane, targets, camera, params, lattice,
                                                hover_m)
    g = plane.to_world(targets.centre_uv)
    yaw, pitch, wanted = C.aim(pos, g[owner], plane, camera)
    # a level camera's P2 is the thesis's view angle alone (the plan stays today's)
    given = pitch if camera.pitches else None
    m = len(pos)
    margins = {k: np.full(m, np.nan) for k in ALL}
    # one path sampling step more than epsilon: the paths leaving the pose must keep it
    # at every sample (see ``grid.segments_clear``)
    margins["P1"] = C.p1_clearance_margin(index, grid, pos, params.clearance_m + grid.step_m)
    margins["P2"] = C.p2_view_angle_margin(pos, g[owner], plane.normal,
                                           params.max_view_angle_rad, yaw, given)
    across, up = C.p7_axis_margins(pos, yaw, cell_corners(plane, targets.centre_uv,
                                                          targets.half)[owner],
                                   plane.normal, camera, given)
    margins["P7"] = np.minimum(across, up)  # C.p7_cell_margin
    bc, bh = sample_bounds(samples, targets.ptr, targets.members, targets.centre_uv,
                           targets.half)
    corners = cell_corners(plane, bc, bh)[owner].reshape(-1, 3)
    pair = np.repeat(np.arange(m), 4)
    proj = C.project(pos[pair], yaw[pair], corners, plane.normal,
                     None if given is None else given[pair])
    margins["P3"] = C.p3_resolution_margin(proj, pair, m, camera, params.max_gsd_m)
    margins["P4"] = C.p4_focus_margin(proj, pair, m, camera)
    tol = -lattice.feasible_tolerance
    cheap_ok = np.all([margins[k] >= tol for k in CHEAP], axis=0)
    gsd_worst = params.max_gsd_m - margins["P3"]
    angle = params.max_view_angle_rad - margins["P2"]
    metric = np.minimum(margins["P1"], margins["P7"])
    cost = (gsd_worst / params.max_gsd_m + angle / params.max_view_angle_rad
            + 1.0 - np.clip(metric / tolerance_m, 0.0, 1.0))
    # candidates of each target, the repair ladder's rungs in order (square-on, then
    # tilted), cheapest first within a rung (infeasible ones last and never tried); with
    # a hover margin, those that keep it before all others
    steady = np.ones(m, dtype=bool)
    spare = np.zeros(m)
    if hover_m > 0:  # the worst-direction radius, as check-mission warns by
        spare = C.capture_radius_m(C.capture_axis_margins_m(
            across, up, margins, dist, grid.step_m, params.max_gsd_m, camera))
        steady = spare >= hover_m - lattice.feasible_tolerance
    order = np.lexsort((cost, tilted, ~cheap_ok, owner))
    p5 = _P5(grid, targets, plane.to_world(samples.uv_m), pos, margins["P5"],
             C.occlusion_skip_m(params.ransac_distance_m))
    chosen = _first_unoccluded(_queue(order, owner, cheap_ok & steady,
                                      lattice.occlusion_tries), owner, n_t, p5)
    if hover_m > 0:  # the rest: the largest tolerance among what the plain lattice tries
        # and the grown lattice's others, each its own budget (neither crowds the other out)
        fallback = np.concatenate([_queue(order, owner, cheap_ok & group,
                                          lattice.occlusion_tries)
                                   for group in (plain, ~plain & ~steady)])
        _most_spare(fallback, owner, chosen, spare, p5)
    return chosen, pos, owner, dist, yaw, pitch, wanted, tilted, cost, margins, spare


@dataclass(frozen=True, slots=True)
class _P5:
    """P5 of (target, candidate) pairs, recorded into ``margins`` as tested."""

    grid: Grid
    targets: _Targets
    world_samples: np.ndarray
    pos: np.ndarray
    margins: np.ndarray
    skip_m: float

    def __call__(self, target: np.ndarray, cand: np.ndarray) -> np.ndarray:
        """(len(cand),) share: each candidate's P5 margin on its target's samples (those
        already tested are not tested again)."""
        known = ~np.isnan(self.margins[cand])
        if known.any():
            value = self.margins[cand].copy()
            value[~known] = self(target[~known], cand[~known])
            return value
        ptr = self.targets.ptr
        count = ptr[target + 1] - ptr[target]
        pts = self.targets.members[_ranges(ptr[target], count)]
        pair_owner = np.repeat(np.arange(len(cand)), count)
        value = C.p5_occlusion_margin(self.grid, self.pos[cand], self.world_samples[pts],
                                      pair_owner, len(cand), self.skip_m)
        self.margins[cand] = value
        return value


def _first_unoccluded(queue: np.ndarray, owner: np.ndarray, n_t: int, p5: _P5) -> np.ndarray:
    """(n_t,) per target the first candidate of ``queue`` (its order) that passes P5, or
    -1: P5 on the next 1, 2, 4, ... of each open target per round."""
    start = np.searchsorted(owner[queue], np.arange(n_t + 1))
    tries = np.diff(start)
    chosen = np.full(n_t, -1)
    rank, width = 0, 1  # P5 on the next `width` candidates of each open target
    while True:
        todo = np.flatnonzero((chosen < 0) & (tries > rank))
        if len(todo) == 0:
            break
        take = np.minimum(width, tries[todo] - rank)
        target = np.repeat(todo, take)
        step = np.arange(len(target)) - np.repeat(np.cumsum(take) - take, take)
        cand = queue[start[target] + rank + step]
        ok = np.flatnonzero(p5(target, cand) >= 0)  # in queue order within each target
        first_target, first = np.unique(target[ok], return_index=True)
        chosen[first_target] = cand[ok[first]]
        rank += width
        width *= 2
    return chosen


def _most_spare(queue: np.ndarray, owner: np.ndarray, chosen: np.ndarray,
                spare: np.ndarray, p5: _P5) -> None:
    """For each target still without a pose (``chosen`` -1, set in place), the candidate
    of ``queue`` with the largest ``spare`` that passes P5 (the earlier in ``queue`` on a
    tie): the open targets' candidates in that order, tried as ``_first_unoccluded``
    tries them."""
    open_ = queue[chosen[owner[queue]] < 0]
    if len(open_) == 0:
        return
    ranked = open_[np.lexsort((np.arange(len(open_)), -spare[open_], owner[open_]))]
    found = _first_unoccluded(ranked, owner, len(chosen), p5)
    chosen[found >= 0] = found[found >= 0]


def _queue(order: np.ndarray, owner: np.ndarray, member: np.ndarray,
           per_target: int) -> np.ndarray:
    """The first ``per_target`` candidates of each owner among ``member`` (bool), in
    ``order`` (sorted by owner): the ones P5 may be tried on."""
    mine = order[member[order]]
    first = np.searchsorted(owner[mine], owner[mine])
    return mine[np.arange(len(mine)) - first < per_target]


def _ranges(first: np.ndarray, count: np.ndarray) -> np.ndarray:
    """The concatenated index ranges first[i] .. first[i] + count[i] - 1."""
    start = np.repeat(first - np.concatenate([[0], np.cumsum(count)[:-1]]), count)
    return start + np.arange(int(count.sum()))


def _gimbal_note(mine: np.ndarray, wanted: np.ndarray, camera: Camera) -> str:
    """Which gimbal limit stopped most of a cell's candidates from facing it (or "")."""
    if not mine.any():
        return ""
    above = float(np.mean(wanted[mine] > camera.gimbal_pitch_max_rad + GIMBAL_SLACK_RAD))
    below = float(np.mean(wanted[mine] < camera.gimbal_pitch_min_rad - GIMBAL_SLACK_RAD))
    if max(above, below) < 0.5:
        return ""
    key, limit, need = (("gimbal_pitch_max_deg", camera.gimbal_pitch_max_rad,
                         np.median(wanted[mine])) if above >= below else
                        ("gimbal_pitch_min_deg", camera.gimbal_pitch_min_rad,
                         np.median(wanted[mine])))
    return (f"; the view needs pitch {math.degrees(need):.0f} deg, beyond {key} = "
            f"{math.degrees(limit):g}")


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


def _recut(targets: _Targets, t: int, cand: int, pos: np.ndarray, samples: PlaneSamples,
           world_samples: np.ndarray, grid: Grid, params: PlannerParams
           ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int]]:
    """Re-cut target ``t``'s rectangle around what hides part of it from pose ``cand``:
    a part on one side of every hidden sample (cut along u or v just before the nearest
    one) stays with the pose, the rest gets a view of its own. Returns the possible cuts,
    the one keeping most samples first: (kept centre, kept half, rest centre, rest half,
    kept count, hidden count); none when nothing is hidden or no side keeps a sample."""
    mem = targets.members[targets.ptr[t]:targets.ptr[t + 1]]
    blocked = rays_blocked(grid, np.repeat(pos[cand][None], len(mem), 0), world_samples[mem],
                           C.occlusion_skip_m(params.ransac_distance_m),
                           C.OcclusionSettings().point_radius_m)
    if not blocked.any() or blocked.all():
        return []
    uv = samples.uv_m[mem]
    hidden = uv[blocked]
    lo = targets.centre_uv[t] - targets.half[t]
    hi = targets.centre_uv[t] + targets.half[t]
    gap = samples.pixel_m * 1e-3  # the cut lies just before the hidden sample
    cuts = []
    for axis in (0, 1):
        for keep_low in (True, False):
            k_lo, k_hi = lo.copy(), hi.copy()
            if keep_low:
                k_hi[axis] = hidden[:, axis].min() - gap
            else:
                k_lo[axis] = hidden[:, axis].max() + gap
            inside = ((uv >= k_lo) & (uv <= k_hi)).all(axis=1)
            if k_hi[axis] <= k_lo[axis] or not inside.any():
                continue
            rest = uv[~inside]
            r_lo = np.maximum(rest.min(axis=0) - samples.pixel_m / 2, lo)
            r_hi = np.minimum(rest.max(axis=0) + samples.pixel_m / 2, hi)
            cuts.append(((k_lo + k_hi) / 2, (k_hi - k_lo) / 2, (r_lo + r_hi) / 2,
                         (r_hi - r_lo) / 2, int(inside.sum()), int(blocked.sum())))
    return sorted(cuts, key=lambda cut: -cut[4])


def choose_poses(plane: Plane, cells: Cells, samples: PlaneSamples, grid: Grid,
                 index: ClearanceIndex, camera: Camera, params: PlannerParams,
                 position_tolerance_m: float,
                 lattice: CandidateLattice = CandidateLattice(),
                 hover_margin_m: float = 0.0) -> PoseResult:
    """Pick the cheapest feasible pose for every cell, among those whose per-axis margins
    hold an error of ``hover_margin_m`` in every direction where any does; climb the
    repair ladder (``RUNGS``) for the rest and report what still fails."""
    n = len(cells)
    zeros = np.zeros(n, dtype=np.int64)
    targets = _Targets(cells.centre_uv_m, cells.half_m, cells.ptr, cells.members,
                       np.arange(n), np.full(n, SQUARE), zeros, zeros)
    views_c, views_h, views_cell = [], [], []
    out_pos, out_yaw, out_dist, out_cost, out_pitch, out_rung = [], [], [], [], [], []
    out_margins: dict[str, list] = {k: [] for k in ALL}
    rejected: list[Rejected] = []
    fixes: list[Fix] = []
    total = 0
    world_samples = plane.to_world(samples.uv_m)

    def accept(cand: np.ndarray, centre: np.ndarray, half: np.ndarray, cell: np.ndarray,
               rung: np.ndarray, place: tuple, p5: np.ndarray | None = None) -> None:
        pos, dist, yaw, pitch, cost, margins = place
        views_c.append(centre)
        views_h.append(half)
        views_cell.append(cell)
        out_pos.append(pos[cand])
        out_yaw.append(yaw[cand])
        out_dist.append(dist[cand])
        out_cost.append(cost[cand])
        out_pitch.append(pitch[cand])
        out_rung.append(rung)
        for k in ALL:
            out_margins[k].append(margins[k][cand] if k != "P5" or p5 is None else p5)

    rounds = lattice.split_depth + lattice.recut_depth + 1
    for round_index in range(rounds):
        if len(targets.centre_uv) == 0:
            break
        chosen, pos, owner, dist, yaw, pitch, wanted, tilted, cost, margins, spare = _place(
            plane, targets, samples, grid, index, camera, params, position_tolerance_m,
            lattice, hover_margin_m)
        place = (pos, dist, yaw, pitch, cost, margins)
        total += len(pos)
        ok = chosen >= 0
        splits: list[tuple] = []
        if hover_margin_m > 0 and round_index < rounds - 1:
            splits, evaluated = _split_for_margin(plane, targets, chosen, spare, samples,
                                                  grid, index, camera, params,
                                                  position_tolerance_m, lattice,
                                                  hover_margin_m)
            total += evaluated
            for t, *_ in splits:
                ok[t] = False
        c = chosen[ok]
        origin = targets.origin[ok]
        accept(c, targets.centre_uv[ok], targets.half[ok], targets.cell[ok],
               np.where(origin == SQUARE, np.where(tilted[c], TILT, SQUARE), origin), place)
        for _, sub, sub_chosen, sub_place, fix in splits:
            accept(sub_chosen, sub.centre_uv, sub.half, sub.cell, sub.origin, sub_place)
            fixes.append(fix)
        ok = chosen >= 0
        nxt = _Next()
        for t in np.flatnonzero(~ok):
            cell = int(targets.cell[t])
            constraint, margin, detail = _failure(t, owner, margins, lattice)
            if constraint in ("P2", "P7"):  # geometry: say if a gimbal limit is why
                detail += _gimbal_note(owner == t, wanted, camera)
            splits, recuts = int(targets.splits[t]), int(targets.recuts[t])
            rungs = (RECUT, SPLIT) if camera.pitches else (SPLIT, RECUT)
            done = False
            for rung in rungs if round_index < rounds - 1 else ():
                if rung == SPLIT and splits < lattice.split_depth:
                    sub_c, sub_h, sub_ptr, sub_mem = split_cell(
                        _as_cells(targets, t), 0, params.overlap_x, params.overlap_y, samples)
                    fixes.append(Fix(cell, "split 2x2", f"{len(sub_c)} sub-views with "
                                     f"points after: {detail}"))
                    for j in range(len(sub_c)):
                        nxt.add(sub_c[j], sub_h[j], sub_mem[sub_ptr[j]:sub_ptr[j + 1]], cell,
                                SPLIT, splits + 1, recuts)
                    done = True
                elif rung == RECUT and constraint == "P5" and recuts < lattice.recut_depth:
                    tested = np.flatnonzero((owner == t) & ~np.isnan(margins["P5"]))
                    cand = int(tested[np.argmax(margins["P5"][tested])])
                    cut = _first_cut(_recut(targets, t, cand, pos, samples, world_samples,
                                            grid, params), plane, pos[cand], yaw[cand],
                                     pitch[cand] if camera.pitches else None, params)
                    if cut is None:
                        continue
                    k_c, k_h, r_c, r_h, kept, hidden = cut
                    accept(np.array([cand]), k_c[None], k_h[None], np.array([cell]),
                           np.array([RECUT]), place, np.zeros(1))
                    r_ptr, r_mem = members_of(samples, r_c[None], r_h[None])
                    nxt.add(r_c, r_h, r_mem, cell, RECUT, splits, recuts + 1)
                    fixes.append(Fix(cell, "re-cut view", f"the best pose keeps {kept} "
                                     f"samples it sees whole; {len(r_mem)} go to a new view "
                                     f"({hidden} were hidden) after: {detail}"))
                    done = True
                if done:
                    break
            if not done:
                rejected.append(Rejected(cell, constraint, margin,
                                         f"cell {cell}: {constraint} {detail}",
                                         _outline(targets, t),
                                         _area_m2(targets, t, samples)))
        targets = nxt.targets()
    poses = Poses(np.concatenate(views_c), np.concatenate(views_h),
                  np.concatenate(views_cell).astype(int), np.concatenate(out_pos),
                  np.concatenate(out_yaw), np.concatenate(out_dist),
                  np.concatenate(out_cost), {k: np.concatenate(v) for k, v in
                                             out_margins.items()},
                  np.concatenate(out_pitch))
    for fix_index, fix in enumerate(fixes):
        placed = int((poses.cell == fix.cell).sum())
        fixes[fix_index] = Fix(fix.cell, fix.action, f"{fix.outcome}; {placed} placed")
    return PoseResult(poses, tuple(rejected), tuple(fixes), total,
                      np.concatenate(out_rung).astype(int), hover_margin_m)


def _split_for_margin(plane: Plane, targets: _Targets, chosen: np.ndarray,
                      spare_m: np.ndarray, samples: PlaneSamples, grid: Grid,
                      index: ClearanceIndex, camera: Camera, params: PlannerParams,
                      position_tolerance_m: float, lattice: CandidateLattice,
                      hover_m: float) -> tuple[list[tuple], int]:
    """The targets placed short of the hover margin (by more than
    ``lattice.margin_shortfall``) that a 2 x 2 split brings to it: every sub-view placed
    and none short by as much (a split that only narrows the gap is not worth its
    images: the cell keeps its single view and is reported). Returns, per such target,
    (t, the sub-view targets, their chosen candidates, their ``place`` tuple, the Fix),
    and how many candidates were evaluated (all sub-views are placed in one ``_place``
    call)."""
    placed = np.flatnonzero(chosen >= 0)
    spare = spare_m[chosen[placed]]
    enough = hover_m * (1 - lattice.margin_shortfall)
    sub_half = targets.half[placed] / np.array([2 - params.overlap_x, 2 - params.overlap_y])
    reach = np.array([math.tan(camera.hfov_rad / 2), math.tan(camera.vfov_rad / 2)])
    # a sub-view can keep the margin only from where its image holds it plus the margin
    reachable = ((sub_half + enough) / reach).max(axis=1) <= params.max_distance_m
    short = (spare < enough) & (targets.splits[placed] < lattice.split_depth) & reachable
    trial, parent = _Next(), []
    for t in placed[short]:
        sub_c, sub_h, sub_ptr, sub_mem = split_cell(_as_cells(targets, t), 0,
                                                    params.overlap_x, params.overlap_y,
                                                    samples)
        for j in range(len(sub_c)):
            trial.add(sub_c[j], sub_h[j], sub_mem[sub_ptr[j]:sub_ptr[j + 1]],
                      int(targets.cell[t]), SPLIT, int(targets.splits[t]) + 1,
                      int(targets.recuts[t]))
            parent.append(t)
    if not parent:
        return [], 0
    subs = trial.targets()
    parent = np.array(parent)
    sub_chosen, pos, owner, dist, yaw, pitch, _, _, cost, sub_margins, radius = _place(
        plane, subs, samples, grid, index, camera, params, position_tolerance_m, lattice,
        hover_m)
    sub_spare = np.where(sub_chosen >= 0, radius[sub_chosen], -np.inf)
    out = []
    for t, single in zip(placed[short], spare[short], strict=True):
        mine = np.flatnonzero(parent == t)
        worst = float(sub_spare[mine].min())
        if worst < enough:
            continue
        keep = np.zeros(len(parent), dtype=bool)
        keep[mine] = True
        sub = _Targets(subs.centre_uv[keep], subs.half[keep], np.zeros(1, np.int64),
                       np.zeros(0, np.int64), subs.cell[keep], subs.origin[keep],
                       subs.splits[keep], subs.recuts[keep])
        fix = Fix(int(targets.cell[t]), "split 2x2",
                  f"for the hover margin {hover_m:.3g} m: the best single view holds "
                  f"{single:.3f} m in its worst direction, its {len(mine)} sub-views at "
                  f"least {worst:.3f} m")
        out.append((t, sub, sub_chosen[keep], (pos, dist, yaw, pitch, cost, sub_margins),
                    fix))
    return out, len(pos)


def _first_cut(cuts: list, plane: Plane, position_m: np.ndarray, yaw_rad: float,
               pitch_rad: float | None, params: PlannerParams):
    """The first cut whose kept view the pose still sees within the view angle (P2 is
    taken at a view's centre, and the kept part's centre moved), or None."""
    for cut in cuts:
        p2 = C.p2_view_angle_margin(position_m[None], plane.to_world(cut[0][None]),
                                    plane.normal, params.max_view_angle_rad,
                                    np.array([yaw_rad]),
                                    None if pitch_rad is None else np.array([pitch_rad]))
        if p2[0] >= 0:
            return cut
    return None


def _outline(targets: _Targets, t: int) -> tuple[tuple[float, float], ...]:
    """The (u, v) corners (m) of target ``t``'s rectangle, counter-clockwise."""
    c, h = targets.centre_uv[t], targets.half[t]
    return tuple((float(c[0] + sx * h[0]), float(c[1] + sy * h[1]))
                 for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)))


def _area_m2(targets: _Targets, t: int, samples: PlaneSamples) -> float:
    """The object's area inside target ``t`` (its raster pixels holding points, m^2)."""
    return float((targets.ptr[t + 1] - targets.ptr[t]) * samples.pixel_m ** 2)


def _as_cells(targets: _Targets, t: int) -> Cells:
    """A one-cell ``Cells`` view of target ``t`` (for ``split_cell``)."""
    one = np.array([0])
    return Cells(targets.centre_uv[t:t + 1], targets.half[t:t + 1], targets.centre_uv[t:t + 1],
                 targets.centre_uv[t:t + 1], np.zeros((1, 2), int), one, one,
                 np.array([0, 0]), np.zeros(0, np.int64), (0.0, 0.0), (0.0, 0.0))
