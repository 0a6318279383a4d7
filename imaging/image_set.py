"""A folder of photographs with what is known about each: intrinsics and, maybe, a pose.

Intrinsics come from the render sidecar (IMG_NNNN.json) when there is one, else from EXIF
(a real camera's card), else from ``--camera camera.yaml``. Poses come only from the flight
log (``--flight flight.jsonl``: the pose the vehicle believed it had), never from the
sidecar's true pose, so a simulated flight is stitched exactly as a real one would be.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

from imaging.captures import flight_path_csv, logged_poses, read_jsonl
from imaging.exif import read_optics
from imaging.pinhole import CameraPose, Intrinsics
from mission.config import Camera
from mission.errors import InputError, UserError
from mission.path import read_path_csv

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff")
_INDEX = re.compile(r"(\d+)\D*$")


@dataclass(frozen=True, slots=True)
class Photo:
    """One photograph of the set."""

    path: Path
    index: int | None
    """Camera image index (sidecar, else the last number in the file name)."""
    intr: Intrinsics
    pose: CameraPose | None


def image_files(folder: Path) -> list[Path]:
    """The image files of a folder, sorted; InputError if there are none."""
    if not folder.is_dir():
        raise InputError(f"{folder}: not a directory")
    files = sorted(p for p in folder.iterdir()
                   if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InputError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)})")
    return files


def _intrinsics(path: Path, sidecar: dict | None, camera: Camera | None) -> Intrinsics:
    if sidecar is not None and isinstance(sidecar.get("camera"), dict):
        cam = sidecar["camera"]
        try:
            return Intrinsics(int(cam["width_px"]), int(cam["height_px"]),
                              float(cam["focal_px"]), float(cam["pixel_pitch_m"]))
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{path.with_suffix('.json')}: field 'camera' is incomplete "
                             "(width_px, height_px, focal_px, pixel_pitch_m)") from None
    try:
        optics = read_optics(path)
        return Intrinsics(optics.width_px, optics.height_px, optics.focal_px,
                          optics.pixel_pitch_m)
    except UserError:
        if camera is None:
            raise
        return Intrinsics.from_camera(camera)


def load_photos(folder: Path, flight_log: Path | None, camera: Camera | None) -> list[Photo]:
    """Every photograph in ``folder``, with intrinsics, and poses when a flight log is given."""
    poses: dict[int, CameraPose] = {}
    if flight_log is not None:
        records = read_jsonl(flight_log)
        try:
            mission = read_path_csv(flight_path_csv(records, flight_log))
        except UserError:
            mission = None  # the path is only needed for a planned pitch
        poses = logged_poses(records, flight_log, mission)
    photos = []
    for path in image_files(folder):
        side_path = path.with_suffix(".json")
        sidecar = None
        if side_path.is_file():
            try:
                sidecar = json.loads(side_path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as error:
                raise InputError(f"{side_path}: not JSON: {error}") from None
        index = sidecar.get("image_index") if isinstance(sidecar, dict) else None
        if not isinstance(index, int):
            match = _INDEX.search(path.stem)
            index = int(match.group(1)) if match else None
        intr = _intrinsics(path, sidecar if isinstance(sidecar, dict) else None, camera)
        photos.append(Photo(path, index, intr, poses.get(index) if index is not None else None))
    return photos
