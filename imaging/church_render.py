"""The demo church photographed from its analytic geometry: no point cloud involved.

The window wall (plane y = wall) is a masonry atlas; each window's outline is a mask on
the wall plane (the opening) and on the glass plane behind it; the glass carries the
scene's stained-glass texture. All three are planes, so each is warped into the photograph
by its exact plane-to-image homography (bilinear): a pixel inside an opening shows the
glass where the glass outline also covers it and the reveal where it does not; outside
every opening, the masonry. Obstacles in front (pillars, chandelier ring and rods, pews)
are ray-traced inside their projected bounding boxes and drawn where nearer. The torus of
the chandelier is drawn as 64 straight tube segments (chord error 1 mm).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from imaging.pinhole import CameraPose, Intrinsics, PlaneFrame, plane_to_image, rays
from mission.errors import InputError
from scenes.church import META_NAME, TEXTURE_NAME, Window

STONE_RGB = (178.0, 168.0, 148.0)
"""The scene's stone colour (scenes/church.py: 0.70, 0.66, 0.58)."""
REVEAL_SHADE = 0.75
MORTAR_SHADE = 0.72
COURSE_M = 0.30
"""Masonry course height and block length (the wall needs features for matching)."""
BLOCK_M = 0.60
MORTAR_M = 0.012
TORUS_SEGMENTS = 64
_STRIP_ROWS = 256
"""Rows per strip: bounds the per-pixel arrays to ~1 Mpx at a time."""


