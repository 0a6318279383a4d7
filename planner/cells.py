"""Stage 2: exact cellular decomposition of the plane of interest into camera views.

Each cell is the footprint of one image seen square-on at the working distance
(``rect``: centre and half size in plane coordinates). Cell centres step by the
footprint times (1 - overlap), so neighbouring cells overlap by at least the required
ratio (P6) and, being a regular grid, are connected (P8). The cells' ``tiles`` (the
step-sized rectangles around the centres, the outer ones stretched to the region's
edge) partition the region, so every inlier lies in some cell (P7). Cells whose tile
holds no inlier are dropped; holes in the region simply produce no cell.

The plane is also sampled on a raster (``sample_pixel_m``): the pixel centres that hold
inliers are the points the pose constraints P3-P5 are evaluated on, and ``members``
lists, per cell, the samples inside its rectangle (CSR: ``ptr``, ``members``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.config import Camera, PlannerParams
from planner.plane import Plane


@dataclass(frozen=True, slots=True)
class PlaneSamples:
    """Raster of the region: uv_m (s, 2) the mean of the inliers in each pixel holding
    any (a mean, not the pixel centre: at the region's edge a pixel centre can lie behind
    the wall around it)."""

    uv_m: np.ndarray
    pixel_m: float
    count: np.ndarray
    """(s,) inliers in each pixel."""
    interior: np.ndarray
    """(s,) bool: all eight neighbour pixels hold inliers too (not on the region's edge,
    where the plane meets a reveal or a frame)."""


@dataclass(frozen=True, slots=True)
class Cells:
    """Cells in plane coordinates.

    centre_uv_m (c, 2); half_m (c, 2) half width/height of the rectangle to capture;
    tile_lo_m, tile_hi_m (c, 2) the partition; grid_ij (c, 2) int column/row; parent
    (c,) the index of the original cell a split cell came from (its own index when not
    split); inliers (c,) inlier count of the tile; ptr (c + 1,), members (total,) the
    samples inside each rectangle.
    """

    centre_uv_m: np.ndarray
    half_m: np.ndarray
    tile_lo_m: np.ndarray
    tile_hi_m: np.ndarray
    grid_ij: np.ndarray
    parent: np.ndarray
    inliers: np.ndarray
    ptr: np.ndarray
    members: np.ndarray
    step_m: tuple[float, float]
    footprint_m: tuple[float, float]

    def __len__(self) -> int:
        return len(self.centre_uv_m)

    def samples_of(self, cell: int) -> np.ndarray:
        """(k,) indices of the samples inside ``cell``'s rectangle."""
        return self.members[self.ptr[cell]:self.ptr[cell + 1]]


def sample_plane(plane: Plane, pixel_m: float) -> PlaneSamples:
    """Raster the inliers at ``pixel_m``; one sample (the inliers' mean) per pixel holding any."""
    pix = np.floor(plane.uv_m / pixel_m).astype(np.int64)
    lo = pix.min(axis=0)
    pix -= lo
    width = int(pix[:, 1].max()) + 1
    flat, inverse, count = np.unique(pix[:, 0] * width + pix[:, 1], return_inverse=True,
                                     return_counts=True)
    mean = np.zeros((len(flat), 2))
    np.add.at(mean, inverse, plane.uv_m)
    i, j = flat // width, flat % width
    raster = np.zeros((int(i.max()) + 3, width + 2), dtype=bool)
    raster[i + 1, j + 1] = True
    interior = np.ones(len(flat), dtype=bool)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            interior &= raster[i + 1 + di, j + 1 + dj]
    return PlaneSamples(mean / count[:, None], pixel_m, count, interior)


def on_edge(samples: PlaneSamples, uv_m: np.ndarray) -> np.ndarray:
    """(n,) bool: the plane points at ``uv_m`` (n, 2) fall in an edge pixel of the region
    (or outside it)."""
    pix = np.floor(samples.uv_m / samples.pixel_m).astype(np.int64)
    lo = pix.min(axis=0)
    shape = pix.max(axis=0) - lo + 1
    raster = np.zeros(tuple(shape), dtype=np.int8)  # 0 none, 1 edge, 2 interior
    raster[pix[:, 0] - lo[0], pix[:, 1] - lo[1]] = np.where(samples.interior, 2, 1)
    q = np.floor(np.asarray(uv_m) / samples.pixel_m).astype(np.int64) - lo
    ok = ((q >= 0) & (q < shape)).all(axis=1)
    result = np.ones(len(q), dtype=bool)
    result[ok] = raster[q[ok, 0], q[ok, 1]] != 2
    return result


