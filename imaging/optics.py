"""Lens blur from the depth of field: a thin lens focused at camera.yaml's focus distance.

The blur circle of a point at depth D is ``f^2 / (N (s - f)) * |D - s| / D`` on the sensor
(f focal length, N f-number, s focus distance). It is drawn as a Gaussian of sigma a
quarter of that diameter (the standard deviation of a uniform disc per axis), in steps of
``SIGMA_STEP_PX`` so an image needs only a few blurs.
"""

from __future__ import annotations

import cv2
import numpy as np

from mission.config import Camera

SIGMA_STEP_PX = 0.5
"""Blur levels are rounded to this; below half a step nothing is blurred."""


def blur_diameter_px(depth_m: np.ndarray, camera: Camera, pixel_pitch_m: float) -> np.ndarray:
    """Blur-circle diameter (same shape as depth_m) in pixels of pitch ``pixel_pitch_m``."""
    f, n, s = camera.focal_length_m, camera.f_number, camera.focus_distance_m
    with np.errstate(divide="ignore", invalid="ignore"):
        c = f * f / (n * (s - f)) * np.abs(depth_m - s) / depth_m
    return np.where(np.isfinite(c) & (depth_m > 0), c / pixel_pitch_m, 0.0)


def _level_bands(depth_m: np.ndarray, camera: Camera, pixel_pitch_m: float
                 ) -> list[tuple[int, np.ndarray]]:
    """(level, uint8 mask) of every non-empty blur level k >= 1 (sigma rounded to k steps).

    The blur grows monotonically with |D - s| / D on either side of the focus distance s,
    so each level is a band of depths: two range tests per level instead of the blur
    formula at every pixel (the same levels but on the rounding boundaries)."""
    f, n, s = camera.focal_length_m, camera.f_number, camera.focus_distance_m
    per_unit = f * f / (n * (s - f)) / pixel_pitch_m / 4.0 / SIGMA_STEP_PX
    # level >= k  <=>  |D - s| / D >= t_k
    d_min = float(depth_m.min()) if depth_m.size else s
    near_top = (int(np.round(blur_diameter_px(np.array([d_min]), camera, pixel_pitch_m)[0]
                             / 4.0 / SIGMA_STEP_PX)) if d_min > 0 else 0)
    far_top = int(np.round(per_unit))  # the far side tends to |D - s| / D = 1
    bands = []
    big = float(np.finfo(np.float32).max)
    for k in range(1, max(near_top, far_top) + 1):
        t_lo, t_hi = (k - 0.5) / per_unit, (k + 0.5) / per_unit
        near = cv2.inRange(depth_m, s / (1 + t_hi), s / (1 + t_lo))
        far = (cv2.inRange(depth_m, s / (1 - t_lo), s / (1 - t_hi) if t_hi < 1 else big)
               if t_lo < 1 else np.zeros_like(near))
        mask = cv2.bitwise_or(near, far)
        if cv2.countNonZero(mask):
            bands.append((k, mask))
    return bands


def apply_lens_blur(image: np.ndarray, depth_m: np.ndarray, camera: Camera,
                    pixel_pitch_m: float) -> tuple[np.ndarray, float]:
    """The image with depth-dependent blur, and the largest blur sigma used (px)."""
    out = image.copy()
    top = 0
    h, w = depth_m.shape
    for k, mask in _level_bands(depth_m.astype(np.float32, copy=False), camera,
                                pixel_pitch_m):
        c, r, cw, ch = cv2.boundingRect(mask)
        s = float(k * SIGMA_STEP_PX)
        # blur only the level's rectangle and the kernel's reach (OpenCV: radius 3 sigma),
        # so the pixels of the level get exactly what a whole-image blur gives them
        m = int(np.ceil(3 * s)) + 2
        y0, y1, x0, x1 = max(r - m, 0), min(r + ch + m, h), max(c - m, 0), min(c + cw + m, w)
        blurred = cv2.GaussianBlur(image[y0:y1, x0:x1], (0, 0), s)
        cv2.copyTo(blurred, mask[y0:y1, x0:x1], out[y0:y1, x0:x1])
        top = k
    return out, top * SIGMA_STEP_PX