@dataclass(frozen=True, slots=True)
class Rod:
    """A solid cylinder from a to b (its caps are not drawn)."""

    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius_m: float
    rgb: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Block:
    """An axis-aligned solid box."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    rgb: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class ChurchModel:
    """What the renderer needs of a church scene (from scene.json and the texture)."""

    wall_y_m: float
    windows: tuple[Window, ...]
    texture: np.ndarray
    """(H, W, 3) uint8 RGB, mapped onto every window (scene.json's texture mapping)."""
    rods: tuple[Rod, ...]
    blocks: tuple[Block, ...]

    def glass_frame(self, window: Window) -> PlaneFrame:
        """Plane frame of a window's glass in texture pixels: (c, r) -> point (centres)."""
        h, w = self.texture.shape[:2]
        du = (window.x_max_m - window.x_min_m) / w
        dv = (window.z_max_m - window.z_min_m) / h
        origin = (window.x_min_m + 0.5 * du, window.glass_y_m, window.z_max_m - 0.5 * dv)
        return PlaneFrame(origin, (du, 0.0, 0.0), (0.0, 0.0, -dv))


def load_church(scene_dir: Path) -> ChurchModel:
    """Read scene.json and the texture written by ``scenes.church``."""
    meta_path, tex_path = Path(scene_dir) / META_NAME, Path(scene_dir) / TEXTURE_NAME
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        windows = tuple(Window(**w) for w in meta["windows"])
        obstacles = meta["obstacles"]
        wall_y = float(meta["nave"]["min_m"][1])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise InputError(f"{meta_path}: not a church scene.json: {error}") from None
    bgr = cv2.imread(str(tex_path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InputError(f"{tex_path}: missing or not an image")
    pillar, brass, wood = (158.0, 148.0, 133.0), (140.0, 115.0, 50.0), (102.0, 66.0, 36.0)
    rods = [Rod(tuple(p["start_m"]), tuple(p["end_m"]), p["radius_m"], pillar)
            for p in obstacles["pillars"]]
    rods += [Rod(tuple(r["start_m"]), tuple(r["end_m"]), r["radius_m"], brass)
             for r in obstacles["chandelier_rods"]]
    ring = obstacles["chandelier_ring"]
    cx, cy, cz = ring["center_m"]
    big = ring["major_radius_m"]
    angles = np.linspace(0.0, 2 * math.pi, TORUS_SEGMENTS + 1)
    # chord radius chosen so the segments' mid-points touch the true ring
    pts = [(cx + big * math.cos(a), cy + big * math.sin(a), cz) for a in angles]
    rods += [Rod(pts[i], pts[i + 1], ring["minor_radius_m"], brass)
             for i in range(TORUS_SEGMENTS)]
    blocks = tuple(Block(tuple(p["min_m"]), tuple(p["max_m"]), wood) for p in obstacles["pews"])
    return ChurchModel(wall_y, windows, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), tuple(rods),
                       blocks)


def _rod_hit(o: np.ndarray, d: np.ndarray, rod: Rod) -> tuple[np.ndarray, np.ndarray]:
    """Ray parameter (n,) of the first hit on the rod's mantle (inf if none), and normals."""
    a, b = np.asarray(rod.a), np.asarray(rod.b)
    ba = b - a
    oa = o - a
    baba = ba @ ba
    bard = d @ ba
    baoa = oa @ ba
    rdoa = d @ oa
    oaoa = oa @ oa
    qa = baba - bard * bard
    qb = baba * rdoa - baoa * bard
    qc = baba * oaoa - baoa * baoa - rod.radius_m**2 * baba
    h = qb * qb - qa * qc
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-qb - np.sqrt(h)) / qa
    along = baoa + t * bard
    ok = (h >= 0) & (qa > 1e-12) & (t > 0) & (along > 0) & (along < baba)
    t = np.where(ok, t, np.inf)
    p = o + np.where(ok, t, 0.0)[:, None] * d - a
    n = p - (p @ ba / baba)[:, None] * ba
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return t, n


def _block_hit(o: np.ndarray, d: np.ndarray, block: Block) -> tuple[np.ndarray, np.ndarray]:
    """Slab test: ray parameter (n,) of entry into the box (inf if missed) and normals."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (np.asarray(block.lo) - o) / d
        t2 = (np.asarray(block.hi) - o) / d
    near = np.minimum(t1, t2)
    far = np.maximum(t1, t2)
    t_in = np.nanmax(near, axis=1)
    t_out = np.nanmin(far, axis=1)
    ok = (t_in <= t_out) & (t_in > 0)
    axis = np.nanargmax(near, axis=1)
    n = np.zeros_like(d)
    n[np.arange(len(d)), axis] = 1.0
    return np.where(ok, t_in, np.inf), n


def _outside_view(corners: np.ndarray, pose: CameraPose, intr: Intrinsics) -> bool:
    """True if all corners lie outside one plane of the view frustum (cannot be seen)."""
    cam = (corners - pose.position) @ pose.rotation.T
    x, y, z = cam[:, 0], cam[:, 1], cam[:, 2]
    half_w = (intr.width_px / 2 + 1) / intr.focal_px
    half_h = (intr.height_px / 2 + 1) / intr.focal_px
    return bool(np.all(z <= 0.01) or np.all(x > half_w * z) or np.all(-x > half_w * z)
                or np.all(y > half_h * z) or np.all(-y > half_h * z))


def _bbox(corners: np.ndarray, pose: CameraPose, intr: Intrinsics) -> tuple[int, int, int, int]:
    """Pixel rectangle (c0, r0, c1, r1) that can show the solid with these corners."""
    from imaging.pinhole import project

    if _outside_view(corners, pose, intr):
        return (0, 0, 0, 0)
    pix, depth = project(corners, pose, intr)
    if np.any(depth <= 0.01):
        return (0, 0, intr.width_px, intr.height_px)
    c0, r0 = np.floor(pix.min(axis=0)).astype(int) - 1
    c1, r1 = np.ceil(pix.max(axis=0)).astype(int) + 2
    return (max(c0, 0), max(r0, 0), min(c1, intr.width_px), min(r1, intr.height_px))


def _corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                     for z in (lo[2], hi[2])])


def _masonry(xs: np.ndarray, zs: np.ndarray) -> np.ndarray:
    """Shade (len(zs), len(xs)) of coursed masonry on the grid of wall points x (w,), z (h,):
    blocks of slightly varying tone with darker mortar joints, offset every other course."""
    course = np.floor(zs / COURSE_M).astype(np.int64)
    courses = np.unique(course)
    rows = np.empty((len(courses), len(xs)), np.float32)
    for i, c in enumerate(courses):
        shifted = xs + 0.5 * BLOCK_M * (c % 2)
        block_id = c * 1000 + np.floor(shifted / BLOCK_M)
        tone = 0.92 + 0.08 * ((np.sin(block_id * 12.9898) * 43758.5453) % 1.0)
        rows[i] = np.where((shifted % BLOCK_M) < MORTAR_M, MORTAR_SHADE, tone)
    shade = rows[np.searchsorted(courses, course)]
    shade[(zs % COURSE_M) < MORTAR_M] = MORTAR_SHADE
    return shade


ATLAS_M = 0.004
"""Pixel size of the masonry atlas of the wall, m (mortar joints are 12 mm)."""
MASK_M = 0.0025
"""Pixel size of each window's outline mask, m (edges are anti-aliased by the warp)."""


@dataclass(frozen=True, slots=True)
class WallAtlas:
    """The window wall and the window outlines as images on their planes, built once per
    scene and warped into each photograph by the plane's homography."""

    masonry: np.ndarray
    """(h, w, 3) uint8 RGB of the wall plane, ``frame`` maps its pixels to the wall."""
    frame: PlaneFrame
    masks: tuple[np.ndarray, ...]
    """Per window (h, w) uint8 outline mask (255 inside), on its own grid of MASK_M."""
    mask_frames: tuple[tuple[PlaneFrame, PlaneFrame], ...]
    """Per window: the mask grid on the wall plane (the opening) and on the glass."""


def _grid_frame(x0: float, y: float, z1: float, step: float) -> PlaneFrame:
    """Pixel (c, r) centre -> (x0 + (c + 0.5) step, y, z1 - (r + 0.5) step)."""
    return PlaneFrame((x0 + 0.5 * step, y, z1 - 0.5 * step), (step, 0.0, 0.0),
                      (0.0, 0.0, -step))


def build_atlas(model: ChurchModel, x_range_m: tuple[float, float] = (0.0, 24.0),
                z_range_m: tuple[float, float] = (0.0, 14.0)) -> WallAtlas:
    """Rasterise the masonry of the wall and each window's outline."""
    (x0, x1), (z0, z1) = x_range_m, z_range_m
    w, h = int(np.ceil((x1 - x0) / ATLAS_M)), int(np.ceil((z1 - z0) / ATLAS_M))
    xs = x0 + (np.arange(w) + 0.5) * ATLAS_M
    zs = z1 - (np.arange(h) + 0.5) * ATLAS_M
    shade = _masonry(xs, zs)
    masonry = (shade[..., None] * np.asarray(STONE_RGB, np.float32) + 0.5).astype(np.uint8)
    masks, frames = [], []
    for win in model.windows:
        mw = int(np.ceil((win.x_max_m - win.x_min_m) / MASK_M))
        mh = int(np.ceil((win.z_max_m - win.z_min_m) / MASK_M))
        mx = win.x_min_m + (np.arange(mw) + 0.5) * MASK_M
        mz = win.z_max_m - (np.arange(mh) + 0.5) * MASK_M
        inside = win.contains(np.broadcast_to(mx[None, :], (mh, mw)).ravel(),
                              np.broadcast_to(mz[:, None], (mh, mw)).ravel())
        masks.append(np.where(inside.reshape(mh, mw), 255, 0).astype(np.uint8))
        frames.append((_grid_frame(win.x_min_m, model.wall_y_m, win.z_max_m, MASK_M),
                       _grid_frame(win.x_min_m, win.glass_y_m, win.z_max_m, MASK_M)))
    return WallAtlas(masonry, _grid_frame(x0, model.wall_y_m, z1, ATLAS_M), tuple(masks),
                     tuple(frames))


def _warp(src: np.ndarray, frame: PlaneFrame, pose: CameraPose, intr: Intrinsics,
          border: int = cv2.BORDER_CONSTANT) -> np.ndarray:
    hom = plane_to_image(frame, pose, intr)
    return cv2.warpPerspective(src, hom, (intr.width_px, intr.height_px),
                               flags=cv2.INTER_LINEAR, borderMode=border)


def _wall_depth(model: ChurchModel, pose: CameraPose, intr: Intrinsics) -> np.ndarray:
    """Depth along the view (H, W) of the wall plane; inf where a ray never meets it.

    For a plane the inverse depth is affine in the pixel coordinates."""
    r = pose.rotation
    n_cam = r @ np.array([0.0, 1.0, 0.0])
    dist = model.wall_y_m - pose.y_m  # signed distance of the plane along +y
    k = intr.focal_px
    cx, cy = (intr.width_px - 1) / 2, (intr.height_px - 1) / 2
    u = ((np.arange(intr.width_px) - cx) / k * n_cam[0]).astype(np.float32)
    v = ((np.arange(intr.height_px) - cy) / k * n_cam[1]).astype(np.float32)
    inv = (u[None, :] + v[:, None] + np.float32(n_cam[2])) / np.float32(dist)
    depth = np.full(inv.shape, np.inf, np.float32)
    np.divide(np.float32(1.0), inv, out=depth, where=inv > 0)
    return depth


def render_church(model: ChurchModel, atlas: WallAtlas, pose: CameraPose, intr: Intrinsics
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The photograph (H, W, 3) uint8 RGB before lens blur, and depth along the view (H, W) m."""
    image = _warp(atlas.masonry, atlas.frame, pose, intr)
    reveal = np.empty_like(image)
    reveal[:] = np.round(np.asarray(STONE_RGB) * REVEAL_SHADE).astype(np.uint8)
    for win, mask, (open_frame, glass_frame) in zip(model.windows, atlas.masks,
                                                    atlas.mask_frames, strict=True):
        opening = _warp(mask, open_frame, pose, intr)
        c, r, w, h = cv2.boundingRect(opening)
        if w == 0 or h == 0:
            continue
        roi = (slice(r, r + h), slice(c, c + w))
        a_open = opening[roi].astype(np.float32) / 255.0
        a_glass = _warp(mask, glass_frame, pose, intr)[roi].astype(np.float32) / 255.0
        tex = _warp(model.texture, model.glass_frame(win), pose, intr, cv2.BORDER_REPLICATE)
        inner = cv2.blendLinear(tex[roi], reveal[roi], a_glass, 1.0 - a_glass)
        image[roi] = cv2.blendLinear(inner, image[roi], a_open, 1.0 - a_open)
    depth = _wall_depth(model, pose, intr)
    image[~np.isfinite(depth)] = 0
    _draw_obstacles(model, pose, intr, image, depth)
    return image, depth


def _draw_obstacles(model: ChurchModel, pose: CameraPose, intr: Intrinsics,
                    image: np.ndarray, depth: np.ndarray) -> None:
    """Overwrite, in place, the pixels where an obstacle is nearer than what is behind."""
    forward = pose.rotation[2]
    solids = [(s, _rod_hit, _corners(np.minimum(s.a, s.b) - s.radius_m,
                                     np.maximum(s.a, s.b) + s.radius_m)) for s in model.rods]
    solids += [(s, _block_hit, _corners(np.asarray(s.lo), np.asarray(s.hi)))
               for s in model.blocks]
    for solid, hit, corners in solids:
        c0, r0, c1, r1 = _bbox(corners, pose, intr)
        if c1 <= c0 or r1 <= r0:
            continue
        for s0 in range(r0, r1, _STRIP_ROWS):
            s1 = min(s0 + _STRIP_ROWS, r1)
            cols, rows = np.meshgrid(np.arange(c0, c1, dtype=float),
                                     np.arange(s0, s1, dtype=float))
            d = rays(np.stack((cols, rows), axis=-1), pose, intr).reshape(-1, 3)
            t, n = hit(pose.position, d, solid)
            z = (t * (d @ forward)).reshape(s1 - s0, c1 - c0)
            nearer = z < depth[s0:s1, c0:c1]
            if not nearer.any():
                continue
            shade = (0.45 + 0.55 * np.abs(np.sum(n * d, axis=1))).reshape(s1 - s0, c1 - c0)
            rgb = shade[..., None] * np.asarray(solid.rgb, np.float32) + 0.5
            image[s0:s1, c0:c1][nearer] = rgb[nearer].astype(np.uint8)
            depth[s0:s1, c0:c1][nearer] = z[nearer]
