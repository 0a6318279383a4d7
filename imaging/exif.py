"""JPEG with the EXIF a photogrammetry tool reads: focal length, sensor size, time, GPS.

The sensor size is given as EXIF does: FocalPlaneX/YResolution in pixels per centimetre
(unit 3). GPS tags are written only for a georeferenced site (the mission file's
``georef``, docs/frames.md): GPSLatitude/GPSLongitude as degrees, minutes and seconds
(seconds to 1e-4 ", 3 mm), GPSAltitude in the georef's datum, GPSImgDirection (true
bearing of the view), GPSMapDatum WGS-84. GPSAltitudeRef is 0/1 (above/below sea level)
for AMSL heights and, for ellipsoidal ones, 2/3 (EXIF 3.0: above/below the ellipsoid),
since no geoid grid is at hand to convert them.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from PIL import Image
from PIL.TiffImagePlugin import IFDRational

from mission.errors import InputError

_EXIF_IFD = 0x8769
_MAKE, _MODEL, _SOFTWARE = 0x010F, 0x0110, 0x0131
_DATETIME_ORIGINAL, _SUBSEC_ORIGINAL, _OFFSET_ORIGINAL = 0x9003, 0x9291, 0x9011
_FNUMBER, _FOCAL_LENGTH, _FOCAL_35MM = 0x829D, 0x920A, 0xA405
_FP_XRES, _FP_YRES, _FP_UNIT = 0xA20E, 0xA20F, 0xA210
_PIXEL_X, _PIXEL_Y = 0xA002, 0xA003
_FULL_FRAME_DIAGONAL_MM = 43.27
JPEG_QUALITY = 92
_GPS_IFD = 0x8825
_GPS_VERSION, _GPS_LAT_REF, _GPS_LAT, _GPS_LON_REF, _GPS_LON = 0, 1, 2, 3, 4
_GPS_ALT_REF, _GPS_ALT, _GPS_DIR_REF, _GPS_DIR, _GPS_DATUM = 5, 6, 16, 17, 18
_SECONDS_DENOMINATOR = 10_000  # 1e-4 arc second = 3 mm
_ALTITUDE_DENOMINATOR = 1000  # mm


@dataclass(frozen=True, slots=True)
class GpsPosition:
    """Where a photograph was taken on the Earth: ``lla`` is (lat, lon in degrees as
    WGS-84 and EXIF give them, altitude m); the altitude is above the ellipsoid when
    ``ellipsoidal``, else above mean sea level; ``bearing_rad`` is the true bearing of
    the view (clockwise from north)."""

    lla: tuple[float, float, float]
    ellipsoidal: bool
    bearing_rad: float


def _dms(value_deg: float) -> tuple[IFDRational, IFDRational, IFDRational]:
    seconds = round(abs(value_deg) * 3600.0 * _SECONDS_DENOMINATOR)
    whole_deg, rest = divmod(seconds, 3600 * _SECONDS_DENOMINATOR)
    minutes, rest = divmod(rest, 60 * _SECONDS_DENOMINATOR)
    return (IFDRational(whole_deg, 1), IFDRational(minutes, 1),
            IFDRational(rest, _SECONDS_DENOMINATOR))


def _gps_ifd(exif: Image.Exif, gps: GpsPosition) -> None:
    lat, lon, alt = gps.lla
    ifd = exif.get_ifd(_GPS_IFD)
    ifd[_GPS_VERSION] = b"\x02\x03\x00\x00"
    ifd[_GPS_LAT_REF] = "N" if lat >= 0 else "S"
    ifd[_GPS_LAT] = _dms(lat)
    ifd[_GPS_LON_REF] = "E" if lon >= 0 else "W"
    ifd[_GPS_LON] = _dms(lon)
    ifd[_GPS_ALT_REF] = (2 if gps.ellipsoidal else 0) + (1 if alt < 0 else 0)
    ifd[_GPS_ALT] = IFDRational(round(abs(alt) * _ALTITUDE_DENOMINATOR), _ALTITUDE_DENOMINATOR)
    ifd[_GPS_DIR_REF] = "T"
    bearing = float(np.degrees(gps.bearing_rad)) % 360.0
    ifd[_GPS_DIR] = IFDRational(round(bearing * 100) % 36000, 100)
    ifd[_GPS_DATUM] = "WGS-84"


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
               f_number: float, taken: datetime | None, gps: GpsPosition | None = None
               ) -> None:
    """Write rgb (H, W, 3) uint8 as a JPEG with EXIF (time in UTC and GPS when given)."""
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
    if gps is not None:
        _gps_ifd(exif, gps)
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


def read_gps(path: Path) -> GpsPosition | None:
    """The GPS tags of a JPEG (as ``write_jpeg`` writes them); None if it has none."""
    try:
        with Image.open(path) as image:
            ifd = image.getexif().get_ifd(_GPS_IFD)
    except (OSError, ValueError) as error:
        raise InputError(f"{path}: not a readable image: {error}") from None
    if _GPS_LAT not in ifd or _GPS_LON not in ifd:
        return None

    def degrees(dms: tuple, negative: bool) -> float:
        value = float(dms[0]) + float(dms[1]) / 60.0 + float(dms[2]) / 3600.0
        return -value if negative else value

    lat = degrees(ifd[_GPS_LAT], ifd.get(_GPS_LAT_REF) == "S")
    lon = degrees(ifd[_GPS_LON], ifd.get(_GPS_LON_REF) == "W")
    ref = ifd.get(_GPS_ALT_REF, 0)
    ref = ref[0] if isinstance(ref, bytes) else int(ref)  # a BYTE tag reads as bytes
    alt = float(ifd.get(_GPS_ALT, 0.0)) * (-1.0 if ref % 2 else 1.0)
    bearing = float(np.radians(float(ifd.get(_GPS_DIR, 0.0))))
    return GpsPosition((lat, lon, alt), ellipsoidal=ref >= 2, bearing_rad=bearing)
