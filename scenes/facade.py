"""Seeded demo scene: the exterior of a gabled facade with what a real site puts in front.

A second known-answer site, built to need a pitching camera: the wall stands on the
ground (its lowest strip can only be seen from above the clearance, looking down), an
overhead cable runs in front of it, a tree canopy hangs beside and in front of its left
corner, a railing and a lamp post stand in front of it. Cloud frame: meters, z up; the
facade is the plane y = 0, 12 m wide (x 0..12) and 12 m high at the gable's apex, its
free side towards +y; the ground is z = 0.

Run ``python -m scenes.facade --out DIR`` to write ``facade.ply``, ``labels.npy`` and
``scene.json``; plan-mission generates it on first use (``configs/facade.yaml``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from enum import IntEnum
from pathlib import Path

import numpy as np

from scenes.church import _rect, _rod

Vec3 = tuple[float, float, float]
CLOUD_NAME = "facade.ply"
LABELS_NAME = "labels.npy"
META_NAME = "scene.json"


class Label(IntEnum):
    """Class of each point, so tests can check what is where."""

    WALL = 0
    GROUND = 1
    RECESS = 2
    BUTTRESS = 3
    CABLE = 4
    TREE = 5
    RAILING = 6
    LAMP = 7


@dataclass(frozen=True, slots=True)
class FacadeSpec:
    """Every number of the facade scene; the defaults are shared with configs/facade.yaml."""

    seed: int = 0
    wall_spacing_m: float = 0.03
    """Mean point spacing on the facade (the object photographed)."""
    spacing_m: float = 0.08
    """Mean point spacing on the ground and the other surfaces."""
    noise_m: float = 0.008
    """Gaussian range noise along each surface's normal."""
    width_m: float = 12.0
    eaves_m: float = 9.0
    """Height of the gable's foot; the apex is at ``apex_m`` in the middle."""
    apex_m: float = 12.0
    window_m: tuple[float, float, float, float] = (3.0, 5.0, 4.5, 7.5)
    """Window recess x0, x1, z0, z1 (0.3 m deep)."""
    portal_m: tuple[float, float, float] = (6.5, 8.5, 3.0)
    """Portal x0, x1 and height (0.5 m deep)."""
    buttresses_m: tuple[tuple[float, float, float], ...] = ((2.0, 1.2, 6.0), (10.0, 1.5, 6.0))
    """Each buttress: left edge x, protrusion, height (0.6 m wide)."""
    cable_m: tuple[Vec3, Vec3] = ((-3.0, 1.5, 7.4), (15.0, 6.0, 6.6))
    """Overhead cable end points (it sags 0.4 m in the middle), 1.5 to 6 m in front."""
    canopy_centre_m: Vec3 = (-1.6, 2.0, 5.5)
    canopy_radius_m: float = 1.5
    railing_y_m: float = 2.0
    lamp_m: Vec3 = (5.0, 3.0, 4.0)
    """Lamp post foot x, y and height."""


@dataclass(frozen=True, slots=True)
class Facade:
    """The generated cloud: points (n, 3), labels (n,) and the spec it came from."""

    spec: FacadeSpec
    points: np.ndarray
    labels: np.ndarray


def _wall(rng: np.random.Generator, spec: FacadeSpec) -> np.ndarray:
    """The facade face y = 0: rectangle plus gable, less the recesses and buttress feet."""
    s = spec
    pts, _ = _rect(rng, (0, 0, 0), (s.width_m, 0, 0), (0, 0, s.apex_m), s.wall_spacing_m)
    x, z = pts[:, 0], pts[:, 2]
    half = s.width_m / 2
    gable = z <= s.eaves_m + (s.apex_m - s.eaves_m) * (1 - np.abs(x - half) / half)
    wx0, wx1, wz0, wz1 = s.window_m
    px0, px1, ph = s.portal_m
    holes = ((x > wx0) & (x < wx1) & (z > wz0) & (z < wz1)) | ((x > px0) & (x < px1)
                                                               & (z < ph))
    for bx, _, bh in s.buttresses_m:
        holes |= (x > bx) & (x < bx + 0.6) & (z < bh)
    return pts[gable & ~holes]


