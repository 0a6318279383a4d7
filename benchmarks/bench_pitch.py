"""The pitching camera: planning time on the demo with and without the gimbal (runs
interleaved, per-stage medians, the ratio), and each scene's verified coverage with a
level camera and with the gimbal (-90 .. +30 deg), with the cells each rung of the
repair ladder placed. Run: ``python benchmarks/bench_pitch.py``.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import sys
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from mission.cloud import read_cloud  # noqa: E402
from mission.config import MissionConfig, load_mission_config  # noqa: E402
from mission.errors import UserError  # noqa: E402
from planner.output import path_pitch_rad  # noqa: E402
from planner.pipeline import plan_mission  # noqa: E402
from planner.poses import RUNGS  # noqa: E402
from planner.verify import verify_plan  # noqa: E402

STAGES = ("plane", "cells", "grid", "poses", "tour", "paths")
REPEATS = 7


def _config(name: str) -> tuple[MissionConfig, object]:
    config = load_mission_config(REPO / "configs" / name)
    if not config.cloud_path.exists():
        if config.cloud.demo_scene == "facade":
            from scenes.facade import FacadeSpec, ensure_facade
            ensure_facade(config.cloud_path.parent, FacadeSpec(seed=config.cloud.demo_scene_seed))
        else:
            from scenes.church import SceneSpec, ensure_scene
            ensure_scene(config.cloud_path.parent, SceneSpec(seed=config.cloud.demo_scene_seed))
    return config, read_cloud(config.cloud_path, config.cloud)


def _with_gimbal(config: MissionConfig, lo_deg: float, hi_deg: float) -> MissionConfig:
    camera = dataclasses.replace(config.camera, gimbal_pitch_min_rad=math.radians(lo_deg),
                                 gimbal_pitch_max_rad=math.radians(hi_deg))
    return dataclasses.replace(config, camera=camera)


def _outcome(config: MissionConfig, points) -> str:
    try:
        plan = plan_mission(points, config)
    except UserError as error:
        return f"refused: {str(error)[-70:]}"
    fp = plan.path
    idx = fp.pose[fp.capture]
    ver = verify_plan(points, config, fp.waypoints_m, fp.capture, fp.yaw_rad,
                      (plan.poses.poses.view_centre_uv_m[idx], plan.poses.poses.view_half_m[idx]),
                      pitch_rad=path_pitch_rad(plan))
    rungs = Counter(RUNGS[r].split(" (")[0] for r in plan.poses.rung)
    left = sum(r.area_m2 for r in plan.poses.rejected)
    return (f"{ver.coverage:.2%}, {len(plan.poses.poses)} images ("
            + ", ".join(f"{v} {k}" for k, v in rungs.items())
            + f"), {len(plan.poses.rejected)} parts left ({left:.2f} m^2)")


def main() -> int:
    config, points = _config("demo.yaml")
    gimbal = _with_gimbal(config, -90, 30)
    times = {"level": [], "gimbal": []}
    for _ in range(REPEATS):  # interleaved: both see the same load on a shared machine
        times["level"].append(plan_mission(points, config).times_s)
        times["gimbal"].append(plan_mission(points, gimbal).times_s)
    print("| demo | " + " | ".join(f"{k} s" for k in STAGES) + " | total s |")
    print("|---|" + "---|" * (len(STAGES) + 1))
    totals = {}
    for name, runs in times.items():
        med = [statistics.median(r[k] for r in runs) for k in STAGES]
        totals[name] = statistics.median(sum(r[k] for k in STAGES) for r in runs)
        print(f"| {name} | " + " | ".join(f"{m:.3f}" for m in med)
              + f" | {totals[name]:.3f} |")
    print(f"gimbal / level (median totals of {REPEATS}): {totals['gimbal'] / totals['level']:.2f}")
    print()
    facade, facade_points = _config("facade.yaml")
    cases = [("demo church", config, points, _with_gimbal(config, -90, 30)),
             ("facade", _with_gimbal(facade, 0, 0), facade_points, facade)]
    print("| scene | level camera | gimbal -90..+30 deg |")
    print("|---|---|---|")
    for name, level, pts, pitched in cases:
        print(f"| {name} | {_outcome(level, pts)} | {_outcome(pitched, pts)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
