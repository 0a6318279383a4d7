"""Any coloured point cloud photographed by z-buffered splatting, so real scans work too.

Points are projected with the pinhole model; each pixel keeps its nearest point. A scan is
much sparser than a 12 Mpx photograph, so the z-buffer is drawn on a coarser grid on which
neighbouring points touch (about ``SPLAT_PX`` grid pixels apart at the median depth),
small holes are closed from the nearest neighbour (depth-aware, so a gap in a near surface
is not filled from behind it), and the result is scaled up to the camera's size.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial import cKDTree

from imaging.pinhole import CameraPose, Intrinsics, project

SPLAT_PX = 1.2
"""Spacing of neighbouring points on the z-buffer grid, pixels."""
FILL_PASSES = 2
_SPACING_SAMPLE = 2000


def point_spacing_m(points: np.ndarray, rng: np.random.Generator) -> float:
    """Median nearest-neighbour distance of a sample of points (n, 3), m."""
    sample = points[rng.choice(len(points), min(len(points), _SPACING_SAMPLE), replace=False)]
    dist, _ = cKDTree(points).query(sample, k=2)
    return float(np.median(dist[:, 1]))


def _zbuffer(pix: np.ndarray, depth: np.ndarray, colors: np.ndarray, w: int, h: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point per pixel: image (h, w, 3) float32, depth (h, w) (inf where empty)."""
    col = np.floor(pix[:, 0] + 0.5).astype(np.int64)
    row = np.floor(pix[:, 1] + 0.5).astype(np.int64)
    ok = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    key = row[ok] * w + col[ok]
    z = depth[ok]
    order = np.lexsort((z, key))
    key, z = key[order], z[order]
    first = np.ones(len(key), bool)
    first[1:] = key[1:] != key[:-1]
    image = np.zeros((h * w, 3), np.float32)
    zbuf = np.full(h * w, np.inf, np.float32)
    image[key[first]] = colors[ok][order][first]
    zbuf[key[first]] = z[first]
    return image.reshape(h, w, 3), zbuf.reshape(h, w)


def _fill(image: np.ndarray, zbuf: np.ndarray) -> None:
    """Close one-pixel holes in place from the nearest neighbour in a 3 x 3 window."""
    kernel = np.ones((3, 3), np.uint8)
    for _ in range(FILL_PASSES):
        finite = np.where(np.isfinite(zbuf), zbuf, 1e9).astype(np.float32)
        nearest = cv2.erode(finite, kernel)
        # a hole, or a pixel seen through a gap of a surface clearly nearer
        hole = (~np.isfinite(zbuf) & (nearest < 1e9)) | (nearest < 0.9 * finite)
        if not hole.any():
            return
        # colour of the neighbour that gave the minimum: pick by matching depth
        best = np.zeros_like(image)
        found = np.zeros(zbuf.shape, bool)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                zs = np.roll(np.roll(finite, dr, 0), dc, 1)
                cs = np.roll(np.roll(image, dr, 0), dc, 1)
                take = hole & ~found & (zs == nearest)
                best[take] = cs[take]
                found |= take
        image[found] = best[found]
        zbuf[found] = nearest[found]


def render_cloud(points: np.ndarray, colors: np.ndarray, pose: CameraPose, intr: Intrinsics,
                 spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The photograph (H, W, 3) uint8 RGB of points (n, 3) m with colors (n, 3) in [0, 1],
    and depth along the view (H, W) m (inf where nothing was seen)."""
    pix, depth = project(points, pose, intr)
    front = depth > 0.05
    pix, depth, colors = pix[front], depth[front], np.asarray(colors, np.float32)[front]
    if len(depth) == 0:
        return (np.zeros((intr.height_px, intr.width_px, 3), np.uint8),
                np.full((intr.height_px, intr.width_px), np.inf, np.float32))
    footprint_px = spacing_m * intr.focal_px / float(np.median(depth))
    scale = min(1.0, SPLAT_PX / max(footprint_px, 1e-9))
    grid = intr.scaled(scale)
    gpix = (pix - (intr.width_px - 1) / 2) * scale + (grid.width_px - 1) / 2
    gpix[:, 1] = (pix[:, 1] - (intr.height_px - 1) / 2) * scale + (grid.height_px - 1) / 2
    image, zbuf = _zbuffer(gpix, depth, colors * 255.0, grid.width_px, grid.height_px)
    _fill(image, zbuf)
    size = (intr.width_px, intr.height_px)
    image = cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)
    zbuf = cv2.resize(np.where(np.isfinite(zbuf), zbuf, 0).astype(np.float32), size,
                      interpolation=cv2.INTER_NEAREST)
    return np.clip(image + 0.5, 0, 255).astype(np.uint8), np.where(zbuf > 0, zbuf, np.inf)
