"""Console entry point ``check-mission``: validate a path before it is flown.

Parse, load the config, call ``mission.checks.check_mission``, print the findings and a
verdict, exit 0 (fit to fly), 1 (an error finding) or 2 (unreadable input). This is
the one module of ``mission/`` that may import the planner, lazily and only for
``--box`` (coverage needs the planner's verification).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from mission.checks import Finding, check_mission, is_fit_to_fly, sort_findings
from mission.config import (
    CloudSource,
    MissionConfig,
    OrientedBox,
    PlannerParams,
    VehicleConfig,
    load_vehicle_or_mission_config,
)
from mission.errors import EXIT_OK, EXIT_REFUSED, InputError, run_cli
from mission.export import MISSION_FILE_SUFFIXES, read_mission_file, require_georef
from mission.georef import georef_of
from mission.path import MissionPath, read_any

PROG = "check-mission"
DEFAULT_CONFIG = Path("configs/demo.yaml")
_STYLE = {"error": "bold red", "warning": "yellow", "info": "dim"}

EPILOG = """\
exit status: 0 fit to fly (warnings allowed), 1 not fit (an error finding),
2 unreadable input (the one-line message names the file, line and column).

example:
  check-mission out/plan/path.csv --config configs/demo.yaml --cloud out/scene/church.ply \\
      --box 7.8 -0.45 2.3 16.2 -0.15 11.7 0
  check-mission thesis_path.txt --config configs/vehicle.yaml --dt 0.2 --json
  check-mission out/plan/mission.plan --config configs/demo.yaml
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``check-mission``."""
    parser = argparse.ArgumentParser(
        prog=PROG, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Pre-flight validation of a mission path: rows, yaw, segments, "
                    "altitude, geofence, flight time against the battery, captures and, "
                    "with a cloud, clearance (and coverage with --box).")
    parser.add_argument("path", type=Path, help="path.csv (x,y,z,yaw,hold_s,capture), "
                        "the headerless padded x,y,z,yaw format with --dt, or a mission "
                        "file (.plan, .waypoints; needs a mission config with a georef)")
    parser.add_argument("--config", type=Path, default=None,
                        help="vehicle.yaml, or a mission file such as configs/demo.yaml "
                        "(adds the planner's start, flight volume and clearance_m); "
                        f"default {DEFAULT_CONFIG} if present")
    parser.add_argument("--dt", type=float, default=None, metavar="S",
                        help="read PATH as the padded format sampled every S seconds "
                        "(a hover of at least the vehicle's hold_s is a capture)")
    parser.add_argument("--cloud", type=Path, default=None, metavar="FILE",
                        help="point cloud of the site (PLY, PCD, XYZ, PTS, LAS/LAZ) in the "
                        "path's frame: adds clearance checks and the geofence from its bounds")
    parser.add_argument("--up-axis", default=None, choices=("+x", "-x", "+y", "-y", "+z",
                                                            "-z"),
                        help="which of the cloud file's axes points up (default: the "
                        "mission config's cloud settings when --cloud is its cloud, else +z)")
    parser.add_argument("--box", type=float, nargs=7, default=None,
                        metavar=("X0", "Y0", "Z0", "X1", "Y1", "Z1", "YAW_DEG"),
                        help="area of interest (min corner, max corner in the box frame, "
                        "yaw in degrees): also verify coverage with the planner's "
                        "verification (needs --cloud and a mission config)")
    parser.add_argument("--json", action="store_true",
                        help="print the findings as JSON instead of a table")
    return parser


def _load_config(arg: Path | None) -> tuple[VehicleConfig, MissionConfig | None]:
    if arg is None:
        if not DEFAULT_CONFIG.is_file():
            raise InputError(f"no --config given and {DEFAULT_CONFIG} not found: give "
                             "--config vehicle.yaml or a mission file")
        arg = DEFAULT_CONFIG
    loaded = load_vehicle_or_mission_config(arg)
    if isinstance(loaded, MissionConfig):
        return loaded.vehicle, loaded
    return loaded, None


def _parse_box(values: Sequence[float]) -> OrientedBox:
    if not all(math.isfinite(v) for v in values):
        raise InputError("--box: every value must be finite")
    lo, hi = tuple(values[0:3]), tuple(values[3:6])
    if not all(a < b for a, b in zip(lo, hi, strict=True)):
        raise InputError(f"--box: the min corner {lo} must be below the max corner {hi} "
                         "on every axis")
    return OrientedBox(min_m=lo, max_m=hi, yaw_rad=math.radians(values[6]))


def _coverage_findings(path: MissionPath, mission: MissionConfig, points: Any,
                       box: OrientedBox) -> list[Finding]:
    """The planner's verification of ``path`` against the cloud in ``box``, as findings."""
    from planner.verify import verify_plan  # only here: the one arrow mission -> planner

    if not path.captures:
        return []  # already an error finding; nothing to verify
    waypoints = np.array([r.position_m for r in path.rows], dtype=float)
    capture = np.array([r.capture for r in path.rows], dtype=bool)
    yaw = np.array([r.yaw_rad for r in path.rows], dtype=float)
    pitch = np.array([r.pitch_rad for r in path.rows], dtype=float)
    result = verify_plan(points, dataclasses.replace(mission, box=box), waypoints, capture,
                         yaw, pitch_rad=pitch)
    findings = [Finding("error", "coverage" if f.constraint == "coverage" else "verify", f.row,
                        f"planner verification: {f}") for f in result.failures]
    findings.append(Finding("info", "coverage", None, f"{result.coverage:.2%} of "
                            f"{result.total_points} plane points in the box seen by an image "
                            f"({result.covered_points} covered; sampling error "
                            f"+-{result.coverage_error:.2%} at 99.9 % confidence)"))
    return findings


