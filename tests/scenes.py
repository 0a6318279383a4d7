"""Small seeded known-answer clouds and the configs that go with them (planner tests).

Every scene is a room-like cloud in the z-up cloud frame: the target wall is the plane
y = 0 (free side +y), with a floor (z = 0) and a back wall (y = depth) so that the
default flight volume (the cloud's bounds less the clearance) is a real volume.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
SHARED_DATA = REPO / ".." / "shared" / "data"


@dataclass(frozen=True, slots=True)
class WallScene:
    """points (n, 3); the wall's extent; where the pillar is (if any)."""

    points: np.ndarray
    width_m: float
    height_m: float
    depth_m: float
    pillar_xy_m: tuple[float, float] | None


def _rect(rng: np.random.Generator, origin, du, dv, spacing: float) -> np.ndarray:
    origin, du, dv = (np.asarray(a, float) for a in (origin, du, dv))
    n = int(np.linalg.norm(du) * np.linalg.norm(dv) / spacing ** 2)
    s = rng.random((n, 2))
    return origin + s[:, :1] * du + s[:, 1:] * dv


def wall_scene(seed: int = 0, width_m: float = 8.0, height_m: float = 6.0,
               depth_m: float = 10.0, spacing_m: float = 0.04, noise_m: float = 0.005,
               pillar_xy_m: tuple[float, float] | None = None,
               pillar_radius_m: float = 0.3) -> WallScene:
    """A wall (the target, y = 0, x in [0, width], z in [1, 1 + height]) in a room."""
    rng = np.random.default_rng(seed)
    margin = 3.0
    x0, x1 = -margin, width_m + margin
    top = 1.0 + height_m + 2.0
    parts = [
        _rect(rng, (0, 0, 1.0), (width_m, 0, 0), (0, 0, height_m), spacing_m),
        _rect(rng, (x0, 0, 0), (x1 - x0, 0, 0), (0, 0, 0.8), 0.1),           # below it
        _rect(rng, (x0, 0, 0), (x1 - x0, 0, 0), (0, depth_m, 0), 0.15),      # floor
        _rect(rng, (x0, depth_m, 0), (x1 - x0, 0, 0), (0, 0, top), 0.15),    # back wall
        _rect(rng, (x0, 0, top), (x1 - x0, 0, 0), (0, depth_m, 0), 0.3),     # ceiling
    ]
    wall = parts[0]
    wall[:, 1] += rng.normal(0, noise_m, len(wall))
    if pillar_xy_m is not None:
        n = int(2 * np.pi * pillar_radius_m * top / 0.03 ** 2)
        a = rng.random(n) * 2 * np.pi
        z = rng.random(n) * top
        parts.append(np.column_stack([pillar_xy_m[0] + pillar_radius_m * np.cos(a),
                                      pillar_xy_m[1] + pillar_radius_m * np.sin(a), z]))
    return WallScene(np.concatenate(parts), width_m, height_m, depth_m, pillar_xy_m)


@dataclass(frozen=True, slots=True)
class RecessScene:
    """points (n, 3); glass (n,) bool: the points of the glass; the window's extent."""

    points: np.ndarray
    glass: np.ndarray
    width_m: float
    height_m: float
    depth_m: float
    sill_z_m: float


def recess_scene(seed: int = 0, width_m: float = 3.0, height_m: float = 3.0,
                 depth_m: float = 0.3, noise_m: float = 0.015) -> RecessScene:
    """A window recessed in a wall, as in the demo church: the wall face y = 0 with a hole
    x in [0, width], z in [1, 1 + height]; the glass at y = -depth; four reveals joining
    them; a floor and a back wall (y = 8). Every surface carries Gaussian noise
    ``noise_m`` along its own normal (the glass at 2 cm spacing, the rest at 3 cm)."""
    rng = np.random.default_rng(seed)
    z0, z1 = 1.0, 1.0 + height_m

    def noisy(points: np.ndarray, axis: int) -> np.ndarray:
        points[:, axis] += rng.normal(0, noise_m, len(points))
        return points

    glass = noisy(_rect(rng, (0, -depth_m, z0), (width_m, 0, 0), (0, 0, height_m), 0.02), 1)
    face = _rect(rng, (-3.0, 0, 0), (width_m + 6.0, 0, 0), (0, 0, z1 + 2.0), 0.03)
    face = face[~((face[:, 0] > 0) & (face[:, 0] < width_m) & (face[:, 2] > z0)
                  & (face[:, 2] < z1))]
    parts = [
        noisy(face, 1),
        noisy(_rect(rng, (0, -depth_m, z0), (0, depth_m, 0), (0, 0, height_m), 0.03), 0),
        noisy(_rect(rng, (width_m, -depth_m, z0), (0, depth_m, 0), (0, 0, height_m), 0.03), 0),
        noisy(_rect(rng, (0, -depth_m, z0), (width_m, 0, 0), (0, depth_m, 0), 0.03), 2),
        noisy(_rect(rng, (0, -depth_m, z1), (width_m, 0, 0), (0, depth_m, 0), 0.03), 2),
        _rect(rng, (-3.0, 0, 0), (width_m + 6.0, 0, 0), (0, 8.0, 0), 0.15),       # floor
        _rect(rng, (-3.0, 8.0, 0), (width_m + 6.0, 0, 0), (0, 0, z1 + 2.0), 0.15),  # back
    ]
    points = np.concatenate([glass, *parts])
    is_glass = np.zeros(len(points), dtype=bool)
    is_glass[:len(glass)] = True
    return RecessScene(points, is_glass, width_m, height_m, depth_m, z0)


def write_ply(path: Path, points: np.ndarray) -> Path:
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, float)))
    o3d.io.write_point_cloud(str(path), cloud)
    return path


def write_config(folder: Path, cloud: Path, box_min, box_max, *, yaw_deg: float = 0.0,
                 planner: dict | None = None, camera: dict | None = None,
                 cloud_extra: dict | None = None) -> Path:
    """A mission YAML in ``folder`` using the repo's configs with overrides."""
    folder.mkdir(parents=True, exist_ok=True)
    plan = yaml.safe_load((CONFIGS / "planner.yaml").read_text())
    plan.update(planner or {})
    cam = yaml.safe_load((CONFIGS / "camera.yaml").read_text())
    cam.update(camera or {})
    (folder / "planner.yaml").write_text(yaml.safe_dump(plan))
    (folder / "camera.yaml").write_text(yaml.safe_dump(cam))
    mission = {
        "camera": "camera.yaml", "planner": "planner.yaml",
        "vehicle": str(CONFIGS / "vehicle.yaml"),
        "cloud": {"path": str(cloud), **(cloud_extra or {})},
        "box": {"min_m": list(box_min), "max_m": list(box_max), "yaw_deg": yaw_deg},
    }
    path = folder / "mission.yaml"
    path.write_text(yaml.safe_dump(mission))
    return path


WALL_PLANNER = {"start_m": [4.0, 8.0, 2.0], "clearance_m": 0.5}
"""Planner overrides for the wall scenes (start in the room, in front of the wall)."""


def wall_config(folder: Path, scene: WallScene, **planner) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    cloud = write_ply(folder / "wall.ply", scene.points)
    return write_config(folder, cloud, (-0.2, -0.1, 0.9),
                        (scene.width_m + 0.2, 0.1, 1.1 + scene.height_m),
                        planner={**WALL_PLANNER, **planner})
