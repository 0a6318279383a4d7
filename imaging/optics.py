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


def apply_lens_blur(image: np.ndarray, depth_m: np.ndarray, camera: Camera,
                    pixel_pitch_m: float) -> tuple[np.ndarray, float]:
    """The image with depth-dependent blur, and the largest blur sigma used (px)."""
    sigma = blur_diameter_px(depth_m.astype(np.float32), camera, pixel_pitch_m) / 4.0
    level = np.round(sigma / SIGMA_STEP_PX).astype(np.int32)
    out = image.copy()
    top = int(level.max()) if level.size else 0
    h, w = level.shape
    for k in range(1, top + 1):
        mask = (level == k).astype(np.uint8)
        c, r, cw, ch = cv2.boundingRect(mask)
        if cw == 0 or ch == 0:
            continue
        s = float(k * SIGMA_STEP_PX)
        # blur only the level's rectangle and the kernel's reach (OpenCV: radius 3 sigma),
        # so the pixels of the level get exactly what a whole-image blur gives them
        m = int(np.ceil(3 * s)) + 2
        y0, y1, x0, x1 = max(r - m, 0), min(r + ch + m, h), max(c - m, 0), min(c + cw + m, w)
        blurred = cv2.GaussianBlur(image[y0:y1, x0:x1], (0, 0), s)
        sel = mask[y0:y1, x0:x1].astype(bool)
        out[y0:y1, x0:x1][sel] = blurred[sel]
    return out, top * SIGMA_STEP_PX
