"""stitch-mosaic: the orthographic mosaic of the plane of interest from a folder of photos."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from imaging.compose import SEAM_REDUCTION, Composite, Grid, compose, make_grid
from imaging.image_set import Photo, load_photos
from imaging.mosaic_file import FORMATS, LARGE_PX, file_name, write_mosaic
from imaging.plane_of_interest import PlanTarget, read_plan
from imaging.register import Registration, footprint, register, source_gsd
from mission.config import load_camera
from mission.errors import InputError, run_cli

PROG = "stitch-mosaic"
POSE_SIGMA_M = 0.01
"""Default uncertainty of a logged pose (m): RTK or vision class. Give --pose-sigma for a
noisier estimate (with a looser prior, weakly linked groups of photos drift; docs/mosaic.md)."""
MIN_HOLE_M2 = 1e-3
"""Uncovered patches smaller than this (3 cm x 3 cm) are not reported as holes."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="Build the orthographic mosaic of the plane of "
                "interest: initial placement from the logged poses and the plan's plane, "
                "refined by SIFT matches over all overlaps and one joint adjustment, seams "
                "blended by multi-band blending. Writes mosaic.png (a tiled TIFF, mosaic.tif, "
                f"above {LARGE_PX // 1_000_000} Mpx), mosaic.json and coverage.png into -o DIR. "
                "Without --flight or --plan: feature-only "
                "registration in the frame of one reference photo.",
                epilog="example: stitch-mosaic out/flight/images --plan out/plan/plan.json "
                "--flight out/flight/flight.jsonl -o out/mosaic")
    p.add_argument("images", type=Path, metavar="IMAGES_DIR")
    p.add_argument("--plan", type=Path, default=None, help="plan.json (plane, area, resolution)")
    p.add_argument("--flight", type=Path, default=None,
                   help="flight.jsonl (the pose logged at each capture)")
    p.add_argument("--camera", type=Path, default=None,
                   help="camera.yaml, for photos with neither a sidecar nor EXIF optics")
    p.add_argument("--gsd", type=float, default=None, metavar="M",
                   help="mosaic resolution, m/px (default: the plan's max_gsd_m)")
    p.add_argument("--pose-sigma", type=float, default=POSE_SIGMA_M, metavar="M",
                   help=f"uncertainty of a logged pose, m (default {POSE_SIGMA_M})")
    p.add_argument("--no-refine", action="store_true",
                   help="place the photos by their logged poses alone (for comparison)")
    p.add_argument("--format", choices=FORMATS, default="auto",
                   help="mosaic file: auto (PNG, or a tiled pyramidal TIFF above "
                   f"{LARGE_PX // 1_000_000} Mpx), png or tiff")
    p.add_argument("-o", "--out", type=Path, required=True, metavar="DIR")
    return p


def _stats(values: np.ndarray) -> dict:
    if len(values) == 0:
        return {"n": 0, "median": None, "p95": None, "max": None}
    return {"n": int(len(values)), "median": round(float(np.median(values)), 4),
            "p95": round(float(np.percentile(values, 95)), 4),
            "max": round(float(np.max(values)), 4)}


