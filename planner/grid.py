"""The voxel occupancy grid, its free space, the region's outline and the fast line-of-sight
and ray tests.

One grid at ``voxel_size_m`` covers the flight volume and the plane of interest with a
margin. ``occupied`` marks voxels holding any cloud point; ``occluder`` the same without
the plane's own inliers (what can block a view, P5). A voxel is ``free`` (inside the
flight volume) when no occupied voxel lies in the cube of ``h`` voxels around it, ``h``
chosen so that every voxel centre outside the cube is at least ``epsilon + 2 *
half_diagonal + step / 2`` away (chessboard distance never exceeds Euclidean distance):
a point anywhere in a free voxel is then at least epsilon plus half a sampling step from
every cloud point, and any straight segment whose samples (at ``step_m``) all fall in
free voxels keeps epsilon everywhere. The cube is a separable maximum filter (three 1-D
passes), about eight times faster than a Euclidean distance transform; it is more
conservative along diagonals, and what it rejects is checked exactly (KD-tree) where it
matters (``segments_clear``, the path search).

Space the scan never saw is not known to be free. The planner flies only inside the
flight volume (the config's, else the cloud's bounding box less the clearance) and
treats everything inside it that holds no point as air.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from mission.clearance import ClearanceIndex, bounds_m, clearance_m


@dataclass(frozen=True, slots=True)
class Surround:
    """Where the plane of interest meets what stands around it (a reveal, a frame), for
    the ray tests (P5).

    origin_m, u, v, normal (3,): the plane's frame; lo_uv_m (2,) the lower corner of
    the raster, pixel_m its pixel; signed_m (a, b) float32 the signed in-plane distance
    from each pixel centre to the region's outline (positive inside the region, where
    the plane's inliers are); band_m: obstacle points whose projection lies within this
    of the outline belong to the surround's surface (the scan's noise spreads them over
    the band); tolerance_m: how far outside the outline a ray may pass and still be
    "over the region".
    """

    origin_m: np.ndarray
    u: np.ndarray
    v: np.ndarray
    normal: np.ndarray
    lo_uv_m: np.ndarray
    pixel_m: float
    signed_m: np.ndarray
    band_m: float
    tolerance_m: float
    standing_spread_m: float
    """A voxel whose obstacle points spread (std) at least this much along the plane
    normal holds a surface standing on the plane (a reveal), not one facing the camera."""

    def signed_distance_m(self, points_m: np.ndarray) -> np.ndarray:
        """(n,) signed in-plane distance of the points' projections to the outline (m;
        far outside the raster: -inf)."""
        d = np.asarray(points_m, dtype=float).reshape(-1, 3) - self.origin_m
        uv = np.column_stack([d @ self.u, d @ self.v])
        index = np.floor((uv - self.lo_uv_m) / self.pixel_m).astype(np.int64)
        shape = np.array(self.signed_m.shape)
        ok = ((index >= 0) & (index < shape)).all(axis=1)
        out = np.full(len(uv), -np.inf)
        out[ok] = self.signed_m[index[ok, 0], index[ok, 1]]
        return out


def region_surround(origin_m: np.ndarray, u: np.ndarray, v: np.ndarray, normal: np.ndarray,
                    uv_m: np.ndarray, spacing_m: float, band_m: float, tolerance_m: float,
                    standing_spread_m: float) -> Surround:
    """The outline of the region held by the plane's inliers (uv_m (k, 2)), as a signed
    distance raster.

    The raster's pixel is 1.5 x the inliers' mean spacing ``spacing_m`` (at least a
    quarter of the band): a pixel holding no inlier inside the region is then rare, and
    a 3 x 3 closing fills those. Inside distances are to the nearest outside pixel
    centre less half a pixel, and the other way round outside. The band is widened by
    one pixel: the raster places the outline to within half a pixel either way.
    """
    pixel = max(1.5 * spacing_m, band_m / 4)
    lo = uv_m.min(axis=0) - 2 * pixel
    index = np.floor((uv_m - lo) / pixel).astype(np.int64)
    shape = tuple(index.max(axis=0) + 3)
    raster = np.zeros(shape, dtype=bool)
    raster[index[:, 0], index[:, 1]] = True
    raster = ndimage.binary_closing(raster, structure=np.ones((3, 3), dtype=bool))
    inside = ndimage.distance_transform_edt(raster) * pixel - pixel / 2
    outside = ndimage.distance_transform_edt(~raster) * pixel - pixel / 2
    signed = np.where(raster, inside, -outside).astype(np.float32)
    signed.setflags(write=False)
    return Surround(np.asarray(origin_m, float), np.asarray(u, float), np.asarray(v, float),
                    np.asarray(normal, float), lo, pixel, signed, band_m + pixel,
                    tolerance_m, standing_spread_m)


@dataclass(frozen=True, slots=True)
class Grid:
    """A voxel grid over the cloud frame.

    origin_m (3,) the lower corner of voxel (0, 0, 0); voxel_m its edge; occupied,
    occluder, free (nx, ny, nz) bool; flight_min_m,
    flight_max_m (3,) the flight volume; clearance_m epsilon; step_m the sampling step
    of segment tests.
    """

    origin_m: np.ndarray
    voxel_m: float
    occupied: np.ndarray
    occluder: np.ndarray
    free: np.ndarray
    flight_min_m: np.ndarray
    flight_max_m: np.ndarray
    clearance_m: float
    step_m: float
    occluder_keys: np.ndarray
    """(q,) sorted flat voxel index of every occluder point (for exact ray tests)."""
    occluder_points_m: np.ndarray
    """(q, 3) the occluder points in that order."""
    surround: Surround | None = None
    """The plane region's outline, when the ray tests should know it (``rays_blocked``)."""

    @property
    def shape(self) -> tuple[int, int, int]:
        """(nx, ny, nz) voxels."""
        return self.occupied.shape

    @property
    def half_diagonal_m(self) -> float:
        """Half the voxel diagonal: the farthest a point lies from its voxel centre."""
        return self.voxel_m * math.sqrt(3) / 2

    def index_of(self, points_m: np.ndarray) -> np.ndarray:
        """(n, 3) int voxel indices (may be outside the grid)."""
        return np.floor((np.asarray(points_m) - self.origin_m) / self.voxel_m).astype(np.int64)

    def centre_of(self, index: np.ndarray) -> np.ndarray:
        """(n, 3) voxel centres of (n, 3) indices."""
        return self.origin_m + (np.asarray(index) + 0.5) * self.voxel_m

    def in_grid(self, index: np.ndarray) -> np.ndarray:
        """(n,) bool: the (n, 3) indices lie inside the grid."""
        return ((index >= 0) & (index < np.array(self.shape))).all(axis=-1)

    def lookup(self, array: np.ndarray, points_m: np.ndarray, outside: bool) -> np.ndarray:
        """(n,) values of a (nx, ny, nz) bool ``array`` at points; ``outside`` beyond the grid."""
        index = self.index_of(points_m)
        inside = self.in_grid(index)
        result = np.full(len(index), outside)
        i = index[inside]
        result[inside] = array[i[:, 0], i[:, 1], i[:, 2]]
        return result

    def in_flight_volume(self, points_m: np.ndarray) -> np.ndarray:
        """(n,) bool: the points lie inside the flight volume."""
        p = np.asarray(points_m)
        return ((p >= self.flight_min_m) & (p <= self.flight_max_m)).all(axis=-1)


