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
    for k in range(1, top + 1):
        mask = level == k
        if not mask.any():
            continue
        s = float(k * SIGMA_STEP_PX)
        blurred = cv2.GaussianBlur(image, (0, 0), s)
        out[mask] = blurred[mask]
    return out, top * SIGMA_STEP_PX
