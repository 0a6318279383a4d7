"""Console entry point ``plan-mission``: cloud + config -> path.csv, plan.json, plan.png."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from mission.cloud import read_cloud
from mission.config import load_mission_config
from mission.errors import EXIT_OK, EXIT_REFUSED, InputError, UserError, run_cli
from mission.export import EXPORTS, export_text, require_georef
from mission.georef import georef_of
from mission.items import AUTOPILOTS

PROG = "plan-mission"
EXAMPLE = """example:
  plan-mission --config configs/demo.yaml --out out/plan --plot
  plan-mission --config configs/demo.yaml --format padded --dt 0.2
  plan-mission --config configs/demo.yaml --export plan --export geojson --autopilot px4"""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        self.exit(2, f"{self.prog}: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Plan a photo mission of a flat object (a "
                     "stained-glass window) from a prior point cloud.", epilog=EXAMPLE,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", type=Path, required=True, help="mission YAML")
    parser.add_argument("--cloud", type=Path, help="point cloud (overrides the config's)")
    parser.add_argument("--out", type=Path, default=Path("out/plan"),
                        help="output directory (default: out/plan)")
    parser.add_argument("--plot", action="store_true", help="also write plan.png")
    parser.add_argument("--format", choices=("csv", "padded"), default="csv",
                        help="padded: also write path_padded.txt (x,y,z,yaw every --dt)")
    parser.add_argument("--dt", type=float, default=0.2, help="padded sample period (s)")
    parser.add_argument("--export", action="append", choices=tuple(EXPORTS), default=[],
                        metavar="FORMAT", help="also write the mission as FORMAT: plan "
                        "(QGroundControl), waypoints (QGC WPL 110), geojson, kml; repeatable; "
                        "needs the mission file's georef")
    parser.add_argument("--autopilot", choices=AUTOPILOTS, default="px4",
                        help="whose mission items the exports hold (default px4)")
    return parser


def _cloud_path(args: argparse.Namespace, config) -> Path:
    if args.cloud is not None:
        return args.cloud
    path = config.cloud_path
    if (config.cloud.demo_scene_seed is not None and not path.exists()
            and config.cloud.demo_scene == "facade"):
        from scenes.facade import FacadeSpec, ensure_facade  # the demo scenes only

        ensure_facade(path.parent, FacadeSpec(seed=config.cloud.demo_scene_seed))
    elif config.cloud.demo_scene_seed is not None and not path.exists():
        from scenes.church import SceneSpec, ensure_scene

        ensure_scene(path.parent, SceneSpec(seed=config.cloud.demo_scene_seed))
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Parse, plan, verify, write, print; see ``--help``."""
    return run_cli(PROG, _main, argv)


def _main(argv: Sequence[str] | None) -> int:
    args = _parser().parse_args(argv)
    if not args.dt > 0:
        raise UserError(f"--dt must be positive, got {args.dt}")
    config = load_mission_config(args.config)
    from mission.checks import check_tolerances
    from planner.output import mission_path, path_pitch_rad, plan_document, write_plan
    from planner.pipeline import plan_mission
    from planner.report import print_summary
    from planner.tour import straight_line_path_m
    from planner.verify import verify_plan

    cloud_path = _cloud_path(args, config)
    georef = georef_of(config.georef, f"{config.source}: georef")
    if args.export:
        require_georef(georef, str(config.source), f"--export {args.export[0]}")
    points = read_cloud(cloud_path, config.cloud, georef)
    try:
        plan = plan_mission(points, config)
    except InputError as error:
        raise InputError(f"{cloud_path}: {error}") from None
    fp = plan.path
    idx = fp.pose[fp.capture]
    verification = verify_plan(points, config, fp.waypoints_m, fp.capture, fp.yaw_rad,
                               (plan.poses.poses.view_centre_uv_m[idx],
                                plan.poses.poses.view_half_m[idx]),
                               pitch_rad=path_pitch_rad(plan))
    straight = straight_line_path_m(plan)
    document = plan_document(plan, verification, cloud_path, straight, georef)
    plot = None
    if args.plot:
        def plot(png: Path) -> None:
            from planner.plot import plot_plan  # matplotlib loads only for --plot

            plot_plan(plan, points, png, verification.footprints_uv_m)
    fence = (plan.flight_min_m, plan.flight_max_m)
    extra = {f"mission{EXPORTS[fmt]}": export_text(fmt, mission_path(plan), config.vehicle,
                                                   georef, args.autopilot, fence)
             for fmt in args.export}
    written = write_plan(args.out, plan, document, args.dt if args.format == "padded" else
                         None, plot, extra)
    print_summary(document)
    print("wrote " + ", ".join(str(p) for p in written))
    for finding in check_tolerances(mission_path(plan), config.vehicle):
        print(f"{PROG}: warning: {finding.message}", file=sys.stderr)
    if not verification.passed:
        print(f"{PROG}: verification failed: {'; '.join(map(str, verification.failures[:5]))}",
              file=sys.stderr)
        return EXIT_REFUSED
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
