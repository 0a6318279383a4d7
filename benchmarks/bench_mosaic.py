"""Benchmark of stitch-mosaic on the demo flight, beside OpenCV's automatic stitcher.

Stitches the rendered photographs of a demo dry run (default out/flight, as `make demo`
leaves it; the plan in out/plan) three ways and measures each against the scene's true
texture (imaging/truth.py): ours (poses + features + joint adjustment), ours from the
logged poses alone (--no-refine), and cv2.Stitcher in SCANS mode (the thesis's approach).
The automatic stitcher gets the same photographs at a quarter of their size (at full size
it needs many GB and minutes); its panorama has no plane frame, so it is carried onto the
truth grid by the best homography fitted by SIFT between panorama and truth, which
favours it (the error reported is what is left after that best global fit).
Errors are in mm on the glass, so both are comparable whatever their pixel size.

    python benchmarks/bench_mosaic.py [--flight out/flight] [--plan out/plan/plan.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from imaging.church_render import load_church  # noqa: E402
from imaging.compose import make_grid  # noqa: E402
from imaging.plane_of_interest import read_plan  # noqa: E402
from imaging.stitch_cli import stitch  # noqa: E402
from imaging.truth import evaluate, evaluate_dir, window_truths  # noqa: E402

COARSE_M = 0.003
"""Truth grid for the automatic stitcher (its input is a quarter of the photos' size)."""


def _ours(images: Path, plan: Path, flight: Path, scene: Path, refine: bool) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "mosaic"
        t, cpu = time.perf_counter(), time.process_time()
        report = stitch(images, plan, flight, None, None, 0.01, out, refine=refine)
        wall, cpu = time.perf_counter() - t, time.process_time() - cpu
        truth = evaluate_dir(out, scene)
    gsd = report["resolution_per_px"] * 1000
    return {"used": len(report["images_used"]), "of": len(report["images_used"])
            + len(report["images_rejected"]), "time_s": wall, "cpu_s": cpu,
            "times": report["times_s"],
            "median_mm": truth["error_px"]["median"] * gsd,
            "max_mm": truth["error_px"]["max"] * gsd, "ssim": truth["ssim"],
            "coverage": truth["glass_coverage"], "note": report["mode"]}


def _truth_canvas(scene: Path, plan: Path) -> tuple[np.ndarray, object, np.ndarray]:
    target = read_plan(plan)
    grid = make_grid(target.extent_m, COARSE_M, flip_v=True)
    canvas = np.zeros((grid.height_px, grid.width_px, 3), np.uint8)
    model = load_church(scene)
    for wt in window_truths(model, target.plane, grid.to_pixel,
                            (grid.width_px, grid.height_px)):
        x0, y0, w, h = wt.rect
        canvas[y0:y0 + h, x0:x0 + w][wt.glass] = wt.image[wt.glass]
    return canvas, model, target, grid


def _opencv(images: Path, scene: Path, plan: Path) -> dict:
    files = sorted(images.glob("IMG_*.jpg"))
    photos = [cv2.imread(str(f), cv2.IMREAD_REDUCED_COLOR_4) for f in files]
    stitcher = cv2.Stitcher.create(cv2.Stitcher_SCANS)
    t = time.perf_counter()
    status, pano = stitcher.stitch(photos)
    wall = time.perf_counter() - t
    names = {0: "OK", 1: "ERR_NEED_MORE_IMGS", 2: "ERR_HOMOGRAPHY_EST_FAIL",
             3: "ERR_CAMERA_PARAMS_ADJUST_FAIL"}
    result = {"used": 0, "of": len(files), "time_s": wall, "median_mm": None, "max_mm": None,
              "ssim": None, "coverage": None, "note": names.get(status, str(status))}
    if status != 0:
        return result
    used = list(np.asarray(stitcher.component()).ravel())
    result["used"] = len(used)
    canvas, model, target, grid = _truth_canvas(scene, plan)
    sift = cv2.SIFT_create(nfeatures=20000)
    kp1, d1 = sift.detectAndCompute(cv2.cvtColor(pano, cv2.COLOR_BGR2GRAY), None)
    kp2, d2 = sift.detectAndCompute(cv2.cvtColor(canvas, cv2.COLOR_RGB2GRAY), None)
    knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(d1, d2, k=2)
    good = [m[0] for m in knn if len(m) == 2 and m[0].distance < 0.75 * m[1].distance]
    if len(good) < 10:
        result["note"] += "; panorama could not be matched to the truth"
        return result
    src = np.float32([kp1[m.queryIdx].pt for m in good])
    dst = np.float32([kp2[m.trainIdx].pt for m in good])
    h, _ = cv2.findHomography(src, dst, cv2.USAC_MAGSAC, 3.0)
    warped = cv2.warpPerspective(cv2.cvtColor(pano, cv2.COLOR_BGR2RGB), h,
                                 (grid.width_px, grid.height_px))
    truth = evaluate(warped, model, target.plane, grid.to_pixel, tile_px=96)
    mm = COARSE_M * 1000
    result.update(median_mm=truth["error_px"]["median"] * mm,
                  max_mm=truth["error_px"]["max"] * mm, ssim=truth["ssim"],
                  coverage=truth["glass_coverage"])
    result["note"] += f"; panorama {pano.shape[1]} x {pano.shape[0]} px"
    return result


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def main() -> int:
    """Run the three stitchers and print one table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--flight", type=Path, default=ROOT / "out" / "flight")
    p.add_argument("--plan", type=Path, default=ROOT / "out" / "plan" / "plan.json")
    p.add_argument("--scene", type=Path, default=ROOT / "out" / "scene")
    p.add_argument("--skip-opencv", action="store_true")
    p.add_argument("--json", type=Path, default=None, help="also write the rows as JSON")
    args = p.parse_args()
    images = args.flight / "images"
    if not images.is_dir():
        print(f"{images}: missing; run `make demo` first", file=sys.stderr)
        return 2
    rows = {"ours": _ours(images, args.plan, args.flight / "flight.jsonl", args.scene, True),
            "ours, poses only": _ours(images, args.plan, args.flight / "flight.jsonl",
                                      args.scene, False)}
    if not args.skip_opencv:
        rows["cv2.Stitcher SCANS (1/4 size)"] = _opencv(images, args.scene, args.plan)
    print("| stitcher | photos used | wall time (s) | CPU time (s) | error median (mm) "
          "| error max (mm) | SSIM | glass covered | note |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, r in rows.items():
        print(f"| {name} | {r['used']}/{r['of']} | {r['time_s']:.1f} | "
              f"{_fmt(r.get('cpu_s'), '.1f')} | "
              f"{_fmt(r['median_mm'], '.2f')} | {_fmt(r['max_mm'], '.2f')} | "
              f"{_fmt(r['ssim'], '.3f')} | {_fmt(r['coverage'] and 100 * r['coverage'], '.2f')}"
              f" % | {r['note']} |")
    if "times" in rows["ours"]:
        print("stages of ours (s):", json.dumps(rows["ours"]["times"]))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