def _holes(comp: Composite, grid: Grid, target: PlanTarget | None) -> tuple[float, list]:
    """Share of the area to cover that some photo covers, and the uncovered patches."""
    r = SEAM_REDUCTION
    lh, lw = comp.count.shape
    need = np.zeros((lh, lw), np.uint8)
    inv = np.linalg.inv(grid.to_pixel)
    if target is not None and target.tiles_m:
        for a0, b0, a1, b1 in target.tiles_m:
            corners = np.array([[a0, b0], [a1, b0], [a1, b1], [a0, b1]])
            q = np.column_stack((corners, np.ones(4))) @ grid.to_pixel.T
            low = (q[:, :2] + 0.5) / r - 0.5
            cv2.fillConvexPoly(need, np.round(low * 16).astype(np.int32), 1, cv2.LINE_8, 4)
    else:
        need[:] = 1
    missing = (need > 0) & (comp.count == 0)
    share = 1.0 - missing.sum() / max(int(need.sum()), 1)
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(missing.astype(np.uint8))
    cell_area = (grid.resolution * r) ** 2
    holes = []
    for k in range(1, n):
        area = float(stats[k, cv2.CC_STAT_AREA]) * cell_area
        if area < MIN_HOLE_M2:
            continue
        x, y, w, h = stats[k, :4]
        box = np.array([[x, y], [x + w, y + h]], float) * r - 0.5
        ab = np.column_stack((box, np.ones(2))) @ inv.T
        c = (np.array([[*centroids[k] * r + (r - 1) / 2, 1.0]]) @ inv.T)[0]
        holes.append({"area": round(area, 5), "centre_plane": [round(c[0], 4), round(c[1], 4)],
                      "bbox_plane": [round(float(ab[:, 0].min()), 4),
                                     round(float(ab[:, 1].min()), 4),
                                     round(float(ab[:, 0].max()), 4),
                                     round(float(ab[:, 1].max()), 4)]})
    return float(share), holes