def _cube_half(distance_m: float, voxel_m: float) -> int:
    """Half size (voxels) of the cube that must be empty around a voxel for every voxel
    centre outside it to lie at least ``distance_m`` away.

    Outside a cube of half size h the nearest voxel centre is h + 1 voxels away along an
    axis, and at least that far in any direction (chessboard <= Euclidean distance).

    >>> _cube_half(0.9964, 0.2), _cube_half(1.0, 0.2)
    (4, 4)
    """
    return max(0, math.ceil(distance_m / voxel_m) - 1)


def _voxel_order(keys: np.ndarray) -> np.ndarray:
    """(n,) a stable order sorting the non-negative int ``keys`` (n,).

    Least-significant-digit radix sort on two 16-bit digits: numpy's stable argsort is a
    radix sort for 16-bit integers (linear time), about three times faster here than
    the merge sort it uses on wider keys.

    >>> _voxel_order(np.array([70000, 3, 65539, 3])).tolist()
    [1, 3, 2, 0]
    """
    keys = np.asarray(keys)
    if len(keys) == 0 or int(keys.max()) >= 2 ** 32:
        return np.argsort(keys, kind="stable")
    low = np.argsort((keys & 0xFFFF).astype(np.uint16), kind="stable")
    if int(keys.max()) < 2 ** 16:
        return low
    high = np.argsort((keys[low] >> 16).astype(np.uint16), kind="stable")
    return low[high]


