"""render-images: the photographs of a dry run, from the simulator's true pose at each capture.

Runs after the flight, from the state log, so it never slows the flight loop.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict
from pathlib import Path

import cv2
import numpy as np

from imaging.captures import Capture, read_captures
from imaging.church_render import WallAtlas, build_atlas, load_church, render_church
from imaging.exif import GpsPosition, write_jpeg
from imaging.optics import apply_lens_blur
from imaging.pinhole import Intrinsics
from imaging.splat import point_spacing_m, render_cloud
from mission.config import Camera, load_mission_config
from mission.errors import InputError, run_cli
from mission.georef import Georef, georef_of
from scenes.church import META_NAME

PROG = "render-images"
IMAGES_DIR = "images"
SENSOR_NOISE_DN = 1.0
"""Gaussian read noise added to every channel, digital numbers (seeded per image)."""
WORKERS = 2
"""Photographs rendered at once (the demo machine has 2 cores)."""
FRAME_NOTE = "cloud frame: meters, z up; yaw CCW from +x (view direction); pitch up > 0"


def image_name(index: int) -> str:
    """File name of the photograph with this camera image index."""
    return f"IMG_{index:04d}.jpg"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="Render the photograph of every capture of a "
                "fly-mission --dry-run from the simulator's true pose (state log), with "
                "camera.yaml's intrinsics and depth-of-field blur. Writes FLIGHT_DIR/images/"
                "IMG_NNNN.jpg (EXIF: focal length, sensor size, time; GPS when the mission "
                "file has a georef) and IMG_NNNN.json "
                "(true pose).",
                epilog="example: render-images out/flight --config configs/demo.yaml")
    p.add_argument("flight_dir", type=Path, metavar="FLIGHT_DIR")
    p.add_argument("--config", type=Path, default=Path("configs/demo.yaml"),
                   help="mission config (camera, vehicle alignment, cloud); default %(default)s")
    p.add_argument("--path", type=Path, default=None,
                   help="path.csv flown (default: the one flight.jsonl names)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--scene", type=Path, default=None, metavar="DIR",
                     help="demo scene dir (scene.json): analytic render (default: the config's "
                     "cloud directory when it holds scene.json)")
    src.add_argument("--cloud", type=Path, default=None, metavar="PLY",
                     help="coloured point cloud to splat instead (default: the config's cloud "
                     "when there is no scene.json beside it)")
    p.add_argument("--scale", type=float, default=1.0,
                   help="render at this fraction of camera.yaml's image size (tests; default 1)")
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    return p


def add_sensor_noise(rgb: np.ndarray, seed: int) -> np.ndarray:
    """rgb plus Gaussian read noise of SENSOR_NOISE_DN, rounded, saturated (seeded)."""
    cv2.setRNGSeed(seed)
    noise = np.empty(rgb.shape, np.int16)
    cv2.randn(noise, 0.0, SENSOR_NOISE_DN)
    return cv2.add(rgb.astype(np.int16), noise, dtype=cv2.CV_8U)


def _load_cloud(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import open3d as o3d  # heavy: only for the splat renderer

    if not path.is_file():
        raise InputError(f"{path}: no such point cloud")
    cloud = o3d.io.read_point_cloud(str(path))
    points, colors = np.asarray(cloud.points), np.asarray(cloud.colors)
    if len(points) == 0:
        raise InputError(f"{path}: no points")
    if len(colors) != len(points):
        raise InputError(f"{path}: the cloud has no RGB colours (needed to render images)")
    return points, colors


def _pose_dict(pose: object) -> dict | None:
    return None if pose is None else {k: round(v, 6) for k, v in asdict(pose).items()}


def gps_position(georef: Georef | None, capture: Capture) -> GpsPosition | None:
    """Where the georeference puts the capture's true pose on the Earth (None: no georef)."""
    if georef is None:
        return None
    pose = capture.true_pose
    lla = georef.to_wgs84(np.array([[pose.x_m, pose.y_m, pose.z_m]]))[0]
    return GpsPosition((float(lla[0]), float(lla[1]), float(lla[2])),
                       ellipsoidal=georef.altitude_datum == "ellipsoid",
                       bearing_rad=float(georef.bearing_rad(pose.yaw_rad)))


def _gps_dict(gps: GpsPosition | None) -> dict | None:
    if gps is None:
        return None
    return {"lat_deg": round(gps.lla[0], 10), "lon_deg": round(gps.lla[1], 10),
            "alt_m": round(gps.lla[2], 4),
            "altitude_datum": "ellipsoid" if gps.ellipsoidal else "amsl",
            "bearing_deg": round(float(np.degrees(gps.bearing_rad)) % 360.0, 4)}