def _coverage_png(comp: Composite, path: Path, target_mask_note: str) -> None:
    count = comp.count
    scaled = np.clip(count.astype(np.float32) * (255.0 / max(int(count.max()), 4)), 0, 255)
    colour = cv2.applyColorMap(scaled.astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    colour[count == 0] = (40, 40, 200)  # BGR red: nothing covers it
    cv2.putText(colour, f"photos per point (max {int(count.max())}); red: none. "
                f"{target_mask_note}", (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                (255, 255, 255), 1, cv2.LINE_AA)
    cv2.imwrite(str(path), colour)


def _report(photos: list[Photo], reg: Registration, grid: Grid, target: PlanTarget | None,
            comp: Composite, times: dict, image_file: str) -> dict:
    scale = 1.0 / grid.resolution  # plane units -> mosaic px
    pairs = []
    for m, before, after in zip(reg.matches, reg.adjusted.residual_before,
                                reg.adjusted.residual_after, strict=True):
        pairs.append({"images": [photos[reg.used[m.i]].path.name,
                                 photos[reg.used[m.j]].path.name],
                      "inliers": int(len(m.points_i)), "candidates": m.candidates,
                      "before_px": _stats(before * scale), "after_px": _stats(after * scale)})
    all_before = np.concatenate(reg.adjusted.residual_before) if reg.matches else np.zeros(0)
    all_after = np.concatenate(reg.adjusted.residual_after) if reg.matches else np.zeros(0)
    share, holes = _holes(comp, grid, target)
    gsd = source_gsd(reg, photos)
    plane = None
    if target is not None and reg.mode != "features only":
        plane = {"origin_m": list(target.plane.origin), "u": list(target.plane.u),
                 "v": list(target.plane.v),
                 "note": "plane point = origin + a u + b v; (a, b) in m"}
        for h in holes:
            h["centre_cloud_m"] = [round(float(x), 4) for x in
                                   target.plane.to_world(np.array([h["centre_plane"]]))[0]]
    return {
        "mode": reg.mode,
        "note": ("initial placement from the logged poses (flight.jsonl) on the plan's plane, "
                 "refined by SIFT matches and a joint adjustment"
                 if reg.mode == "poses+features" else
                 "placed by the logged poses alone (--no-refine)" if reg.mode == "poses only"
                 else
                 "feature-only registration (no poses or no plane): the mosaic is in the "
                 "frame of the reference photo; its scale on the object is unknown"),
        "image_file": image_file,
        "plane": plane,
        "plane_units": reg.plane_units,
        "plane_to_pixel": grid.to_pixel.round(9).tolist(),
        "pixel_to_plane": np.linalg.inv(grid.to_pixel).round(9).tolist(),
        "size_px": [grid.width_px, grid.height_px],
        "resolution_per_px": grid.resolution,
        "required_resolution_m_per_px": target.required_gsd_m if target else None,
        "source_resolution_per_px": {"median": float(np.median(gsd)), "max": float(np.max(gsd))},
        "images_used": [{"file": photos[k].path.name, "index": photos[k].index,
                         "placed_by": reg.how[k],
                         "logged_pose": photos[k].pose is not None,
                         "footprint_plane": footprint(reg.maps[k], photos[k]).round(4).tolist()}
                        for k in reg.used],
        "images_rejected": [{"file": photos[k].path.name, "reason": why}
                            for k, why in sorted(reg.rejected.items())],
        "residuals_px": {"before_adjustment": _stats(all_before * scale),
                         "after_adjustment": _stats(all_after * scale), "pairs": pairs},
        "coverage": {"share_of_area_to_cover": round(share, 6),
                     "area_to_cover": "the plan's cell tiles" if target and target.tiles_m
                     else "the whole mosaic extent",
                     "holes": holes},
        "times_s": {k: round(v, 3) for k, v in times.items()},
    }


def stitch(images: Path, plan: Path | None, flight: Path | None, camera: Path | None,
           gsd: float | None, pose_sigma_m: float, out: Path, refine: bool = True,
           fmt: str = "auto") -> dict:
    """Build and write the mosaic (``fmt``: auto, png or tiff); returns what mosaic.json
    holds."""
    times = {}
    t0 = time.perf_counter()
    cam = load_camera(camera) if camera is not None else None
    photos = load_photos(images, flight, cam)
    target = read_plan(plan) if plan is not None else None
    times["load"] = time.perf_counter() - t0
    t = time.perf_counter()
    reg = register(photos, target.plane if target else None,
                   target.extent_m if target else None, pose_sigma_m, refine=refine)
    times["register"] = time.perf_counter() - t
    t = time.perf_counter()
    if reg.mode != "features only":
        grid = make_grid(target.extent_m, gsd or target.required_gsd_m, flip_v=True)
    else:
        prints = np.vstack([footprint(reg.maps[k], photos[k]) for k in reg.used])
        lo, hi = prints.min(axis=0), prints.max(axis=0)
        grid = make_grid((lo[0], lo[1], hi[0], hi[1]), 1.0, flip_v=False)
    comp = compose(photos, reg, grid)
    times["compose"] = time.perf_counter() - t
    t = time.perf_counter()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        image_file = file_name(grid.width_px, grid.height_px, fmt)
        in_metres = reg.mode != "features only"
        write_mosaic(tmp / image_file, comp.image,
                     np.linalg.inv(grid.to_pixel) if in_metres else None)
        _coverage_png(comp, tmp / "coverage.png",
                      "area to cover: plan cells" if target else "")
        times["write"] = time.perf_counter() - t
        times["total"] = time.perf_counter() - t0
        report = _report(photos, reg, grid, target, comp, times, image_file)
        (tmp / "mosaic.json").write_text(json.dumps(report, indent=1) + "\n")
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return report


def _main(argv: Sequence[str] | None) -> int:
    args = _parser().parse_args(argv)
    if args.gsd is not None and not 1e-5 <= args.gsd <= 1.0:
        raise InputError(f"--gsd {args.gsd}: must be between 1e-5 and 1 m/px")
    report = stitch(args.images, args.plan, args.flight, args.camera, args.gsd,
                    args.pose_sigma, args.out, refine=not args.no_refine, fmt=args.format)
    res = report["residuals_px"]["after_adjustment"]
    print(f"{PROG}: {len(report['images_used'])} photos used, "
          f"{len(report['images_rejected'])} rejected ({report['mode']}); "
          f"{report['image_file']} {report['size_px'][0]} x {report['size_px'][1]} px; "
          "match residual median "
          f"{res['median']} px; coverage {100 * report['coverage']['share_of_area_to_cover']:.2f} %"
          f", {len(report['coverage']['holes'])} holes; {report['times_s']['total']:.1f} s "
          f"-> {args.out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``stitch-mosaic``."""
    return run_cli(PROG, _main, argv)


if __name__ == "__main__":
    sys.exit(main())
