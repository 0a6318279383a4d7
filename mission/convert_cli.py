"""Console entry point ``convert-mission``: an existing mission in another format.

``path.csv`` -> ``.plan`` (QGroundControl), ``.waypoints`` (QGC WPL 110), ``.geojson`` or
``.kml``;
``.plan`` / ``.waypoints`` -> ``path.csv``. Every format but path.csv carries WGS-84, so
the mission file must have a ``georef``. The geofence comes from the flight volume: the
mission's ``flight_volume_min_m``/``max_m``, else ``plan.json`` beside the path (what
plan-mission used), else there is none (said on stdout). The output is written to a
temporary file and renamed, so a failure leaves nothing half-written.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mission.config import MissionConfig, load_mission_config
from mission.errors import EXIT_OK, InputError, run_cli
from mission.export import (
    EXPORTS,
    MISSION_FILE_SUFFIXES,
    export_text,
    read_mission_file,
    require_georef,
)
from mission.georef import georef_of
from mission.items import AUTOPILOTS
from mission.path import format_path_csv, read_path_csv

PROG = "convert-mission"
TARGETS = (*EXPORTS, "csv")
EPILOG = """\
exit status: 0 written, 2 bad input (one line naming the file, item or key).

example:
  convert-mission out/plan/path.csv --config configs/demo.yaml --to plan --autopilot ardupilot
  convert-mission out/plan/mission.plan --config configs/demo.yaml --to csv --out back.csv
  convert-mission out/plan/path.csv --config configs/demo.yaml --to kml
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``convert-mission``."""
    parser = argparse.ArgumentParser(
        prog=PROG, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Convert a mission between path.csv and the formats other tools read.")
    parser.add_argument("mission", type=Path, help="path.csv, a .plan or a .waypoints file")
    parser.add_argument("--config", type=Path, required=True,
                        help="the mission file (with its georef section)")
    parser.add_argument("--to", choices=TARGETS, required=True,
                        help="plan, waypoints, geojson, kml (from path.csv) or csv (from a "
                        "mission file)")
    parser.add_argument("--autopilot", choices=AUTOPILOTS, default="px4",
                        help="whose mission items to write (default px4)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output file (default: beside the input, new suffix)")
    return parser


def _fence(config: MissionConfig, mission: Path) -> tuple[np.ndarray, np.ndarray] | None:
    p = config.planner
    if p.flight_volume_min_m is not None:
        return np.array(p.flight_volume_min_m), np.array(p.flight_volume_max_m)
    plan_json = mission.parent / "plan.json"
    if not plan_json.is_file():
        return None
    try:
        volume = json.loads(plan_json.read_text(encoding="utf-8"))["inputs"]["flight_volume_m"]
        return np.array(volume["min"], dtype=float), np.array(volume["max"], dtype=float)
    except (OSError, ValueError, KeyError, TypeError):
        raise InputError(f"{plan_json}: no readable inputs.flight_volume_m") from None


def _write_atomically(out: Path, text: str) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=out.parent)
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _main(argv: Sequence[str] | None) -> int:
    args = build_parser().parse_args(argv)
    config = load_mission_config(args.config)
    source = str(config.source)
    georef = require_georef(georef_of(config.georef, f"{source}: georef"), source,
                            f"--to {args.to}" if args.to != "csv" else "reading a mission file")
    from_file = args.mission.suffix.lower() in MISSION_FILE_SUFFIXES
    if args.to == "csv":
        if not from_file:
            raise InputError(f"{args.mission}: --to csv reads a "
                             f"{' or '.join(MISSION_FILE_SUFFIXES)} file")
        text = format_path_csv(read_mission_file(args.mission, georef))
        suffix, note = ".csv", ""
    else:
        if from_file:
            raise InputError(f"{args.mission}: --to {args.to} reads a path.csv (convert the "
                             "mission file --to csv first)")
        fence = _fence(config, args.mission)
        text = export_text(args.to, read_path_csv(args.mission), config.vehicle, georef,
                           args.autopilot, fence)
        suffix = EXPORTS[args.to]
        note = "" if fence is not None or args.to == "waypoints" else \
            " (no geofence: no flight volume in the config and no plan.json beside the path)"
    out = args.out if args.out is not None else args.mission.with_suffix(suffix)
    if out.resolve() == args.mission.resolve():
        raise InputError(f"{out}: the output would overwrite the input")
    _write_atomically(out, text)
    print(f"wrote {out}{note}")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``convert-mission``; returns the exit status."""
    return run_cli(PROG, _main, argv)


if __name__ == "__main__":
    sys.exit(main())
