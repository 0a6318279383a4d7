"""The mosaic against the demo scene's ground truth: the stained-glass texture on its glass.

For a mosaic with a plane frame (mosaic.json), the true appearance of each window is the
scene's texture carried to mosaic pixels by the exact chain texture px -> glass -> plane ->
mosaic px (an affine map; bilinear, as the renderer samples it). Measured over the glass
(the object), on each window's own rectangle of the mosaic:

- coverage: share of the glass area with mosaic data;
- geometric error: the shift, by phase correlation, between mosaic and truth in tiles of
  TILE_PX (tiles with texture only), in mosaic pixels: median, 95th percentile, max;
- SSIM of the grey levels over the glass.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from imaging.church_render import ChurchModel, build_atlas
from imaging.mosaic_file import read_mosaic
from imaging.pinhole import PlaneFrame

TILE_PX = 256
MIN_TILE_STD = 12.0
"""Grey-level spread a truth tile needs to measure a shift (lead lines in view)."""
MIN_CORNERNESS = 0.25
"""Smaller/larger eigenvalue of a truth tile's structure tensor: below it the tile's edges
run one way only and its shift along them is not measurable (the aperture problem)."""
MIN_RESPONSE = 0.05
EDGE_ERODE_PX = 6
"""The glass mask is eroded by this much so the reveal's edge does not count as glass."""


@dataclass(frozen=True, slots=True)
class WindowTruth:
    """One window's truth on the mosaic grid, on its bounding rectangle (x0, y0, w, h)."""

    rect: tuple[int, int, int, int]
    image: np.ndarray
    """(h, w, 3) uint8 RGB."""
    glass: np.ndarray
    """(h, w) bool: the glass (eroded)."""


def _texture_to_mosaic(plane: PlaneFrame, plane_to_pixel: np.ndarray, frame: PlaneFrame
                       ) -> np.ndarray:
    """Affine (3, 3): grid pixel of ``frame`` (on the glass) -> mosaic pixel."""
    o = np.asarray(frame.origin)
    cols = np.column_stack((plane.to_plane(np.array([o + frame.u]))[0]
                            - plane.to_plane(np.array([o]))[0],
                            plane.to_plane(np.array([o + frame.v]))[0]
                            - plane.to_plane(np.array([o]))[0],
                            plane.to_plane(np.array([o]))[0]))
    return plane_to_pixel @ np.vstack((cols, [0.0, 0.0, 1.0]))