def _sidecar(capture: Capture, intr: Intrinsics, camera: Camera, renderer: str,
             blur_px: float, gps: GpsPosition | None) -> dict:
    return {
        "image": image_name(capture.image_index),
        "image_index": capture.image_index,
        "t_s": capture.t_s,
        "time_utc": capture.wall_time.isoformat() if capture.wall_time else None,
        "frame": FRAME_NOTE,
        "true_pose": _pose_dict(capture.true_pose),
        "logged_pose": _pose_dict(capture.logged_pose),
        "confirmed": capture.confirmed,
        "camera": {"width_px": intr.width_px, "height_px": intr.height_px,
                   "focal_px": intr.focal_px, "pixel_pitch_m": intr.pixel_pitch_m,
                   "principal_px": [(intr.width_px - 1) / 2, (intr.height_px - 1) / 2],
                   "focal_length_m": camera.focal_length_m,
                   "focus_distance_m": camera.focus_distance_m, "f_number": camera.f_number},
        "renderer": renderer,
        "max_blur_sigma_px": blur_px,
        "gps": _gps_dict(gps),
        "gps_note": ("EXIF GPS from the true pose and the mission file's georef" if gps
                     else "site not georeferenced: no GPS tags"),
    }


def render_flight(flight_dir: Path, config_path: Path, path_csv: Path | None,
                  scene_dir: Path | None, cloud_path: Path | None, scale: float,
                  seed: int) -> tuple[Path, int]:
    """Render every photograph of a flight into FLIGHT_DIR/images (replaced whole)."""
    config = load_mission_config(config_path)
    captures = read_captures(flight_dir, config.vehicle, path_csv)
    georef = georef_of(config.georef, f"{config.source}: georef")
    if scene_dir is None and cloud_path is None:
        default_dir = config.cloud_path.parent
        if (default_dir / META_NAME).is_file():
            scene_dir = default_dir
        else:
            cloud_path = config.cloud_path
    intr = Intrinsics.from_camera(config.camera).scaled(scale)
    church = None
    atlas: WallAtlas | None = None
    if scene_dir is not None:
        church = load_church(scene_dir)
        atlas = build_atlas(church)
        renderer = "church analytic (scenes/church.py geometry and texture)"
    else:
        points, colors = _load_cloud(cloud_path)
        spacing = point_spacing_m(points, np.random.default_rng(seed))
        renderer = f"z-buffered splatting of {cloud_path.name} ({len(points)} points)"
    out = Path(flight_dir) / IMAGES_DIR
    tmp = Path(tempfile.mkdtemp(prefix=".images.", dir=flight_dir))
    try:

        def render_one(capture: Capture) -> None:
            """Render, blur, add noise and write one photograph and its sidecar."""
            if church is not None:
                rgb, depth = render_church(church, atlas, capture.true_pose, intr)
            else:
                rgb, depth = render_cloud(points, colors, capture.true_pose, intr, spacing)
            rgb, blur = apply_lens_blur(rgb, depth, config.camera, intr.pixel_pitch_m)
            rgb = add_sensor_noise(rgb, seed * 100003 + capture.image_index)
            name = image_name(capture.image_index)
            gps = gps_position(georef, capture)
            write_jpeg(tmp / name, rgb, config.camera.focal_length_m, intr.pixel_pitch_m,
                       config.camera.f_number, capture.wall_time, gps)
            side = _sidecar(capture, intr, config.camera, renderer, blur, gps)
            (tmp / name).with_suffix(".json").write_text(json.dumps(side, indent=1) + "\n")

        # photographs are independent: two at a time (NumPy and OpenCV release the GIL)
        with ThreadPoolExecutor(WORKERS) as pool:
            list(pool.map(render_one, captures))
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out, len(captures)


def _main(argv: Sequence[str] | None) -> int:
    args = _parser().parse_args(argv)
    if not args.flight_dir.is_dir():
        raise InputError(f"{args.flight_dir}: not a directory")
    if not 0.01 <= args.scale <= 1.0:
        raise InputError(f"--scale {args.scale}: must be between 0.01 and 1")
    out, n = render_flight(args.flight_dir, args.config, args.path, args.scene, args.cloud,
                           args.scale, args.seed)
    print(f"{PROG}: wrote {n} photographs to {out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``render-images``."""
    return run_cli(PROG, _main, argv)


if __name__ == "__main__":
    sys.exit(main())