def _axis(lo: float, hi: float, size: float, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres and tile edges (n + 1,) covering [lo, hi] with views of ``size``."""
    span = hi - lo
    n = 1 if span <= size else int(math.ceil((span - size) / step - 1e-9)) + 1
    mid = (lo + hi) / 2
    centres = mid + (np.arange(n) - (n - 1) / 2) * step
    edges = np.concatenate([[lo], (centres[:-1] + centres[1:]) / 2, [hi]])
    return centres, edges


def members_of(samples: PlaneSamples, centre_uv_m: np.ndarray,
               half_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CSR (ptr, members) of the samples inside each rectangle (centre, half)."""
    uv = samples.uv_m
    order = np.argsort(uv[:, 0], kind="stable")
    u_sorted = uv[order, 0]
    lists = []
    for c, h in zip(centre_uv_m, half_m, strict=True):
        a, b = np.searchsorted(u_sorted, [c[0] - h[0], c[0] + h[0]], side="left")
        cand = order[a:b]
        keep = np.abs(uv[cand, 1] - c[1]) <= h[1]
        lists.append(np.sort(cand[keep]))
    ptr = np.concatenate([[0], np.cumsum([len(m) for m in lists])]).astype(np.int64)
    members = np.concatenate(lists) if lists else np.zeros(0, dtype=np.int64)
    return ptr, members.astype(np.int64)


def decompose(plane: Plane, samples: PlaneSamples, camera: Camera,
              params: PlannerParams) -> Cells:
    """Cut the region into footprint-sized cells at ``params.desired_distance_m``."""
    width, height = camera.footprint_m(params.desired_distance_m)
    step = (width * (1 - params.overlap_x), height * (1 - params.overlap_y))
    lo = plane.uv_m.min(axis=0)
    hi = plane.uv_m.max(axis=0)
    cu, eu = _axis(lo[0], hi[0], width, step[0])
    cv, ev = _axis(lo[1], hi[1], height, step[1])
    col = np.clip(np.searchsorted(eu, plane.uv_m[:, 0], side="right") - 1, 0, len(cu) - 1)
    row = np.clip(np.searchsorted(ev, plane.uv_m[:, 1], side="right") - 1, 0, len(cv) - 1)
    counts = np.zeros((len(cu), len(cv)), dtype=np.int64)
    np.add.at(counts, (col, row), 1)
    # row-major from the bottom left, as a viewer reads the wall
    jj, ii = np.nonzero(counts.T)
    centre = np.column_stack([cu[ii], cv[jj]])
    half = np.tile([width / 2, height / 2], (len(ii), 1))
    tile_lo = np.column_stack([eu[ii], ev[jj]])
    tile_hi = np.column_stack([eu[ii + 1], ev[jj + 1]])
    ptr, members = members_of(samples, centre, half)
    index = np.arange(len(ii))
    return Cells(centre, half, tile_lo, tile_hi, np.column_stack([ii, jj]), index,
                 counts[ii, jj], ptr, members, step, (width, height))


def split_cell(cells: Cells, cell: int, overlap_x: float, overlap_y: float,
               samples: PlaneSamples) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A local fix: 2 x 2 smaller rectangles covering ``cell``'s rectangle.

    Each sub-rectangle is ``size / (2 - overlap)`` so that neighbouring ones overlap by
    the required ratio and together cover the parent. Returns centres (k, 2), halves
    (k, 2) and the CSR members of the sub-cells holding samples.
    """
    c = cells.centre_uv_m[cell]
    h = cells.half_m[cell]
    sub_half = h / np.array([2 - overlap_x, 2 - overlap_y])
    offsets = h - sub_half
    centres = np.array([[c[0] + sx * offsets[0], c[1] + sy * offsets[1]]
                        for sy in (-1, 1) for sx in (-1, 1)])
    halves = np.tile(sub_half, (4, 1))
    ptr, members = members_of(samples, centres, halves)
    keep = np.diff(ptr) > 0
    centres, halves = centres[keep], halves[keep]
    ptr, members = members_of(samples, centres, halves)
    return centres, halves, ptr, members