_CHUNK_POINTS = 1 << 16
"""Points per chunk of ``build_grid``'s pass: its temporaries (a few MB) stay in cache."""


def _chunk_voxels(points: np.ndarray, lo: np.ndarray, voxel_m: float, shape: tuple[int, ...],
                  view_lo: np.ndarray, view_hi: np.ndarray, wide: type
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For (c, 3) points: (c,) in the grid, (c,) in the grid and the view box, and their
    flat voxel keys (meaningful where in the grid)."""
    inv = 1.0 / voxel_m
    inside = np.ones(len(points), dtype=bool)
    in_view = np.ones(len(points), dtype=bool)
    keys = np.zeros(len(points), dtype=wide)
    for a in range(3):
        column = points[:, a]
        in_view &= column >= view_lo[a]
        in_view &= column <= view_hi[a]
        scaled = column - lo[a]
        scaled *= inv
        inside &= scaled >= 0
        inside &= scaled < shape[a]
        keys *= wide(shape[a])
        keys += np.where(inside, scaled, 0).astype(wide)
    in_view &= inside
    return inside, in_view, keys


def grid_reach_m(voxel_m: float, clearance_m: float) -> float:
    """How far beyond the flight volume and the plane the grid reaches, and the exact
    index beyond the candidate region: every point that can matter for a clearance
    test at ``clearance_m`` (epsilon, a voxel's diagonal, a sampling step and a voxel).

    >>> round(grid_reach_m(0.2, 1.0), 4)
    1.6464
    """
    half_diag = voxel_m * math.sqrt(3) / 2
    return clearance_m + 2 * half_diag + voxel_m / 2 + voxel_m


def default_flight_volume(points_m: np.ndarray, clearance_m: float) -> tuple[np.ndarray,
                                                                             np.ndarray]:
    """The cloud's bounding box less the clearance on every side."""
    lo, hi = bounds_m(points_m)
    return lo + clearance_m, hi - clearance_m


def build_grid(points_m: np.ndarray, plane_index: np.ndarray, voxel_m: float,
               clearance_m: float, flight_min_m: np.ndarray, flight_max_m: np.ndarray,
               also_cover_min_m: np.ndarray, also_cover_max_m: np.ndarray,
               view_min_m: np.ndarray | None = None,
               view_max_m: np.ndarray | None = None,
               surround: Surround | None = None, free_space: bool = True) -> Grid:
    """Occupancy, occluders and free space.

    points_m (n, 3) the whole cloud; plane_index (k,) the plane's inliers (not
    occluders); the grid covers the flight volume and ``also_cover`` (the plane) with a
    margin that holds every point able to matter for the clearance. ``view_min_m`` /
    ``view_max_m`` bound every view ray that will be tested (the cameras and the plane):
    occluders outside that box are left out of the ray tests (default: the whole grid).
    ``surround`` is kept for the ray tests (see ``rays_blocked``). Without
    ``free_space`` (a caller that only tests rays and clearance exactly), ``free`` is
    left all False and its dilation is skipped.

    One pass over the cloud, in chunks that stay in cache: each point's voxel index is
    computed once (column by column, truncation of non-negative values); occupancy is a
    flat boolean scatter, no ``np.unique``; only the occluders inside the view box are
    sorted by voxel (for the exact ray tests); free space is a cube dilation of the
    occupancy (see the module).
    """
    step = voxel_m / 2
    half_diag = voxel_m * math.sqrt(3) / 2
    reach = grid_reach_m(voxel_m, clearance_m)
    lo = np.minimum(flight_min_m, also_cover_min_m) - reach
    hi = np.maximum(flight_max_m, also_cover_max_m) + reach
    shape = tuple(int(s) for s in np.ceil((hi - lo) / voxel_m).astype(int))
    points = np.asarray(points_m, dtype=float)
    occupied = np.zeros(int(np.prod(shape)), dtype=bool)
    wide = np.int64 if len(occupied) >= 2 ** 31 else np.int32
    if view_min_m is not None:
        view_lo = np.asarray(view_min_m) - voxel_m
        view_hi = np.asarray(view_max_m) + voxel_m
    else:
        view_lo, view_hi = np.full(3, -np.inf), np.full(3, np.inf)
    not_plane = np.ones(len(points), dtype=bool)
    not_plane[np.asarray(plane_index, dtype=np.int64)] = False  # the plane's own points
    chosen_parts, key_parts = [], []
    for start in range(0, len(points), _CHUNK_POINTS):
        chunk = slice(start, start + _CHUNK_POINTS)
        inside, in_view, keys = _chunk_voxels(points[chunk], lo, voxel_m, shape, view_lo,
                                              view_hi, wide)
        occupied[keys[inside]] = True
        in_view &= not_plane[chunk]
        chosen_parts.append(np.flatnonzero(in_view) + start)
        key_parts.append(keys[in_view])
    chosen = np.concatenate(chosen_parts) if chosen_parts else np.zeros(0, np.int64)
    keys = np.concatenate(key_parts) if key_parts else np.zeros(0, wide)
    occluder = np.zeros_like(occupied)
    occluder[keys] = True
    order = _voxel_order(keys)
    # row gathers: np.take is fastest on C-ordered rows, fancy indexing on columns
    occluder_points = (np.take(points, chosen[order], axis=0) if points.flags.c_contiguous
                       else points[chosen[order]])
    keys = keys[order].astype(np.int64)
    occupied = occupied.reshape(shape)
    occluder = occluder.reshape(shape)
    if free_space:
        need = clearance_m + 2 * half_diag + step / 2
        near = ndimage.maximum_filter(occupied, size=2 * _cube_half(need, voxel_m) + 1,
                                      mode="constant", cval=False)
        centres = [lo[a] + (np.arange(shape[a]) + 0.5) * voxel_m for a in range(3)]
        in_volume = [(c >= flight_min_m[a]) & (c <= flight_max_m[a])
                     for a, c in enumerate(centres)]
        volume = (in_volume[0][:, None, None] & in_volume[1][None, :, None]
                  & in_volume[2][None, None])
        free = volume & ~near
    else:
        free = np.zeros_like(occupied)
    for a in (occupied, occluder, free, keys, occluder_points):
        a.setflags(write=False)
    return Grid(lo, voxel_m, occupied, occluder, free, np.asarray(flight_min_m, float),
                np.asarray(flight_max_m, float), clearance_m, step, keys, occluder_points,
                surround)


def _samples(a: np.ndarray, b: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples along segments a[i] -> b[i] at a spacing <= step_m, ends included."""
    length = np.linalg.norm(b - a, axis=1)
    pieces = np.maximum(1, np.ceil(length / step_m)).astype(np.int64)
    owner = np.repeat(np.arange(len(a)), pieces + 1)
    first = np.concatenate([[0], np.cumsum(pieces + 1)[:-1]])
    k = np.arange(len(owner)) - np.repeat(first, pieces + 1)
    t = k / np.repeat(pieces, pieces + 1)
    return a[owner] + t[:, None] * (b - a)[owner], owner


def segments_clear(grid: Grid, exact: ClearanceIndex | None, a_m: np.ndarray,
                   b_m: np.ndarray) -> np.ndarray:
    """(m,) bool: each segment a[i] -> b[i] stays in the flight volume and keeps epsilon.

    Samples in free voxels pass on the grid's bound; the others (near obstacles or near
    the ends, which may sit closer to obstacles than the grid's bound allows) are checked
    exactly against ``exact`` when they lie inside its cropped region, and must keep
    epsilon plus one sampling step: then every point of the segment keeps epsilon plus
    half a step, which is what an independent check sampling at the same step (the plan
    verification: sample distance less half the spacing) can confirm.
    """
    a = np.asarray(a_m, dtype=float).reshape(-1, 3)
    b = np.asarray(b_m, dtype=float).reshape(-1, 3)
    if len(a) == 0:
        return np.zeros(0, dtype=bool)
    samples, owner = _samples(a, b, grid.step_m)
    ok = grid.lookup(grid.free, samples, outside=False)
    doubt = ~ok & grid.in_flight_volume(samples)
    if exact is not None and doubt.any():
        need = grid.clearance_m + grid.step_m
        if exact.reach_m >= need:
            ok[doubt] = clearance_m(exact, samples[doubt]) >= need
    clear = np.ones(len(a), dtype=bool)
    np.logical_and.at(clear, owner, ok)
    return clear


def rays_blocked(grid: Grid, origins_m: np.ndarray, targets_m: np.ndarray,
                 skip_m: float, radius_m: float, chunk: int = 200_000) -> np.ndarray:
    """(m,) bool: an obstacle point lies within ``radius_m`` of the ray origin -> target.

    Rays are first walked through the occluder voxels (at ``step_m``); only rays that
    meet one are tested exactly against the points in the voxels they met. The last
    ``skip_m`` before the target is not tested (the target's own surface and its noise).

    With ``grid.surround``, a point of the surround's surface does not block a ray that
    runs over the region beside it. Such a point projects within ``band_m`` of the
    region's outline and its voxel's points stand on the plane (spread along the normal:
    a reveal, not a surface facing the camera); the ray, where it passes the point and a
    voxel edge further toward the camera, is over the region (no more than
    ``tolerance_m`` outside the outline): it runs beside the surround, not across it. A
    ray to a point at the region's edge runs almost parallel to the reveal for as long
    as the reveal is deep; point samples of that surface, spread by the scan's noise
    over a band a few centimetres wide, would otherwise block it although it never
    crosses the surface. A ray that enters the recess from beyond the outline (an
    oblique view from the reveal's far side) crosses the outline where it meets the
    reveal, and stays blocked.
    """
    o = np.asarray(origins_m, dtype=float).reshape(-1, 3)
    t = np.asarray(targets_m, dtype=float).reshape(-1, 3)
    blocked = np.zeros(len(o), dtype=bool)
    if len(o) == 0:
        return blocked
    direction = t - o
    length = np.linalg.norm(direction, axis=1)
    usable = np.maximum(length - skip_m, 0.0)
    unit = direction / np.maximum(length, 1e-12)[:, None]
    steps = int(np.ceil(usable.max() / grid.step_m)) + 1
    rows = max(1, chunk // steps)
    ts = (np.arange(steps) * (grid.step_m / grid.voxel_m)).astype(np.float32)
    shape = grid.shape
    occl = grid.occluder.ravel()
    start_v = ((o - grid.origin_m) / grid.voxel_m).astype(np.float32)  # voxel units
    unit_v = unit.astype(np.float32)
    for s in range(0, len(o), rows):
        e = min(len(o), s + rows)
        valid = ts[None, :] <= (usable[s:e, None] / grid.voxel_m)
        flat = np.zeros(valid.shape, dtype=np.int64)
        inside = valid
        for a in range(3):  # one axis at a time: (rays, steps) float32 / int64 planes
            i = np.floor(start_v[s:e, a, None] + ts[None, :] * unit_v[s:e, a, None])
            inside = inside & (i >= 0) & (i < shape[a])
            flat = flat * shape[a] + i.astype(np.int64)
        flat[~inside] = 0
        hit = inside & occl[flat]
        ray, _ = np.nonzero(hit)
        if len(ray) == 0:
            continue
        voxel = flat[hit]
        pair = np.unique(np.column_stack([ray, voxel]), axis=0)
        first = np.searchsorted(grid.occluder_keys, pair[:, 1], side="left")
        last = np.searchsorted(grid.occluder_keys, pair[:, 1], side="right")
        count = last - first
        owner = np.repeat(pair[:, 0], count) + s
        point_index = _ranges(first, count)
        point = grid.occluder_points_m[point_index]
        rel = point - o[owner]
        along = np.clip(np.einsum("ij,ij->i", rel, unit[owner]), 0.0, usable[owner])
        miss = np.linalg.norm(rel - along[:, None] * unit[owner], axis=1)
        close = np.flatnonzero(miss < radius_m)
        if grid.surround is not None and len(close):
            ray = owner[close]
            near = o[ray] + along[close, None] * unit[ray]
            back = o[ray] + np.maximum(along[close] - grid.voxel_m, 0.0)[:, None] * unit[ray]
            close = close[~_beside_surround(grid, grid.surround, point[close],
                                            point_index[close], near, back)]
        blocked[np.unique(owner[close])] = True
    return blocked


def _ranges(first: np.ndarray, count: np.ndarray) -> np.ndarray:
    """The concatenated index ranges first[i] .. first[i] + count[i] - 1."""
    start = np.repeat(first - np.concatenate([[0], np.cumsum(count)[:-1]]), count)
    return start + np.arange(int(count.sum()))


def _beside_surround(grid: Grid, surround: Surround, points_m: np.ndarray,
                     point_index: np.ndarray, ray_near_m: np.ndarray,
                     ray_back_m: np.ndarray) -> np.ndarray:
    """(h,) bool: the obstacle points (h, 3) (indices into the occluder arrays) belong to
    the surround's surface and the ray passes them over the region: where it passes
    (ray_near_m) and a voxel edge further toward the camera (ray_back_m), so that it
    does not cross the outline there."""
    result = np.abs(surround.signed_distance_m(points_m)) <= surround.band_m
    result &= surround.signed_distance_m(ray_near_m) >= -surround.tolerance_m
    result &= surround.signed_distance_m(ray_back_m) >= -surround.tolerance_m
    if not result.any():
        return result
    keys = grid.occluder_keys[point_index[result]]
    cells, which = np.unique(keys, return_inverse=True)
    first = np.searchsorted(grid.occluder_keys, cells, side="left")
    count = np.searchsorted(grid.occluder_keys, cells, side="right") - first
    members = grid.occluder_points_m[_ranges(first, count)]
    depth = (members - surround.origin_m) @ surround.normal
    owner = np.repeat(np.arange(len(cells)), count)
    mean = np.bincount(owner, weights=depth) / count
    spread = np.sqrt(np.maximum(np.bincount(owner, weights=depth ** 2) / count - mean ** 2,
                                0.0))
    standing = spread >= surround.standing_spread_m
    result[np.flatnonzero(result)] = standing[which]
    return result
