"""plan.png: the plan from two views (matplotlib, Agg; nothing is shown on screen).

Left: the wall seen from its free side, in plane coordinates (u to the right, v up):
plane points, cells, the actual image footprints, the camera positions and the path.
Right: from above (x, y): obstacles, plane points, poses with their view direction,
the path and the start.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon, Rectangle  # noqa: E402

from planner.pipeline import Plan  # noqa: E402


def plot_plan(plan: Plan, points_m: np.ndarray, out_png: Path,
              footprints_uv_m: np.ndarray | None = None, max_points: int = 60_000,
              seed: int = 0) -> None:
    """Write the two-view figure of ``plan`` to ``out_png``."""
    rng = np.random.default_rng(seed)
    plane = plan.plane
    inlier = np.zeros(len(points_m), dtype=bool)
    inlier[plan.plane.inlier_index] = True
    pick = rng.choice(len(points_m), size=min(len(points_m), max_points), replace=False)
    obstacles = points_m[pick[~inlier[pick]]]
    wall = points_m[pick[inlier[pick]]]
    wall_uv = plane.to_plane(wall)[:, :2]
    poses = plan.poses.poses
    fp = plan.path
    fig, (front, top) = plt.subplots(1, 2, figsize=(16, 8))
    # the front view: u grows to a viewer's right when facing the wall from its free side
    front.scatter(-0 + wall_uv[:, 0], wall_uv[:, 1], s=0.3, c="#c0392b", alpha=0.4,
                  label="plane points")
    for c, h in zip(plan.cells.centre_uv_m, plan.cells.half_m, strict=True):
        front.add_patch(Rectangle(c - h, 2 * h[0], 2 * h[1], fill=False, ec="black", lw=0.8))
    if footprints_uv_m is not None:
        for f in footprints_uv_m:
            if np.isfinite(f).all():
                front.add_patch(Rectangle((f[0], f[1]), f[2] - f[0], f[3] - f[1], fill=False,
                                          ec="#2980b9", lw=0.5, ls="--"))
    for r in plan.poses.rejected:  # what stays without a view, in red
        if r.polygon_uv_m:
            front.add_patch(Polygon(np.array(r.polygon_uv_m), closed=True, fc="#e74c3c",
                                    ec="#c0392b", alpha=0.5, lw=1.2, zorder=4))
    cam_uv = plane.to_plane(poses.position_m)[:, :2]
    front.scatter(cam_uv[:, 0], cam_uv[:, 1], s=25, c="#8e44ad", zorder=3, label="cameras")
    for i, (u, v) in enumerate(cam_uv):
        front.annotate(str(i), (u, v), fontsize=7, xytext=(3, 3), textcoords="offset points")
    path_uv = plane.to_plane(fp.waypoints_m)[:, :2]
    front.plot(path_uv[:, 0], path_uv[:, 1], c="#27ae60", lw=1.0, label="path")
    front.set_title("wall from its free side (plane u, v; black: cells, blue: actual "
                    "image footprints, red: left without a view)")
    front.set_xlabel("u along the wall (m)")
    front.set_ylabel("v up the wall (m)")
    front.set_aspect("equal")
    front.legend(loc="upper right", fontsize=8)
    # the top view
    top.scatter(obstacles[:, 0], obstacles[:, 1], s=0.2, c="#3498db", alpha=0.3,
                label="obstacles")
    top.scatter(wall[:, 0], wall[:, 1], s=0.5, c="#c0392b", label="plane points")
    top.plot(fp.waypoints_m[:, 0], fp.waypoints_m[:, 1], c="#27ae60", lw=1.0, label="path")
    top.scatter(poses.position_m[:, 0], poses.position_m[:, 1], s=25, c="#8e44ad", zorder=3,
                label="cameras")
    arrow = 0.6 * float(np.median(poses.distance_m)) / 4 if len(poses) else 0.5
    top.quiver(poses.position_m[:, 0], poses.position_m[:, 1], np.cos(poses.yaw_rad) * arrow,
               np.sin(poses.yaw_rad) * arrow, angles="xy", scale_units="xy", scale=1,
               color="#8e44ad", width=0.003)
    start = fp.waypoints_m[0]
    top.scatter([start[0]], [start[1]], marker="*", s=200, c="gold", ec="black", zorder=4,
                label="start/home")
    lo, hi = plan.flight_min_m, plan.flight_max_m
    top.add_patch(Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False,
                            ec="gray", ls=":", label="flight volume"))
    top.set_title("from above (x, y)")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_aspect("equal")
    top.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    # tight_layout leaves a placeholder layout engine, for which savefig lays the whole
    # figure out once more before drawing it (a third of the plot's time): drop it
    fig.set_layout_engine(None)
    # zlib level 3 instead of PIL's 6: the same pixels, 7 % larger, half the encoding time
    fig.savefig(out_png, dpi=110, pil_kwargs={"compress_level": 3})
    plt.close(fig)
