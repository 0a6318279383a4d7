"""Per-axis capture margins: how far each way a photograph's pose may be off.

A capture's scalar ``tolerance_m`` (path.csv) is a sphere: the smallest of the margins
it stands for. The error that breaks the plan is not the same each way: a shift of the
camera along image x (along the wall) spends the cell's horizontal image margin, a
shift along image y its vertical one (the two differ: a 4:3 image, a cell cut for its
overlaps), a shift toward the wall shrinks the footprint and spends ``tan(fov / 2)``
of both per metre, a shift away coarsens the resolution and leaves the depth of field,
and any shift spends clearance. The planner writes four margins per capture
(``CaptureMargins``, path.csv ``margin_along_m``, ``margin_up_m``, ``margin_depth_m``,
``margin_clear_m``) and the flight client judges the error's components in the
camera's axes (``mission.frames.view_offset``) against them::

    use = max((|right| + m) / along + (|forward| + m) / depth,
              (|up| + m) / up_m + (|forward| + m) / depth,
              (|offset| + m) / clear)

``m`` is the motion during the trigger latency (direction unknown: added to every
component). ``use`` <= 1 keeps the plan: the depth term stands for the footprint's
shrinking with ``depth`` <= ``along / tan(hfov / 2)`` and ``up / tan(vfov / 2)`` (so
``|right| + tan(hfov / 2) |forward| <= along``, the image-margin test per corner made
linear), and for the resolution and focus margins a shift away spends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mission.frames import ViewOffset

COLUMNS = ("margin_along_m", "margin_up_m", "margin_depth_m", "margin_clear_m")
"""path.csv's optional margin columns, in ``CaptureMargins`` field order."""


@dataclass(frozen=True, slots=True)
class CaptureMargins:
    """The margins of one capture (m, each > 0; see the module docstring)."""

    along_m: float  # image x: the cell's horizontal image margin
    up_m: float  # image y: its vertical one
    depth_m: float  # optical axis, either way: footprint, resolution, focus
    clear_m: float  # any direction: the clearance the pose may spend

    def use(self, offset: ViewOffset, motion_m: float = 0.0) -> float:
        """The share of the margins a photograph taken at ``offset`` (moving up to
        ``motion_m`` more before the exposure) spends; above 1 it breaks the plan."""
        depth = (abs(offset.forward_m) + motion_m) / self.depth_m
        across = (abs(offset.right_m) + motion_m) / self.along_m + depth
        up = (abs(offset.up_m) + motion_m) / self.up_m + depth
        distance = math.sqrt(offset.right_m ** 2 + offset.up_m ** 2 + offset.forward_m ** 2)
        return max(across, up, (distance + motion_m) / self.clear_m)

    def radius_m(self) -> float:
        """The largest error that is within the margins in every direction (the radius
        of the ball inside the region ``use`` <= 1)."""
        return min(self.clear_m, _plane_distance(self.along_m, self.depth_m),
                   _plane_distance(self.up_m, self.depth_m))

    def worst_use(self, error_m: float) -> float:
        """The share of the margins a still photograph ``error_m`` off spends when the
        error points the worst way: ``error_m / radius_m()``, above 1 a plan-breaker.

        Why that is exact: without motion ``use`` is positively homogeneous
        (``use(k o) = k use(o)`` for k >= 0), so its largest value over offsets of
        length ``error_m`` is ``error_m`` times its largest over unit offsets; there each
        term peaks by Cauchy-Schwarz, ``max |r| / along + |f| / depth`` over
        ``r^2 + f^2 <= 1`` is ``hypot(1 / along, 1 / depth)`` (the direction
        ``(1 / along, 1 / depth)``, mostly along the smaller margin), the clearance term
        at ``1 / clear``, and the largest of the three is ``1 / radius_m()``.
        """
        return error_m / self.radius_m()

    def tightest(self) -> str:
        """Which margins set ``radius_m``, in their own terms (for a one-line warning):
        "up 0.154 m with depth 0.764 m, 0.151 m in the worst direction" (a shift up and
        toward the wall together), "along ... with depth ..." or "clearance 0.202 m"."""
        up = _plane_distance(self.up_m, self.depth_m)
        along = _plane_distance(self.along_m, self.depth_m)
        if self.clear_m <= min(up, along):
            return f"clearance {self.clear_m:.3f} m"
        name, margin, radius = ("up", self.up_m, up) if up <= along else ("along",
                                                                            self.along_m, along)
        return (f"{name} {margin:.3f} m with depth {self.depth_m:.3f} m, {radius:.3f} m in "
                "the worst direction")

    def values(self) -> tuple[float, float, float, float]:
        """The margins in ``COLUMNS`` order."""
        return (self.along_m, self.up_m, self.depth_m, self.clear_m)


def _plane_distance(a_m: float, b_m: float) -> float:
    """Distance from the origin to the line x / a + y / b = 1."""
    return 1.0 / math.hypot(1.0 / a_m, 1.0 / b_m)
