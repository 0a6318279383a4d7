"""Seeded demo scene: a church nave with two stained-glass windows, as a LiDAR-like cloud.

The scene gives the planner a known answer to plan against (where the glass is, what
blocks the view) without shipping a real scan. Cloud frame: meters, x and y horizontal,
z up. The nave is the box 0..24 x 0..12 x 0..14; the window wall is y = 0 with its free
side towards +y, and the glass sits 0.30 m behind it in the plane y = -0.30.

Run ``python -m scenes.church --out DIR`` (or ``make-scene``) to write the files.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from enum import IntEnum
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial import cKDTree

Vec3 = tuple[float, float, float]

CLOUD_NAME = "church.ply"
LABELS_NAME = "labels.npy"
TEXTURE_NAME = "window_texture.png"
META_NAME = "scene.json"


class Label(IntEnum):
    """Class of each point, so tests can check what is where."""

    WALL = 0
    FLOOR = 1
    CEILING = 2
    GLASS = 3
    REVEAL = 4
    PILLAR = 5
    CHANDELIER = 6
    PEW = 7


class SceneSpecError(ValueError):
    """A SceneSpec field is out of range; ``str()`` is the whole one-line message."""


@dataclass(frozen=True, slots=True)
class SceneSpec:
    """Every number of the demo scene; the defaults are shared with configs/demo.yaml.

    Densities are ``1 / spacing**2`` points per m^2 (0.05 m -> 400 /m^2). The window
    box's 0.15 m margins keep the glass in and the wall face y = 0 out as long as
    ``noise_m`` stays well below 0.03 m (5 sigma).
    """

    seed: int = 0
    spacing_m: float = 0.05
    """Mean point spacing on walls, floor, ceiling, pillars, pews, chandelier."""
    glass_spacing_m: float = 0.02
    """Mean point spacing on the glass (denser: the glass is what gets photographed)."""
    noise_m: float = 0.015
    """Gaussian range noise, sigma along each surface's normal."""
    nave_min_m: Vec3 = (0.0, 0.0, 0.0)
    nave_max_m: Vec3 = (24.0, 12.0, 14.0)
    glass_y_m: float = -0.30
    """Plane of the glass, recessed behind the window wall y = nave_min_m[1]."""
    windows_x_m: tuple[tuple[float, float], ...] = ((8.0, 11.0), (13.0, 16.0))
    window_z_m: tuple[float, float] = (2.5, 11.5)
    pointed_arch: bool = True
    """Equilateral pointed-arch top inside the rectangle (keeps ~92 % of its area)."""
    window_box_min_m: Vec3 = (7.8, -0.45, 2.3)
    window_box_max_m: Vec3 = (16.2, -0.15, 11.7)
    window_box_yaw_rad: float = 0.0
    pillar_x_m: tuple[float, ...] = (6.0, 12.0, 18.0)
    pillar_y_m: float = 3.0
    pillar_radius_m: float = 0.40
    chandelier_center_m: Vec3 = (14.5, 5.5, 7.5)
    chandelier_radius_m: float = 0.80
    """Major radius of the horizontal ring."""
    chandelier_tube_radius_m: float = 0.04
    chain_radius_m: float = 0.01
    """The chain (and the ring's four spokes) are rods ~2 cm thick."""
    pew_blocks_x_m: tuple[tuple[float, float], ...] = ((3.0, 11.0), (13.0, 21.0))
    pew_y_range_m: tuple[float, float] = (6.0, 11.0)
    pew_rows: int = 6
    """Rows evenly spread over pew_y_range_m: 6 rows of 0.5 m depth -> pitch 0.9 m."""
    pew_height_m: float = 0.9
    pew_depth_m: float = 0.5
    start_m: Vec3 = (12.0, 9.5, 1.5)
    """Start/home hover point in the central aisle."""
    texture_shape_px: tuple[int, int] = (900, 300)
    """(height, width) of the window texture: 1 cm per pixel on a 3 m x 9 m window."""
    texture_cell_m: float = 0.25
    """Mean size of a glass pane (Voronoi cell)."""
    lead_width_px: int = 3

    def __post_init__(self) -> None:
        checks = (
            (
                math.isfinite(self.spacing_m) and 0.01 <= self.spacing_m <= 1.0,
                f"spacing {self.spacing_m} m: must be between 0.01 and 1.0",
            ),
            (
                math.isfinite(self.glass_spacing_m) and 0.005 <= self.glass_spacing_m <= 1.0,
                f"glass spacing {self.glass_spacing_m} m: must be between 0.005 and 1.0",
            ),
            (
                math.isfinite(self.noise_m) and 0.0 <= self.noise_m <= 0.1,
                f"noise {self.noise_m} m: must be between 0 and 0.1",
            ),
            (self.pew_rows >= 1, f"pew rows {self.pew_rows}: must be at least 1"),
            (
                self.chandelier_tube_radius_m < self.chandelier_radius_m,
                "chandelier tube radius must be smaller than its ring radius",
            ),
        )
        for ok, message in checks:
            if not ok:
                raise SceneSpecError(message)


