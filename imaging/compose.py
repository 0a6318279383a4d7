"""The mosaic raster: grid on the plane, seams, warping and multi-band blending.

Mosaic pixel (col, row) has its centre at plane point a = a_min + (col + 0.5) g,
b = b_max - (row + 0.5) g (row 0 at the top, the plane's v axis up). Each plane point is
taken from the photograph whose footprint centre is nearest (seams on a 1/SEAM_REDUCTION
grid), and OpenCV's multi-band blender hides the seams.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from imaging.adjust import apply_h
from imaging.features import WORKERS
from imaging.image_set import Photo
from imaging.register import Registration, footprint

SEAM_REDUCTION = 4
BANDS = 4
EDGE_PX = 3
"""Pixels dropped at each photo's border (resampling and blur at the edge)."""
BLEND_MARGIN_PX = 3 * (1 << BANDS)
"""Real pixels warped beyond a photo's seam cell: the reach of the blender's coarsest band
(OpenCV pads each fed image by this much). Warping and feeding only the seam cell and this
margin, not the photo's whole footprint, halves compositing at the same result."""
STRIPS = WORKERS
"""The mosaic is blended in this many strips of rows at once."""
STRIP_MARGIN_PX = 2 * BLEND_MARGIN_PX
"""Rows each strip's blender sees beyond its own, so the strips agree where they meet."""


@dataclass(frozen=True, slots=True)
class Grid:
    """The mosaic's pixel grid: plane -> pixel affine (3, 3) and size."""

    to_pixel: np.ndarray
    width_px: int
    height_px: int
    resolution: float
    """Plane units per mosaic pixel."""


def make_grid(extent: tuple[float, float, float, float], resolution: float,
              flip_v: bool) -> Grid:
    """The grid over extent (a0, b0, a1, b1) at ``resolution`` plane units per pixel."""
    a0, b0, a1, b1 = extent
    w = int(np.ceil((a1 - a0) / resolution))
    h = int(np.ceil((b1 - b0) / resolution))
    if flip_v:
        m = np.array([[1 / resolution, 0, -a0 / resolution - 0.5],
                      [0, -1 / resolution, b1 / resolution - 0.5], [0, 0, 1]])
    else:
        m = np.array([[1 / resolution, 0, -a0 / resolution - 0.5],
                      [0, 1 / resolution, -b0 / resolution - 0.5], [0, 0, 1]])
    return Grid(m, w, h, resolution)


@dataclass(frozen=True, slots=True)
class Composite:
    """The blended mosaic and what covers it."""

    image: np.ndarray
    """(H, W, 3) uint8 BGR (OpenCV's order, as written); black where nothing was seen."""
    valid: np.ndarray
    """(H, W) bool."""
    count: np.ndarray
    """(H / SEAM_REDUCTION, W / SEAM_REDUCTION) uint8: photos covering each seam cell."""


def _shrink(poly: np.ndarray, px: float) -> np.ndarray:
    centre = poly.mean(axis=0)
    d = poly - centre
    return centre + d * np.maximum(1 - px / np.maximum(np.linalg.norm(d, axis=1,
                                                                       keepdims=True), 1), 0)