def _box(rng: np.random.Generator, lo: Vec3, hi: Vec3, spacing: float,
         faces: str) -> np.ndarray:
    """Faces of an axis box (``faces`` from "xXyYzZ": min/max x, y, z)."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    out = []
    table = {"x": ((x0, y0, z0), (0, y1 - y0, 0), (0, 0, z1 - z0)),
             "X": ((x1, y0, z0), (0, y1 - y0, 0), (0, 0, z1 - z0)),
             "y": ((x0, y0, z0), (x1 - x0, 0, 0), (0, 0, z1 - z0)),
             "Y": ((x0, y1, z0), (x1 - x0, 0, 0), (0, 0, z1 - z0)),
             "z": ((x0, y0, z0), (x1 - x0, 0, 0), (0, y1 - y0, 0)),
             "Z": ((x0, y0, z1), (x1 - x0, 0, 0), (0, y1 - y0, 0))}
    for f in faces:
        out.append(_rect(rng, *table[f], spacing)[0])
    return np.concatenate(out)


def _cable(rng: np.random.Generator, spec: FacadeSpec) -> np.ndarray:
    """A 1 cm cable sagging 0.4 m in the middle, as a chain of short rods."""
    a, b = (np.array(p, float) for p in spec.cable_m)
    t = np.linspace(0, 1, 61)
    chain = a + t[:, None] * (b - a)
    chain[:, 2] -= 1.6 * t * (1 - t)
    return np.concatenate([_rod(rng, p, q, 0.01, 0.01)[0]
                           for p, q in zip(chain[:-1], chain[1:], strict=True)])


def _canopy(rng: np.random.Generator, spec: FacadeSpec) -> np.ndarray:
    """Leaves: points filling a ball (a canopy is seen into, not only on its surface)."""
    r = spec.canopy_radius_m
    n = int(4 / 3 * np.pi * r**3 / spec.spacing_m**3 * 0.15)
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    radius = r * rng.random(n) ** (1 / 3)
    crown = np.asarray(spec.canopy_centre_m) + radius[:, None] * direction
    cx, cy, cz = spec.canopy_centre_m
    trunk = _rod(rng, (cx, cy, 0), (cx, cy, cz - r * 0.5), 0.15, spec.spacing_m)[0]
    return np.concatenate([crown, trunk])


def _railing(rng: np.random.Generator, spec: FacadeSpec) -> np.ndarray:
    """Two rails (0.5 m and 1.0 m) on posts every 1.5 m, from x 0.5 to 11.5."""
    y = spec.railing_y_m
    parts = [_rod(rng, (0.5, y, h), (11.5, y, h), 0.025, 0.02)[0] for h in (0.5, 1.0)]
    parts += [_rod(rng, (x, y, 0), (x, y, 1.0), 0.03, 0.02)[0]
              for x in np.arange(0.5, 11.6, 1.5)]
    return np.concatenate(parts)


def _lamp(rng: np.random.Generator, spec: FacadeSpec) -> np.ndarray:
    """A 6 cm pole with a 0.4 m lamp head."""
    x, y, h = spec.lamp_m
    pole = _rod(rng, (x, y, 0), (x, y, h), 0.06, 0.02)[0]
    head = _box(rng, (x - 0.2, y - 0.2, h), (x + 0.2, y + 0.2, h + 0.4), 0.03, "xXyYzZ")
    return np.concatenate([pole, head])


def generate_facade(spec: FacadeSpec = FacadeSpec()) -> Facade:  # noqa: B008 (frozen)
    """Sample the scene; pure and deterministic: same spec (seed) -> same arrays."""
    rng = np.random.default_rng(spec.seed)
    s = spec
    wx0, wx1, wz0, wz1 = s.window_m
    px0, px1, ph = s.portal_m
    parts: list[tuple[np.ndarray, Label]] = [
        (_wall(rng, s), Label.WALL),
        (_rect(rng, (-6, -3, 0), (24, 0, 0), (0, 15, 0), s.spacing_m)[0], Label.GROUND),
        (_box(rng, (wx0, -0.3, wz0), (wx1, 0, wz1), 0.03, "yxXzZ"), Label.RECESS),
        (_box(rng, (px0, -0.5, 0), (px1, 0, ph), 0.03, "yxXZ"), Label.RECESS),
    ]
    for bx, depth, bh in s.buttresses_m:
        parts.append((_box(rng, (bx, 0, 0), (bx + 0.6, depth, bh), s.spacing_m / 2, "xXYZ"),
                      Label.BUTTRESS))
    parts += [(_cable(rng, s), Label.CABLE), (_canopy(rng, s), Label.TREE),
              (_railing(rng, s), Label.RAILING), (_lamp(rng, s), Label.LAMP)]
    points = np.concatenate([p for p, _ in parts])
    labels = np.concatenate([np.full(len(p), label, np.int8) for p, label in parts])
    points = points + rng.normal(0.0, s.noise_m, points.shape)
    for a in (points, labels):
        a.setflags(write=False)
    return Facade(spec, points, labels)


def write_facade(scene: Facade, out_dir: Path) -> Path:
    """Write facade.ply, labels.npy and scene.json via a temporary sibling directory;
    facade.ply is moved in last (its presence means the set is complete)."""
    import open3d as o3d  # heavy; only writing needs it

    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", dir=out_dir.parent))
    try:
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.array(scene.points)))
        if not o3d.io.write_point_cloud(str(tmp / CLOUD_NAME), cloud, write_ascii=False):
            raise OSError(f"{tmp / CLOUD_NAME}: open3d could not write the cloud")
        np.save(tmp / LABELS_NAME, scene.labels)
        meta = {"spec": asdict(scene.spec), "points": len(scene.points),
                "labels": {label.name: int((scene.labels == label).sum()) for label in Label}}
        (tmp / META_NAME).write_text(json.dumps(meta, indent=2) + "\n")
        out_dir.mkdir(exist_ok=True)
        for name in (LABELS_NAME, META_NAME, CLOUD_NAME):
            os.replace(tmp / name, out_dir / name)
        return out_dir / CLOUD_NAME
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def ensure_facade(out_dir: Path, spec: FacadeSpec = FacadeSpec()) -> Path:  # noqa: B008
    """Generate and write the scene unless ``out_dir`` already holds it; the cloud's path."""
    cloud = Path(out_dir) / CLOUD_NAME
    if cloud.exists() and (Path(out_dir) / LABELS_NAME).exists():
        return cloud
    return write_facade(generate_facade(spec), out_dir)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m scenes.facade``."""
    parser = argparse.ArgumentParser(
        prog="scenes.facade", description="Generate the seeded facade demo scene: a gabled "
        "wall on the ground with a window recess, a portal, two buttresses, an overhead "
        "cable, a tree, a railing and a lamp post. Writes facade.ply, labels.npy and "
        "scene.json into --out.", epilog="example: python -m scenes.facade --out out/facade")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        path = write_facade(generate_facade(FacadeSpec(seed=args.seed)), args.out)
    except OSError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    print(f"{parser.prog}: wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