@dataclass(frozen=True, slots=True)
class OrientedBox:
    """Area of interest: axis-aligned box [min_m, max_m] turned by yaw_rad about the
    vertical axis through its centre."""

    min_m: Vec3
    max_m: Vec3
    yaw_rad: float

    def contains(self, points: np.ndarray) -> np.ndarray:
        """points (n, 3) float -> (n,) bool, True inside or on the box."""
        lo, hi = np.asarray(self.min_m), np.asarray(self.max_m)
        centre = (lo + hi) / 2.0
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        d = np.asarray(points, dtype=float) - centre
        local = np.column_stack((c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]))
        return np.all((local >= lo - centre) & (local <= hi - centre), axis=1)


@dataclass(frozen=True, slots=True)
class Window:
    """One window's glass: x in [x_min_m, x_max_m], z in [z_min_m, z_max_m], plane
    y = glass_y_m; above spring_z_m the outline is an equilateral pointed arch."""

    x_min_m: float
    x_max_m: float
    z_min_m: float
    z_max_m: float
    glass_y_m: float
    spring_z_m: float

    def contains(self, x_m: np.ndarray, z_m: np.ndarray) -> np.ndarray:
        """x_m, z_m (n,) float -> (n,) bool, True inside the outline (y ignored)."""
        w = self.x_max_m - self.x_min_m
        rect = (x_m >= self.x_min_m) & (x_m <= self.x_max_m)
        rect &= (z_m >= self.z_min_m) & (z_m <= self.z_max_m)
        dz = np.maximum(z_m - self.spring_z_m, 0.0)
        arch = ((x_m - self.x_min_m) ** 2 + dz**2 <= w**2) & (
            (x_m - self.x_max_m) ** 2 + dz**2 <= w**2
        )
        return rect & arch


@dataclass(frozen=True, slots=True)
class Cylinder:
    """Vertical cylinder, or a rod between two points when used for the chain/spokes."""

    start_m: Vec3
    end_m: Vec3
    radius_m: float


@dataclass(frozen=True, slots=True)
class AxisBox:
    """An axis-aligned solid (a pew), by its lower and upper corners."""

    min_m: Vec3
    max_m: Vec3


@dataclass(frozen=True, slots=True)
class Torus:
    """Horizontal ring: centre, major (ring) radius and minor (tube) radius."""

    center_m: Vec3
    major_radius_m: float
    minor_radius_m: float


@dataclass(frozen=True, slots=True)
class Obstacles:
    """Exact geometry of everything inside the nave besides walls, floor and ceiling."""

    pillars: tuple[Cylinder, ...]
    pews: tuple[AxisBox, ...]
    chandelier_ring: Torus
    chandelier_rods: tuple[Cylinder, ...]
    """The chain to the ceiling first, then the ring's spokes."""


@dataclass(frozen=True, slots=True)
class Scene:
    """A generated scene. The arrays are read-only.

    points (n, 3) float64 m; colors (n, 3) float64 in [0, 1]; labels (n,) int8 (Label);
    texture (H, W, 3) uint8 RGB. Texture pixel (row r, col c) is mapped onto every
    window at x = x_min + (c + 0.5) / W * width, z = z_max - (r + 0.5) / H * height
    (u along +x, v up +z, row 0 at the top); glass points take the nearest pixel.
    """

    spec: SceneSpec
    points: np.ndarray
    colors: np.ndarray
    labels: np.ndarray
    texture: np.ndarray
    window_box: OrientedBox
    windows: tuple[Window, ...]
    obstacles: Obstacles
    start_m: Vec3