def compose(photos: list[Photo], reg: Registration, grid: Grid) -> Composite:
    """Warp and blend every used photo into the grid."""
    r = SEAM_REDUCTION
    lw, lh = -(-grid.width_px // r), -(-grid.height_px // r)
    best = np.full((lh, lw), np.inf, np.float32)
    label = np.full((lh, lw), -1, np.int16)
    count = np.zeros((lh, lw), np.uint8)
    low = np.diag([1 / r, 1 / r, 1.0]) @ np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1]])
    low = np.array([[1, 0, -0.5], [0, 1, -0.5], [0, 0, 1]]) @ low
    to_mosaic = {k: grid.to_pixel @ reg.maps[k] for k in reg.used}
    cols, rows = np.meshgrid(np.arange(lw, dtype=np.float32), np.arange(lh, dtype=np.float32))
    for k in reg.used:
        poly = apply_h(low, _shrink(apply_h(grid.to_pixel, footprint(reg.maps[k], photos[k])),
                                    EDGE_PX))
        mask = np.zeros((lh, lw), np.uint8)
        cv2.fillConvexPoly(mask, np.round(poly * 16).astype(np.int32), 1, cv2.LINE_8, 4)
        c0, r0, w, h = cv2.boundingRect(mask)
        if w == 0 or h == 0:
            continue
        roi = (slice(r0, r0 + h), slice(c0, c0 + w))
        centre = poly.mean(axis=0)
        dist = (cols[roi] - centre[0]) ** 2 + (rows[roi] - centre[1]) ** 2
        take = mask[roi].astype(bool) & (dist < best[roi])
        best[roi][take] = dist[take]
        label[roi][take] = k
        count[roi] += mask[roi]
    def prepared(k: int, rows: tuple[int, int]
                 ) -> tuple[np.ndarray, np.ndarray, tuple[int, int]] | None:
        """Photo k decoded, warped into its rectangle of the mosaic's ``rows`` (start, end),
        with its seam mask."""
        corners = apply_h(to_mosaic[k], footprint(np.eye(3), photos[k]))
        x0, y0 = np.maximum(np.floor(corners.min(axis=0)).astype(int), 0)
        x1 = min(int(np.ceil(corners[:, 0].max())) + 1, grid.width_px)
        y1 = min(int(np.ceil(corners[:, 1].max())) + 1, grid.height_px)
        if x1 <= x0 or y1 <= y0:
            return None
        ly0, lx0 = y0 // r, x0 // r
        cell = (label[ly0:-(-y1 // r), lx0:-(-x1 // r)] == k).astype(np.uint8)
        c, rr, cw, ch = cv2.boundingRect(cell)
        if cw == 0 or ch == 0:
            return None
        # only the photo's own seam cell and the blender's reach around it are warped
        m = BLEND_MARGIN_PX
        x0, x1 = max(x0, (lx0 + c) * r - m), min(x1, (lx0 + c + cw) * r + m)
        y0, y1 = max(y0, (ly0 + rr) * r - m, rows[0]), min(y1, (ly0 + rr + ch) * r + m, rows[1])
        if y1 <= y0:
            return None
        seam = np.repeat(np.repeat(cell, r, axis=0), r, axis=1)
        seam = seam[y0 - ly0 * r:y1 - ly0 * r, x0 - lx0 * r:x1 - lx0 * r]
        shift = np.array([[1, 0, -x0], [0, 1, -y0], [0, 0, 1.0]])
        poly = _shrink(corners, EDGE_PX) - (x0, y0)
        edge = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(edge, np.round(poly * 16).astype(np.int32), 1, cv2.LINE_8, 4)
        bgr = cv2.imdecode(np.fromfile(photos[k].path, np.uint8), cv2.IMREAD_COLOR)
        warped = cv2.warpPerspective(bgr, shift @ to_mosaic[k], (x1 - x0, y1 - y0),
                                     flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        # fed as 8 bit: the blender's pyramid is int16 either way (the same result)
        return warped, (seam & edge) * 255, (int(x0), int(y0))

    image = np.empty((grid.height_px, grid.width_px, 3), np.uint8)
    valid = np.empty((grid.height_px, grid.width_px), bool)

    def strip(rows: tuple[int, int]) -> None:
        """Blend the mosaic's rows (start, end) with their own blender, into image and valid
        (converted to 8 bit here, on the strip's own worker)."""
        lo = max(rows[0] - STRIP_MARGIN_PX, 0)
        hi = min(rows[1] + STRIP_MARGIN_PX, grid.height_px)
        out, seen = image[rows[0]:rows[1]], valid[rows[0]:rows[1]]
        blender = cv2.detail_MultiBandBlender(0, BANDS)
        blender.prepare((0, lo, grid.width_px, hi - lo))
        fed = 0
        for k in reg.used:
            item = prepared(k, (lo, hi))
            if item is not None:
                blender.feed(*item)
                fed += 1
        if fed == 0:
            out[:] = 0
            seen[:] = False
            return
        result, mask = blender.blend(None, None)
        own = slice(rows[0] - lo, rows[1] - lo)
        np.copyto(out, np.clip(result[own], 0, 255, out=result[own]), casting="unsafe")
        np.greater(mask[own], 0, out=seen)
        out[~seen] = 0

    # one strip of rows per worker, each with its own blender (OpenCV releases the GIL);
    # strips start on the coarsest band's grid and overlap by its reach, so they join
    # without a seam of their own
    step = 1 << BANDS
    cuts = [min(-(-grid.height_px * n // STRIPS // step) * step, grid.height_px)
            for n in range(STRIPS + 1)]
    with ThreadPoolExecutor(STRIPS) as pool:
        list(pool.map(strip, [(a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True)
                              if b > a]))
    return Composite(image, valid, count)
