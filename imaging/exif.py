"""JPEG with the EXIF a photogrammetry tool reads: focal length, sensor size, time.

The sensor size is given as EXIF does: FocalPlaneX/YResolution in pixels per centimetre
(unit 3). GPS tags are written only for a georeferenced site; the demo site is not (its
home latitude/longitude is a simulator setting, not a survey), so none are written.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from PIL import Image

from mission.errors import InputError

_EXIF_IFD = 0x8769
_MAKE, _MODEL, _SOFTWARE = 0x010F, 0x0110, 0x0131
_DATETIME_ORIGINAL, _SUBSEC_ORIGINAL, _OFFSET_ORIGINAL = 0x9003, 0x9291, 0x9011
_FNUMBER, _FOCAL_LENGTH, _FOCAL_35MM = 0x829D, 0x920A, 0xA405
_FP_XRES, _FP_YRES, _FP_UNIT = 0xA20E, 0xA20F, 0xA210
_PIXEL_X, _PIXEL_Y = 0xA002, 0xA003
_FULL_FRAME_DIAGONAL_MM = 43.27
JPEG_QUALITY = 92


@dataclass(frozen=True, slots=True)
class ExifOptics:
    """What EXIF says about the lens and sensor of one image."""

    focal_length_m: float
    pixel_pitch_m: float
    width_px: int
    height_px: int
    taken: datetime | None

    @property
    def focal_px(self) -> float:
        """Focal length in pixels."""
        return self.focal_length_m / self.pixel_pitch_m


def write_jpeg(path: Path, rgb: np.ndarray, focal_length_m: float, pixel_pitch_m: float,
               f_number: float, taken: datetime | None) -> None:
    """Write rgb (H, W, 3) uint8 as a JPEG with EXIF (time in UTC when given)."""
    h, w = rgb.shape[:2]
    exif = Image.Exif()
    exif[_MAKE] = "uav-capture"
    exif[_MODEL] = "simulated camera (camera.yaml)"
    exif[_SOFTWARE] = "render-images"
    sub = exif.get_ifd(_EXIF_IFD)
    sub[_FOCAL_LENGTH] = round(focal_length_m * 1000.0, 4)
    sub[_FNUMBER] = float(f_number)
    per_cm = 0.01 / pixel_pitch_m
    sub[_FP_XRES] = round(per_cm, 3)
    sub[_FP_YRES] = round(per_cm, 3)
    sub[_FP_UNIT] = 3
    sub[_PIXEL_X] = w
    sub[_PIXEL_Y] = h
    diagonal_mm = float(np.hypot(w, h)) * pixel_pitch_m * 1000.0
    sub[_FOCAL_35MM] = int(round(focal_length_m * 1000.0 * _FULL_FRAME_DIAGONAL_MM
                                 / diagonal_mm))
    if taken is not None:
        utc = taken.astimezone(UTC)
        sub[_DATETIME_ORIGINAL] = utc.strftime("%Y:%m:%d %H:%M:%S")
        sub[_SUBSEC_ORIGINAL] = f"{utc.microsecond // 1000:03d}"
        sub[_OFFSET_ORIGINAL] = "+00:00"
    Image.fromarray(rgb).save(path, "JPEG", quality=JPEG_QUALITY, exif=exif)


def read_optics(path: Path) -> ExifOptics:
    """Focal length and pixel pitch from a JPEG's EXIF; InputError if they are missing."""
    try:
        with Image.open(path) as image:
            w, h = image.size
            sub = image.getexif().get_ifd(_EXIF_IFD)
    except (OSError, ValueError) as error:
        raise InputError(f"{path}: not a readable image: {error}") from None
    focal, xres, unit = sub.get(_FOCAL_LENGTH), sub.get(_FP_XRES), sub.get(_FP_UNIT, 2)
    if not focal or not xres:
        raise InputError(f"{path}: EXIF lacks FocalLength or FocalPlaneXResolution (give "
                         "--camera camera.yaml)")
    unit_m = {2: 0.0254, 3: 0.01, 4: 0.001, 5: 1e-6}.get(int(unit))
    if unit_m is None:
        raise InputError(f"{path}: EXIF FocalPlaneResolutionUnit {unit} is not a length unit")
    taken = None
    if sub.get(_DATETIME_ORIGINAL):
        try:
            taken = datetime.strptime(str(sub[_DATETIME_ORIGINAL]), "%Y:%m:%d %H:%M:%S")
        except ValueError:
            taken = None
    return ExifOptics(float(focal) / 1000.0, unit_m / float(xres), w, h, taken)