@dataclass(frozen=True, slots=True)
class SceneFiles:
    """Paths of a written scene."""

    cloud_ply: Path
    labels_npy: Path
    texture_png: Path
    scene_json: Path

    @classmethod
    def in_dir(cls, out_dir: Path) -> SceneFiles:
        """The four file names a scene has in ``out_dir``."""
        out_dir = Path(out_dir)
        return cls(
            out_dir / CLOUD_NAME, out_dir / LABELS_NAME, out_dir / TEXTURE_NAME, out_dir / META_NAME
        )


# --- geometry --------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Patch:
    """Sampled surface before noise: points (n, 3), unit normals (n, 3), one label."""

    points: np.ndarray
    normals: np.ndarray
    label: Label
    uv: np.ndarray | None = field(default=None)
    """(n, 2) texture coordinates in [0, 1] for glass points."""


def _count(area_m2: float, spacing_m: float) -> int:
    return int(round(area_m2 / spacing_m**2))


def _rect(
    rng: np.random.Generator,
    origin: Sequence[float],
    u: Sequence[float],
    v: Sequence[float],
    spacing_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Uniform points on the parallelogram origin + a*u + b*v, a, b in [0, 1]."""
    u_, v_ = np.asarray(u, float), np.asarray(v, float)
    normal = np.cross(u_, v_)
    area = float(np.linalg.norm(normal))
    ab = rng.random((_count(area, spacing_m), 2))
    pts = np.asarray(origin, float) + ab[:, :1] * u_ + ab[:, 1:] * v_
    return pts, np.broadcast_to(normal / area, pts.shape)


def _rod(
    rng: np.random.Generator,
    a: Sequence[float],
    b: Sequence[float],
    radius_m: float,
    spacing_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Points on a cylinder mantle from a to b; at least 2 per spacing along the axis so a
    thin rod still shows up as an obstacle."""
    a_, b_ = np.asarray(a, float), np.asarray(b, float)
    axis = b_ - a_
    length = float(np.linalg.norm(axis))
    n = max(_count(2 * math.pi * radius_m * length, spacing_m), int(2 * length / spacing_m))
    e3 = axis / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(e3[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(e3, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(e3, e1)
    t = rng.random(n)[:, None]
    phi = rng.uniform(0.0, 2 * math.pi, n)[:, None]
    normals = np.cos(phi) * e1 + np.sin(phi) * e2
    return a_ + t * axis + radius_m * normals, normals


def _torus(
    rng: np.random.Generator, ring: Torus, spacing_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform points on a horizontal torus (tube angle by inverse CDF)."""
    big, small = ring.major_radius_m, ring.minor_radius_m
    n = _count(4 * math.pi**2 * big * small, spacing_m)
    grid = np.linspace(0.0, 2 * math.pi, 4097)
    cdf = (big * grid + small * np.sin(grid)) / (2 * math.pi * big)
    psi = np.interp(rng.random(n), cdf, grid)  # tube angle, 0 = outermost
    theta = rng.uniform(0.0, 2 * math.pi, n)  # around the ring
    normals = np.column_stack(
        (np.cos(psi) * np.cos(theta), np.cos(psi) * np.sin(theta), np.sin(psi))
    )
    radial = big + small * np.cos(psi)
    pts = np.column_stack((radial * np.cos(theta), radial * np.sin(theta), small * np.sin(psi)))
    return pts + np.asarray(ring.center_m), normals


def _box_faces(
    rng: np.random.Generator, box: AxisBox, spacing_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """The five visible faces of a box standing on the floor (no bottom)."""
    (x0, y0, z0), (x1, y1, z1) = box.min_m, box.max_m
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    faces = (
        _rect(rng, (x0, y0, z1), (dx, 0, 0), (0, dy, 0), spacing_m),  # top
        _rect(rng, (x0, y0, z0), (dx, 0, 0), (0, 0, dz), spacing_m),  # -y face
        _rect(rng, (x0, y1, z0), (dx, 0, 0), (0, 0, dz), spacing_m),  # +y face
        _rect(rng, (x0, y0, z0), (0, dy, 0), (0, 0, dz), spacing_m),  # -x end
        _rect(rng, (x1, y0, z0), (0, dy, 0), (0, 0, dz), spacing_m),  # +x end
    )
    return np.concatenate([f[0] for f in faces]), np.concatenate([f[1] for f in faces])


def _windows(spec: SceneSpec) -> tuple[Window, ...]:
    z0, z1 = spec.window_z_m
    out = []
    for x0, x1 in spec.windows_x_m:
        rise = (x1 - x0) * math.sqrt(3.0) / 2.0 if spec.pointed_arch else 0.0
        out.append(Window(x0, x1, z0, z1, spec.glass_y_m, z1 - rise))
    return tuple(out)


def _obstacles(spec: SceneSpec) -> Obstacles:
    z_floor, z_ceiling = spec.nave_min_m[2], spec.nave_max_m[2]
    pillars = tuple(
        Cylinder(
            (x, spec.pillar_y_m, z_floor), (x, spec.pillar_y_m, z_ceiling), spec.pillar_radius_m
        )
        for x in spec.pillar_x_m
    )
    y_lo, y_hi = spec.pew_y_range_m
    pitch = (y_hi - y_lo - spec.pew_depth_m) / max(spec.pew_rows - 1, 1)
    pews = tuple(
        AxisBox(
            (x0, y_lo + i * pitch, z_floor),
            (x1, y_lo + i * pitch + spec.pew_depth_m, z_floor + spec.pew_height_m),
        )
        for x0, x1 in spec.pew_blocks_x_m
        for i in range(spec.pew_rows)
    )
    cx, cy, cz = spec.chandelier_center_m
    ring = Torus(spec.chandelier_center_m, spec.chandelier_radius_m, spec.chandelier_tube_radius_m)
    spokes = tuple(
        Cylinder(
            (cx, cy, cz),
            (
                cx + spec.chandelier_radius_m * math.cos(a),
                cy + spec.chandelier_radius_m * math.sin(a),
                cz,
            ),
            spec.chain_radius_m,
        )
        for a in (0.0, math.pi / 2, math.pi, 3 * math.pi / 2)
    )
    chain = Cylinder((cx, cy, cz), (cx, cy, z_ceiling), spec.chain_radius_m)
    return Obstacles(pillars, pews, ring, (chain, *spokes))


def _nave_patches(
    rng: np.random.Generator, spec: SceneSpec, windows: tuple[Window, ...], obstacles: Obstacles
) -> list[_Patch]:
    """Walls (with the window holes), floor and ceiling, minus what pillars and pews hide."""
    (x0, y0, z0), (x1, y1, z1) = spec.nave_min_m, spec.nave_max_m
    dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
    s = spec.spacing_m

    def hidden(pts: np.ndarray, with_pews: bool) -> np.ndarray:
        mask = np.zeros(len(pts), bool)
        for p in obstacles.pillars:
            r2 = (pts[:, 0] - p.start_m[0]) ** 2 + (pts[:, 1] - p.start_m[1]) ** 2
            mask |= r2 < p.radius_m**2
        for b in obstacles.pews if with_pews else ():
            mask |= np.all((pts[:, :2] >= b.min_m[:2]) & (pts[:, :2] <= b.max_m[:2]), axis=1)
        return mask

    patches = []
    pts, nrm = _rect(rng, (x0, y0, z0), (dx, 0, 0), (0, 0, dz), s)  # window wall
    holes = np.zeros(len(pts), bool)
    for w in windows:
        holes |= w.contains(pts[:, 0], pts[:, 2])
    patches.append(_Patch(pts[~holes], nrm[~holes], Label.WALL))
    for origin, u, v in (
        ((x0, y1, z0), (dx, 0, 0), (0, 0, dz)),
        ((x0, y0, z0), (0, dy, 0), (0, 0, dz)),
        ((x1, y0, z0), (0, dy, 0), (0, 0, dz)),
    ):
        patches.append(_Patch(*_rect(rng, origin, u, v, s), Label.WALL))
    for z, label, with_pews in ((z0, Label.FLOOR, True), (z1, Label.CEILING, False)):
        pts, nrm = _rect(rng, (x0, y0, z), (dx, 0, 0), (0, dy, 0), s)
        keep = ~hidden(pts, with_pews)
        patches.append(_Patch(pts[keep], nrm[keep], label))
    return patches


def _window_patches(
    rng: np.random.Generator, spec: SceneSpec, windows: tuple[Window, ...]
) -> list[_Patch]:
    """Glass (with texture coordinates) and the reveals between the glass and the wall."""
    y_wall = spec.nave_min_m[1]
    depth = y_wall - spec.glass_y_m
    s = spec.spacing_m
    patches = []
    for w in windows:
        width, height = w.x_max_m - w.x_min_m, w.z_max_m - w.z_min_m
        pts, nrm = _rect(
            rng,
            (w.x_min_m, w.glass_y_m, w.z_min_m),
            (width, 0, 0),
            (0, 0, height),
            spec.glass_spacing_m,
        )
        keep = w.contains(pts[:, 0], pts[:, 2])
        pts, nrm = pts[keep], nrm[keep]
        uv = np.column_stack(((pts[:, 0] - w.x_min_m) / width, (pts[:, 2] - w.z_min_m) / height))
        patches.append(_Patch(pts, nrm, Label.GLASS, uv))

        side = w.spring_z_m - w.z_min_m
        reveal = [
            _rect(rng, (w.x_min_m, w.glass_y_m, w.z_min_m), (0, depth, 0), (0, 0, side), s),
            _rect(rng, (w.x_max_m, w.glass_y_m, w.z_min_m), (0, depth, 0), (0, 0, side), s),
            _rect(rng, (w.x_min_m, w.glass_y_m, w.z_min_m), (width, 0, 0), (0, depth, 0), s),
        ]
        if spec.pointed_arch:
            # Left half of the arch lies on the circle of radius `width` around the right
            # springing point (angles 120..180 deg), the right half mirrors it (0..60 deg).
            for cx, a0 in ((w.x_max_m, 2 * math.pi / 3), (w.x_min_m, 0.0)):
                n = _count(width * math.pi / 3 * depth, s)
                ang = rng.uniform(a0, a0 + math.pi / 3, n)
                y = rng.uniform(spec.glass_y_m, y_wall, n)
                radial = np.column_stack((np.cos(ang), np.zeros(n), np.sin(ang)))
                pts = np.column_stack(
                    (cx + width * radial[:, 0], y, w.spring_z_m + width * radial[:, 2])
                )
                reveal.append((pts, -radial))
        else:
            reveal.append(
                _rect(rng, (w.x_min_m, w.glass_y_m, w.z_max_m), (width, 0, 0), (0, depth, 0), s)
            )
        patches.append(
            _Patch(
                np.concatenate([r[0] for r in reveal]),
                np.concatenate([r[1] for r in reveal]),
                Label.REVEAL,
            )
        )
    return patches


def _obstacle_patches(
    rng: np.random.Generator, spec: SceneSpec, obstacles: Obstacles
) -> list[_Patch]:
    s = spec.spacing_m
    patches = []
    for p in obstacles.pillars:
        height = p.end_m[2] - p.start_m[2]
        n = _count(2 * math.pi * p.radius_m * height, s)
        phi = rng.uniform(0.0, 2 * math.pi, n)
        nrm = np.column_stack((np.cos(phi), np.sin(phi), np.zeros(n)))
        pts = np.asarray(p.start_m) + p.radius_m * nrm
        pts[:, 2] += rng.random(n) * height
        patches.append(_Patch(pts, nrm, Label.PILLAR))
    for b in obstacles.pews:
        patches.append(_Patch(*_box_faces(rng, b, s), Label.PEW))
    patches.append(_Patch(*_torus(rng, obstacles.chandelier_ring, s), Label.CHANDELIER))
    for rod in obstacles.chandelier_rods:
        patches.append(
            _Patch(*_rod(rng, rod.start_m, rod.end_m, rod.radius_m, s), Label.CHANDELIER)
        )
    return patches


def make_texture(rng: np.random.Generator, spec: SceneSpec, window: Window) -> np.ndarray:
    """Procedural stained glass, (H, W, 3) uint8 RGB: Voronoi panes of saturated colour
    with dark lead lines; pixels outside the window outline are lead too."""
    h, w = spec.texture_shape_px
    width_m, height_m = window.x_max_m - window.x_min_m, window.z_max_m - window.z_min_m
    n_cells = max(int(round(width_m * height_m / spec.texture_cell_m**2)), 2)
    seeds = rng.random((n_cells, 2)) * (w, h)
    hue = rng.integers(0, 180, n_cells)  # OpenCV hue range
    sat = rng.integers(180, 256, n_cells)
    val = rng.integers(150, 256, n_cells)
    hsv = np.stack((hue, sat, val), axis=1).astype(np.uint8)[None]
    palette = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0]

    cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    pix = np.column_stack((cols.ravel(), rows.ravel()))
    dist, idx = cKDTree(seeds).query(pix, k=2)
    image = palette[idx[:, 0]].reshape(h, w, 3)
    lead = ((dist[:, 1] - dist[:, 0]) < spec.lead_width_px).reshape(h, w)

    x_m = window.x_min_m + cols / w * width_m
    z_m = window.z_max_m - rows / h * height_m
    inside = window.contains(x_m.ravel(), z_m.ravel()).reshape(h, w).astype(np.uint8)
    kernel = np.ones((2 * spec.lead_width_px + 1,) * 2, np.uint8)
    inside = cv2.erode(inside, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    image[lead | (inside == 0)] = (25, 22, 20)
    return image


def generate_scene(spec: SceneSpec) -> Scene:
    """Sample the scene; pure and deterministic: same spec (seed) -> same arrays, bit for bit."""
    rng = np.random.default_rng(spec.seed)
    windows = _windows(spec)
    obstacles = _obstacles(spec)
    texture = make_texture(rng, spec, windows[0])
    patches = (
        _nave_patches(rng, spec, windows, obstacles)
        + _window_patches(rng, spec, windows)
        + _obstacle_patches(rng, spec, obstacles)
    )

    points = np.concatenate([p.points for p in patches])
    normals = np.concatenate([p.normals for p in patches])
    labels = np.concatenate([np.full(len(p.points), p.label, np.int8) for p in patches])
    points += rng.normal(0.0, spec.noise_m, len(points))[:, None] * normals

    stone = np.array([0.70, 0.66, 0.58])
    shade = np.clip(1.0 + 0.06 * rng.standard_normal(len(points)), 0.0, 1.0 / stone.max())
    colors = shade[:, None] * stone
    glass = labels == Label.GLASS
    uv = np.concatenate([p.uv for p in patches if p.uv is not None])
    h, w = texture.shape[:2]
    col = np.clip((uv[:, 0] * w).astype(int), 0, w - 1)
    row = np.clip(((1.0 - uv[:, 1]) * h).astype(int), 0, h - 1)
    colors[glass] = texture[row, col] / 255.0

    for a in (points, colors, labels, texture):
        a.setflags(write=False)
    box = OrientedBox(spec.window_box_min_m, spec.window_box_max_m, spec.window_box_yaw_rad)
    return Scene(spec, points, colors, labels, texture, box, windows, obstacles, spec.start_m)


# --- files -----------------------------------------------------------------------------


def scene_metadata(scene: Scene) -> dict:
    """What scene.json holds: plain lists, meters and radians."""
    spec = scene.spec
    return {
        "frame": "cloud frame: meters, x and y horizontal, z up",
        "seed": spec.seed,
        "point_count": int(len(scene.points)),
        "spacing_m": spec.spacing_m,
        "glass_spacing_m": spec.glass_spacing_m,
        "noise_m": spec.noise_m,
        "nave": {"min_m": list(spec.nave_min_m), "max_m": list(spec.nave_max_m)},
        "window_box": {
            "min_m": list(scene.window_box.min_m),
            "max_m": list(scene.window_box.max_m),
            "yaw_rad": scene.window_box.yaw_rad,
        },
        "windows": [asdict(w) for w in scene.windows],
        "obstacles": asdict(scene.obstacles),
        "start_m": list(scene.start_m),
        "labels": {label.name.lower(): int(label) for label in Label},
        "texture": {
            "file": TEXTURE_NAME,
            "shape_px": list(scene.texture.shape[:2]),
            "mapping": "pixel (row r, col c) of an H x W image sits at x = x_min_m + (c + 0.5)"
            " / W * (x_max_m - x_min_m), z = z_max_m - (r + 0.5) / H * (z_max_m -"
            " z_min_m) on every window's glass",
        },
    }


def write_scene(scene: Scene, out_dir: Path) -> SceneFiles:
    """Write church.ply (binary, with colours), labels.npy, window_texture.png and
    scene.json into out_dir, via a temporary sibling directory so nothing is half-written.
    church.ply is moved in last: its presence means the set is complete."""
    import open3d as o3d  # heavy (~1 s); only writing needs it

    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    try:
        staged = SceneFiles.in_dir(tmp)
        # open3d refuses read-only arrays: hand it copies
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(scene.points)))
        cloud.colors = o3d.utility.Vector3dVector(np.array(scene.colors))
        if not o3d.io.write_point_cloud(str(staged.cloud_ply), cloud, write_ascii=False):
            raise OSError(f"{staged.cloud_ply}: open3d could not write the cloud")
        np.save(staged.labels_npy, scene.labels)
        if not cv2.imwrite(str(staged.texture_png), cv2.cvtColor(scene.texture, cv2.COLOR_RGB2BGR)):
            raise OSError(f"{staged.texture_png}: could not write the texture")
        staged.scene_json.write_text(json.dumps(scene_metadata(scene), indent=2) + "\n")

        out_dir.mkdir(exist_ok=True)
        final = SceneFiles.in_dir(out_dir)
        for name in ("labels_npy", "texture_png", "scene_json", "cloud_ply"):
            os.replace(getattr(staged, name), getattr(final, name))
        return final
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def ensure_scene(out_dir: Path, spec: SceneSpec | None = None) -> SceneFiles:
    """Generate and write the scene unless out_dir already holds all four files.

    An existing scene is reused as is, whatever its seed; delete it to regenerate."""
    files = SceneFiles.in_dir(Path(out_dir))
    if all(
        p.exists() for p in (files.cloud_ply, files.labels_npy, files.texture_png, files.scene_json)
    ):
        return files
    return write_scene(generate_scene(spec if spec is not None else SceneSpec()), out_dir)


# --- command line ----------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, no usage dump
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    defaults = SceneSpec()
    p = _Parser(
        prog="scenes.church",
        description="Generate the seeded church-interior demo scene: a LiDAR-like point "
        "cloud of a nave with two stained-glass windows, pillars, a chandelier "
        "and pews. Writes church.ply, labels.npy, window_texture.png and "
        "scene.json into --out.",
        epilog="example: python -m scenes.church --out out/scene --seed 7",
    )
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="output directory (created; existing files are replaced)",
    )
    p.add_argument(
        "--seed", type=int, default=defaults.seed, help=f"random seed (default {defaults.seed})"
    )
    p.add_argument(
        "--spacing",
        type=float,
        default=defaults.spacing_m,
        metavar="M",
        help=f"point spacing on walls and obstacles, m (default {defaults.spacing_m})",
    )
    p.add_argument(
        "--glass-spacing",
        type=float,
        default=defaults.glass_spacing_m,
        metavar="M",
        help=f"point spacing on the glass, m (default {defaults.glass_spacing_m})",
    )
    p.add_argument(
        "--noise",
        type=float,
        default=defaults.noise_m,
        metavar="M",
        help=f"range noise sigma along the surface normal, m (default {defaults.noise_m})",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m scenes.church`` / ``make-scene``."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        spec = SceneSpec(
            seed=args.seed,
            spacing_m=args.spacing,
            glass_spacing_m=args.glass_spacing,
            noise_m=args.noise,
        )
        scene = generate_scene(spec)
        files = write_scene(scene, args.out)
    except (SceneSpecError, OSError) as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    print(f"{parser.prog}: wrote {len(scene.points)} points to {files.cloud_ply}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