def _cloud_source(cloud: Path, up_axis: str | None,
                  mission: MissionConfig | None) -> CloudSource:
    """The mission's own cloud settings when ``cloud`` is its cloud, else ``up_axis``."""
    same = (mission is not None and cloud.exists() and mission.cloud_path.exists()
            and cloud.resolve() == mission.cloud_path.resolve())
    if same and up_axis is None:
        return mission.cloud
    return CloudSource(path=str(cloud), up_axis=up_axis or "+z")


def run_checks(args: argparse.Namespace) -> list[Finding]:
    """Load what ``args`` names and return every finding."""
    vehicle, mission = _load_config(args.config)
    if args.box is not None and args.cloud is None:
        raise InputError("--box needs --cloud (coverage is measured on the cloud)")
    if args.box is not None and mission is None:
        raise InputError("--box needs a mission config (camera and planner parameters), "
                         "such as configs/demo.yaml")
    if args.dt is not None and not (args.dt > 0 and math.isfinite(args.dt)):
        raise InputError(f"--dt must be a positive number of seconds, got {args.dt:g}")
    box = _parse_box(args.box) if args.box is not None else None
    if args.path.suffix.lower() in MISSION_FILE_SUFFIXES:
        if mission is None:
            raise InputError(f"{args.path}: a mission file needs --config naming a mission "
                             "file with a georef section (docs/frames.md)")
        georef = require_georef(georef_of(mission.georef, f"{mission.source}: georef"),
                                str(mission.source), f"reading {args.path.name}")
        path = read_mission_file(args.path, georef)
    else:
        path = read_any(args.path, args.dt, vehicle.hold_s)
    planner: PlannerParams | None = mission.planner if mission is not None else None
    points = None
    if args.cloud is not None:
        from mission.cloud import read_cloud  # only when a cloud is given

        source = _cloud_source(args.cloud, args.up_axis, mission)
        own = mission is not None and source is mission.cloud
        georef = georef_of(mission.georef, f"{mission.source}: georef") if own else None
        points = read_cloud(args.cloud, source, georef)
    findings = check_mission(path, vehicle, planner=planner, cloud_points=points,
                             camera=mission.camera if mission is not None else None)
    if box is not None and mission is not None:
        findings = sort_findings(findings + _coverage_findings(path, mission, points, box))
    return findings


def verdict(findings: Sequence[Finding]) -> str:
    """The one-line verdict, e.g. ``fit to fly (0 errors, 2 warnings)``."""
    errors = sum(f.severity == "error" for f in findings)
    warnings = sum(f.severity == "warning" for f in findings)
    head = "fit to fly" if errors == 0 else "NOT fit to fly"
    return f"{head} ({errors} error{'s' * (errors != 1)}, " \
           f"{warnings} warning{'s' * (warnings != 1)})"


def _print_table(findings: Sequence[Finding], title: str, console: Console) -> None:
    table = Table(title=title, title_justify="left")
    table.add_column("severity")
    table.add_column("code")
    table.add_column("row", justify="right")
    table.add_column("message", overflow="fold")
    for f in findings:
        style = _STYLE[f.severity]
        table.add_row(f"[{style}]{f.severity}[/]", f.code, "-" if f.row is None else str(f.row),
                      f.message)
    console.print(table)


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    findings = run_checks(args)
    fit = is_fit_to_fly(findings)
    if args.json:
        print(json.dumps({"path": str(args.path), "fit_to_fly": fit, "verdict": verdict(findings),
                          "findings": [asdict(f) for f in findings]}, indent=2))
    else:
        console = Console()
        _print_table(findings, f"{PROG}: {args.path}", console)
        style = "bold green" if fit else "bold red"
        console.print(f"[{style}]{PROG}: {args.path}: {verdict(findings)}[/]", highlight=False,
                      soft_wrap=True)
    return EXIT_OK if fit else EXIT_REFUSED


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``check-mission``; returns the exit status."""
    return run_cli(PROG, _main, argv)


if __name__ == "__main__":
    sys.exit(main())