def window_truths(model: ChurchModel, plane: PlaneFrame, plane_to_pixel: np.ndarray,
                  size_px: tuple[int, int]) -> list[WindowTruth]:
    """The true appearance and glass mask of every window on the mosaic grid."""
    atlas = build_atlas(model, x_range_m=(0.0, 0.01), z_range_m=(0.0, 0.01))
    out = []
    for k, win in enumerate(model.windows):
        tex_map = _texture_to_mosaic(plane, plane_to_pixel, model.glass_frame(win))
        mask_map = _texture_to_mosaic(plane, plane_to_pixel, atlas.mask_frames[k][1])
        h_t, w_t = model.texture.shape[:2]
        corners = np.array([[-0.5, -0.5, 1], [w_t - 0.5, -0.5, 1], [w_t - 0.5, h_t - 0.5, 1],
                            [-0.5, h_t - 0.5, 1]]) @ tex_map.T
        x0, y0 = np.maximum(np.floor(corners[:, :2].min(axis=0)).astype(int), 0)
        x1 = min(int(np.ceil(corners[:, 0].max())), size_px[0])
        y1 = min(int(np.ceil(corners[:, 1].max())), size_px[1])
        if x1 <= x0 or y1 <= y0:
            continue
        shift = np.array([[1, 0, -x0], [0, 1, -y0], [0, 0, 1.0]])
        size = (x1 - x0, y1 - y0)
        image = cv2.warpAffine(model.texture, (shift @ tex_map)[:2], size,
                               flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        glass = cv2.warpAffine(atlas.masks[k], (shift @ mask_map)[:2], size,
                               flags=cv2.INTER_NEAREST) > 127
        kernel = np.ones((2 * EDGE_ERODE_PX + 1,) * 2, np.uint8)
        glass = cv2.erode(glass.astype(np.uint8), kernel).astype(bool)
        out.append(WindowTruth((int(x0), int(y0), size[0], size[1]), image, glass))
    return out


def ssim_map(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """SSIM (Wang et al. 2004, Gaussian sigma 1.5) of two grey images, per pixel."""
    a, b = a.astype(np.float32), b.astype(np.float32)
    c1, c2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2

    def blur(x: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(x, (11, 11), 1.5)

    mu_a, mu_b = blur(a), blur(b)
    var_a = blur(a * a) - mu_a**2
    var_b = blur(b * b) - mu_b**2
    cov = blur(a * b) - mu_a * mu_b
    return ((2 * mu_a * mu_b + c1) * (2 * cov + c2)) / ((mu_a**2 + mu_b**2 + c1)
                                                        * (var_a + var_b + c2))


def _cornerness(tile: np.ndarray) -> float:
    gx = cv2.Sobel(tile, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(tile, cv2.CV_32F, 0, 1)
    a, b, c = float((gx * gx).sum()), float((gx * gy).sum()), float((gy * gy).sum())
    root = np.sqrt(((a - c) / 2) ** 2 + b * b)
    big, small = (a + c) / 2 + root, (a + c) / 2 - root
    return small / big if big > 0 else 0.0


def tile_shifts(truth_gray: np.ndarray, mosaic_gray: np.ndarray, usable: np.ndarray,
                tile_px: int = TILE_PX) -> np.ndarray:
    """(n, 2) shift (dx, dy) of mosaic against truth, px, for every textured usable tile."""
    h, w = truth_gray.shape
    window = cv2.createHanningWindow((tile_px, tile_px), cv2.CV_32F)
    shifts = []
    for y in range(0, h - tile_px + 1, tile_px):
        for x in range(0, w - tile_px + 1, tile_px):
            if not usable[y:y + tile_px, x:x + tile_px].all():
                continue
            t = truth_gray[y:y + tile_px, x:x + tile_px].astype(np.float32)
            m = mosaic_gray[y:y + tile_px, x:x + tile_px].astype(np.float32)
            if t.std() < MIN_TILE_STD or _cornerness(t) < MIN_CORNERNESS:
                continue
            (dx, dy), response = cv2.phaseCorrelate(t, m, window)
            if response >= MIN_RESPONSE:
                shifts.append((dx, dy))
    return np.array(shifts, float).reshape(-1, 2)


def evaluate(mosaic_rgb: np.ndarray, model: ChurchModel, plane: PlaneFrame,
             plane_to_pixel: np.ndarray, tile_px: int = TILE_PX) -> dict:
    """Coverage, geometric error and SSIM of a mosaic over the scene's glass."""
    size = (mosaic_rgb.shape[1], mosaic_rgb.shape[0])
    glass_px = covered_px = 0
    shifts, ssims = [], []
    for wt in window_truths(model, plane, plane_to_pixel, size):
        x0, y0, w, h = wt.rect
        mosaic = mosaic_rgb[y0:y0 + h, x0:x0 + w]
        valid = np.any(mosaic > 0, axis=2)
        glass_px += int(wt.glass.sum())
        covered_px += int((wt.glass & valid).sum())
        tg = cv2.cvtColor(wt.image, cv2.COLOR_RGB2GRAY)
        mg = cv2.cvtColor(mosaic, cv2.COLOR_RGB2GRAY)
        usable = wt.glass & valid
        shifts.append(tile_shifts(tg, mg, usable, tile_px))
        ssims.append(ssim_map(tg, mg)[usable])
    all_shifts = np.vstack(shifts) if shifts else np.zeros((0, 2))
    err = np.hypot(all_shifts[:, 0], all_shifts[:, 1])
    values = np.concatenate(ssims) if ssims else np.zeros(0)
    return {
        "glass_coverage": covered_px / glass_px if glass_px else 0.0,
        "tiles": int(len(err)),
        "error_px": {"median": float(np.median(err)) if len(err) else None,
                     "p95": float(np.percentile(err, 95)) if len(err) else None,
                     "max": float(err.max()) if len(err) else None,
                     "mean_shift": all_shifts.mean(axis=0).round(3).tolist() if len(err)
                     else None},
        "ssim": float(values.mean()) if len(values) else None,
    }


def evaluate_dir(mosaic_dir: Path, scene_dir: Path, tile_px: int = TILE_PX) -> dict:
    """evaluate() on a stitch-mosaic output directory (mosaic.json and its image file)."""
    from imaging.church_render import load_church

    report = json.loads((Path(mosaic_dir) / "mosaic.json").read_text(encoding="utf-8"))
    bgr = read_mosaic(Path(mosaic_dir) / report.get("image_file", "mosaic.png"))
    p = report["plane"]
    plane = PlaneFrame(tuple(p["origin_m"]), tuple(p["u"]), tuple(p["v"]))
    return evaluate(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), load_church(scene_dir), plane,
                    np.array(report["plane_to_pixel"]), tile_px)
