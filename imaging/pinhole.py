"""The pinhole camera in the cloud frame: intrinsics, orientation, projection and rays.

Camera axes are OpenCV's: X right, Y down, Z along the view. The camera looks along yaw
(counter-clockwise from +x, as in path.csv) tilted up by pitch; it never rolls, so its X
axis stays horizontal. Pixel centres are at integer coordinates (OpenCV convention).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.config import Camera


@dataclass(frozen=True, slots=True)
class Intrinsics:
    """Image size and focal length in pixels; principal point at the image centre."""

    width_px: int
    height_px: int
    focal_px: float
    pixel_pitch_m: float
    """Width of one pixel on the sensor (EXIF needs the sensor size)."""

    @classmethod
    def from_camera(cls, camera: Camera) -> Intrinsics:
        """From camera.yaml (square pixels)."""
        return cls(camera.image_width_px, camera.image_height_px,
                   camera.focal_length_m / camera.pixel_pitch_m, camera.pixel_pitch_m)

    def scaled(self, factor: float) -> Intrinsics:
        """The same lens on a sensor with ``factor`` times as many pixels per side."""
        return Intrinsics(int(round(self.width_px * factor)), int(round(self.height_px * factor)),
                          self.focal_px * factor, self.pixel_pitch_m / factor)

    @property
    def matrix(self) -> np.ndarray:
        """K (3, 3)."""
        return np.array([[self.focal_px, 0.0, (self.width_px - 1) / 2],
                         [0.0, self.focal_px, (self.height_px - 1) / 2],
                         [0.0, 0.0, 1.0]])


@dataclass(frozen=True, slots=True)
class CameraPose:
    """Where the camera was: position (cloud frame, m), yaw and pitch (rad, pitch up > 0)."""

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    pitch_rad: float = 0.0

    @property
    def position(self) -> np.ndarray:
        """(3,) float, m."""
        return np.array([self.x_m, self.y_m, self.z_m])

    @property
    def rotation(self) -> np.ndarray:
        """R (3, 3): world (cloud frame) to camera; rows are the camera's X, Y, Z axes."""
        cy, sy = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        cp, sp = math.cos(self.pitch_rad), math.sin(self.pitch_rad)
        forward = np.array([cy * cp, sy * cp, sp])
        right = np.array([sy, -cy, 0.0])
        down = np.cross(forward, right)
        return np.vstack((right, down, forward))


def project(points: np.ndarray, pose: CameraPose, intr: Intrinsics) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """points (n, 3) m -> pixels (n, 2) float and depth along the view (n,) m (<= 0: behind)."""
    cam = (np.asarray(points, float) - pose.position) @ pose.rotation.T
    depth = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        pix = intr.focal_px * cam[:, :2] / depth[:, None]
    pix += ((intr.width_px - 1) / 2, (intr.height_px - 1) / 2)
    return pix, depth


def rays(pixels: np.ndarray, pose: CameraPose, intr: Intrinsics) -> np.ndarray:
    """pixels (..., 2) -> unit view rays (..., 3) in the cloud frame."""
    pixels = np.asarray(pixels, float)
    cam = np.empty(pixels.shape[:-1] + (3,))
    cam[..., 0] = (pixels[..., 0] - (intr.width_px - 1) / 2) / intr.focal_px
    cam[..., 1] = (pixels[..., 1] - (intr.height_px - 1) / 2) / intr.focal_px
    cam[..., 2] = 1.0
    world = cam @ pose.rotation
    return world / np.linalg.norm(world, axis=-1, keepdims=True)


@dataclass(frozen=True, slots=True)
class PlaneFrame:
    """A plane with an in-plane frame: point = origin + a * u + b * v (a, b in m)."""

    origin: tuple[float, float, float]
    u: tuple[float, float, float]
    v: tuple[float, float, float]

    @property
    def normal(self) -> np.ndarray:
        """Unit normal u x v."""
        n = np.cross(self.u, self.v)
        return n / np.linalg.norm(n)

    def to_world(self, ab: np.ndarray) -> np.ndarray:
        """ab (n, 2) m -> points (n, 3) m."""
        ab = np.asarray(ab, float)
        return np.asarray(self.origin) + ab[:, :1] * np.asarray(self.u) + ab[:, 1:] * self.v

    def to_plane(self, points: np.ndarray) -> np.ndarray:
        """points (n, 3) m -> in-plane coordinates (n, 2) m (orthogonal projection)."""
        d = np.asarray(points, float) - np.asarray(self.origin)
        return np.column_stack((d @ np.asarray(self.u), d @ np.asarray(self.v)))


def plane_to_image(plane: PlaneFrame, pose: CameraPose, intr: Intrinsics) -> np.ndarray:
    """The homography (3, 3) taking in-plane (a, b) m to image pixels."""
    r = pose.rotation
    t = -r @ pose.position
    cols = np.column_stack((r @ np.asarray(plane.u), r @ np.asarray(plane.v),
                            r @ np.asarray(plane.origin) + t))
    return intr.matrix @ cols
