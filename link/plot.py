"""``--plot``: flight.png, the planned path against the flown track.

Two views in the cloud frame (top: x-y, side: x-z), the planned rows as a line, the
track from telemetry, and each capture's planned pose (circle) and actual pose (cross)
with its position error in millimetres. Matplotlib's Agg backend: no display needed.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from link.results import FlightResult  # noqa: E402
from mission.path import MissionPath  # noqa: E402


def write_flight_plot(path: MissionPath, result: FlightResult, out: Path) -> Path:
    """Draw ``result`` over ``path`` into ``out`` (PNG); return ``out``."""
    fig, axes = plt.subplots(1, 2, figsize=(13, 6), constrained_layout=True)
    px = [r.x_m for r in path.rows]
    py = [r.y_m for r in path.rows]
    pz = [r.z_m for r in path.rows]
    tx = [p.x_m for p in result.track]
    ty = [p.y_m for p in result.track]
    tz = [p.z_m for p in result.track]
    for ax, (a, b, ta, tb, label) in zip(axes, (
            (px, py, tx, ty, ("x (m)", "y (m)", "top view")),
            (px, pz, tx, tz, ("x (m)", "z (m)", "side view"))), strict=True):
        ax.plot(a, b, "-", color="0.6", lw=1.2, label="planned path")
        if ta:
            ax.plot(ta, tb, "-", color="tab:blue", lw=0.8, label="flown (telemetry)")
        ax.set_xlabel(label[0])
        ax.set_ylabel(label[1])
        ax.set_title(label[2])
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, lw=0.3)
    top, side = axes
    for c in result.captures:
        top.plot(c.planned.x_m, c.planned.y_m, "o", mfc="none", color="tab:green", ms=8)
        side.plot(c.planned.x_m, c.planned.z_m, "o", mfc="none", color="tab:green", ms=8)
        # the camera's view direction in the top view
        top.arrow(c.planned.x_m, c.planned.y_m, 0.4 * math.cos(c.planned.yaw_rad),
                  0.4 * math.sin(c.planned.yaw_rad), width=0.01, color="tab:green")
        if c.actual is not None:
            top.plot(c.actual.x_m, c.actual.y_m, "x", color="tab:red", ms=7)
            side.plot(c.actual.x_m, c.actual.z_m, "x", color="tab:red", ms=7)
            err = c.position_error_m or 0.0
            yaw = math.degrees(c.yaw_error_rad or 0.0)
            side.annotate(f"{c.index + 1}: {err * 1000:.0f} mm, {yaw:.1f}°",
                          (c.planned.x_m, c.planned.z_m), textcoords="offset points",
                          xytext=(5, 6), fontsize=7)
    for m in result.missing:
        row = path.rows[m.row]
        top.plot(row.x_m, row.y_m, "s", mfc="none", color="tab:orange", ms=9)
        side.plot(row.x_m, row.z_m, "s", mfc="none", color="tab:orange", ms=9)
    top.plot([], [], "o", mfc="none", color="tab:green", label="planned capture")
    top.plot([], [], "x", color="tab:red", label="actual capture pose")
    if result.missing:
        top.plot([], [], "s", mfc="none", color="tab:orange", label="missing capture")
    top.legend(loc="best", fontsize=8)
    fig.suptitle(f"{Path(path.source).name}: {result.outcome.value}, "
                 f"{len(result.captures)}/{result.planned_captures - result.skipped_captures}"
                 f" captures ({result.autopilot})")
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
