"""Per-stage median times of the planner (reading the cloud excluded), and the tour
length against the thesis's straight-line-ordered tour on the same poses.

Cases: the demo scene, synthetic walls of ~100, ~500 and ~2,000 cells, and the demo
scene resampled to 100 k, 1 M and 5 M points. Run: ``python benchmarks/bench_planner.py``.
"""

from __future__ import annotations

import os
import platform
import resource
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from mission.cloud import read_cloud  # noqa: E402
from mission.config import load_mission_config  # noqa: E402
from planner.pipeline import plan_mission  # noqa: E402
from planner.tour import straight_line_path_m  # noqa: E402
from tests.scenes import wall_config, wall_scene  # noqa: E402

STAGES = ("plane", "cells", "grid", "poses", "tour", "paths")


def _demo():
    config = load_mission_config(REPO / "configs" / "demo.yaml")
    if not config.cloud_path.exists():
        from scenes.church import SceneSpec, ensure_scene
        ensure_scene(config.cloud_path.parent, SceneSpec(seed=config.cloud.demo_scene_seed))
    return config, read_cloud(config.cloud_path, config.cloud)


def _wall(folder: Path, width: float, height: float):
    scene = wall_scene(seed=1, width_m=width, height_m=height, spacing_m=0.08)
    config = load_mission_config(wall_config(folder, scene, start_m=[width / 2, 8.0, 2.0]))
    return config, read_cloud(config.cloud_path, config.cloud)


def _resampled(points: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(points), n)
    return points[pick] + rng.normal(0, 0.005, (n, 3))


def _run(name: str, config, points, repeats: int):
    print(f"running {name} ({len(points):,} points) ...", file=sys.stderr, flush=True)
    runs = [plan_mission(points, config) for _ in range(repeats)]
    plan = runs[-1]
    med = {k: statistics.median(r.times_s[k] for r in runs) for k in STAGES}
    straight = straight_line_path_m(plan)
    return {"case": name, "points": len(points), "n_cells": len(plan.cells),
            "n_poses": len(plan.poses.poses), **med,
            "total": sum(med.values()),
            "path_m": plan.path.length_m, "straight_m": straight,
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main() -> int:
    rows = []
    config, points = _demo()
    rows.append(_run("demo", config, points, 5))
    with tempfile.TemporaryDirectory() as tmp:
        for cells, (w, h) in (("~100", (22.0, 14.0)), ("~500", (50.0, 30.0)),
                              ("~2000", (100.0, 62.0))):
            c, p = _wall(Path(tmp) / cells, w, h)
            rows.append(_run(f"wall {cells} cells", c, p, 3 if cells != "~2000" else 1))
    for n in (100_000, 1_000_000, 5_000_000):
        rows.append(_run(f"demo {n // 1000} k pts", config, _resampled(points, n), 3))
    cpu = next((line.split(":", 1)[1].strip() for line in
                Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("model name")),
               platform.processor())
    print(f"machine: {os.cpu_count()} cores, {cpu}, Python {platform.python_version()}")
    head = ("case", "points", "n cells", "n poses", *(f"{k} s" for k in STAGES), "total s",
            "path m", "thesis order m", "peak MB")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for r in rows:
        cells = [r["case"], f"{r['points']:,}", str(r["n_cells"]), str(r["n_poses"])]
        cells += [f"{r[k]:.3f}" for k in (*STAGES, "total")]
        cells += [f"{r['path_m']:.1f}",
                  "-" if r["straight_m"] is None else f"{r['straight_m']:.1f}",
                  f"{r['peak_mb']:.0f}"]
        print("| " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
