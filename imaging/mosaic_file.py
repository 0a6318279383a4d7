"""The mosaic's raster file: a PNG, or a tiled, pyramidal TIFF when the mosaic is large.

A PNG must be decoded whole by any viewer: 55 Mpx (the demo) is 165 MB in memory, fine;
a mosaic of several hundred Mpx is not. Above LARGE_PX the mosaic is written as a tiled
TIFF (BigTIFF beyond 4 GB), with reduced-resolution pages (halving until one tile holds
the picture) so a viewer opens the overview and reads the tiles it shows. The TIFF also
carries the pixel-to-plane transform (GeoTIFF ModelTransformationTag, user-defined model:
plane coordinates a, b in metres), the same one mosaic.json gives.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import tifffile

from mission.errors import InputError

LARGE_PX = 100_000_000
"""Mosaics of more pixels than this (300 MB of RGB decoded) are written as a tiled TIFF."""
TILE_PX = 512
PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY,
              cv2.IMWRITE_PNG_STRATEGY_RLE]
if hasattr(cv2, "IMWRITE_PNG_FILTER"):  # newer OpenCV only; older ones let libpng choose
    PNG_PARAMS += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_PAETH]
"""Fastest deflate level; one fixed filter (Paeth) instead of libpng's per-row trial of all
five: 40 % less CPU for the demo's 55 Mpx at the same size (15 MB)."""
FORMATS = ("auto", "png", "tiff")
_BIGTIFF_BYTES = 2**32 - 2**25
"""Uncompressed size beyond which the file is BigTIFF (classic TIFF offsets are 32-bit;
kept clear of the limit for the overview pages and tags)."""
_MODEL_TRANSFORMATION = 34264
_GEO_KEYS = 34735
_USER_DEFINED = 32767


def file_name(width_px: int, height_px: int, fmt: str = "auto") -> str:
    """mosaic.png or mosaic.tif for a mosaic of this size and ``fmt`` (auto, png, tiff)."""
    if fmt not in FORMATS:
        raise ValueError(f"format {fmt!r}: one of {FORMATS}")
    tiff = fmt == "tiff" or (fmt == "auto" and width_px * height_px > LARGE_PX)
    return "mosaic.tif" if tiff else "mosaic.png"


def _model_transformation(pixel_to_plane: np.ndarray) -> tuple[float, ...]:
    """GeoTIFF's 4 x 4 raster -> model matrix (row major). Raster space is PixelIsArea:
    pixel (col, row) spans [col, col + 1), so its centre, where pixel_to_plane maps
    (col, row), is raster (col + 0.5, row + 0.5)."""
    m = pixel_to_plane @ np.array([[1.0, 0, -0.5], [0, 1.0, -0.5], [0, 0, 1.0]])
    out = np.zeros((4, 4))
    out[:2, :2], out[:2, 3] = m[:2, :2], m[:2, 2]
    out[2, 2] = out[3, 3] = 1.0
    return tuple(float(x) for x in out.ravel())


def _geo_tags(pixel_to_plane: np.ndarray) -> list[tuple]:
    """ModelTransformation and a GeoKeyDirectory: user-defined model, PixelIsArea, metres."""
    keys = (1, 1, 0, 3,  # version 1.1.0, 3 keys
            1024, 0, 1, _USER_DEFINED,  # GTModelTypeGeoKey: user-defined
            1025, 0, 1, 1,  # GTRasterTypeGeoKey: RasterPixelIsArea
            3076, 0, 1, 9001)  # ProjLinearUnitsGeoKey: metre
    return [(_MODEL_TRANSFORMATION, 12, 16, _model_transformation(pixel_to_plane), True),
            (_GEO_KEYS, 3, len(keys), keys, True)]


def write_tiff(path: Path, bgr: np.ndarray, pixel_to_plane: np.ndarray | None) -> None:
    """Tiled, deflate-compressed RGB TIFF with its overview pages; the plane transform
    (metres) in GeoTIFF tags when ``pixel_to_plane`` is given."""
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    options = {"tile": (TILE_PX, TILE_PX), "photometric": "rgb", "compression": "zlib",
               "compressionargs": {"level": 1}, "predictor": True, "maxworkers": 2,
               "metadata": None}
    with tifffile.TiffWriter(path, bigtiff=rgb.nbytes > _BIGTIFF_BYTES) as tif:
        tif.write(rgb, extratags=_geo_tags(pixel_to_plane) if pixel_to_plane is not None
                  else (), software="uav-capture stitch-mosaic", **options)
        level = rgb
        while max(level.shape[:2]) > TILE_PX:
            level = cv2.resize(level, ((level.shape[1] + 1) // 2, (level.shape[0] + 1) // 2),
                               interpolation=cv2.INTER_AREA)
            tif.write(level, subfiletype=1, **options)


def write_mosaic(path: Path, bgr: np.ndarray, pixel_to_plane: np.ndarray | None) -> None:
    """Write the mosaic as its name says (.png or .tif)."""
    if path.suffix == ".tif":
        write_tiff(path, bgr, pixel_to_plane)
    elif not cv2.imwrite(str(path), bgr, PNG_PARAMS):
        raise OSError(f"{path}: could not be written")


def read_mosaic(path: Path) -> np.ndarray:
    """A written mosaic (PNG or the TIFF's full-resolution page) as (H, W, 3) uint8 BGR."""
    if path.suffix == ".tif":
        return cv2.cvtColor(tifffile.imread(path, key=0), cv2.COLOR_RGB2BGR)
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InputError(f"{path}: cannot be read as an image")
    return bgr
