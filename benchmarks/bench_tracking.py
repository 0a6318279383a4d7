"""Cross-track error beyond the hover noise, on one vehicle, for one vehicle.yaml variant.

    PYTHONPATH=$PWD python benchmarks/bench_tracking.py PATH.csv --vehicle ardupilot \
        [--set setpoint_feed_forward=velocity ...] [--keep DIR]

``--vehicle``: ``ardupilot`` / ``px4`` (the real SITLs of ../shared/sitl on slot 0 / 2 of
``UAV_SITL_INSTANCE_BASE``), or ``stub-ardupilot`` / ``stub-px4`` (sim-vehicle
``--like-real``). Flies PATH with fly-mission on configs/vehicle.yaml plus the ``--set``
overrides and prints one JSON line (docs/flying.md, "Tracking"):

- ``cross_track_max_m`` / ``cross_track_median_m``: the largest and the median of the
  client's per-segment maxima (the vehicle's own LOCAL_POSITION_NED against the planned
  segment);
- ``hover_max_m`` / ``hover_median_m``: the hover noise of the same run, the distance of
  LOCAL_POSITION_NED from the fixed setpoint while holding at a capture row, from
  ``hold_s`` after the arrival (settled) until the setpoint moves on; the largest, and the
  median of the per-hold maxima;
- ``beyond_hover_m``: ``cross_track_max_m - hover_max_m``, the tracking error the target
  of issue 9 bounds (<= 0.10 m);
- captures confirmed, mission time (arming to landing, vehicle clock), track holds.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path
from tempfile import TemporaryDirectory

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.integration.sitl import read_tlog, running_sitl  # noqa: E402

VEHICLE_YAML = ROOT / "configs" / "vehicle.yaml"
SLOT = {"ardupilot": 0, "px4": 2}
STUB_SPEEDUP = 20


def _records(log_dir: Path) -> list[dict]:
    path = log_dir / "flight.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def hover_noise(records: list[dict], tlog: list, hold_s: float) -> list[float]:
    """Per capture hold: the largest distance of the vehicle's LOCAL_POSITION_NED from the
    fixed setpoint, from ``hold_s`` after the arrival until the setpoint moves on."""
    sent = [(m.time_boot_ms / 1000.0, (m.x, m.y, m.z)) for m in tlog
            if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    own = [(m.time_boot_ms / 1000.0, (m.x, m.y, m.z)) for m in tlog
           if m.get_type() == "LOCAL_POSITION_NED" and m.get_srcSystem() != 255]
    captured = {r["row"] for r in records if r["event"] == "capture"}
    out = []
    for r in records:
        if r["event"] != "waypoint" or r["row"] not in captured:
            continue
        start = r["time_s"] + hold_s
        after = [(t, p) for t, p in sent if t >= start]
        if not after:
            continue
        held = after[0][1]
        end = next((t for t, p in after if math.dist(p, held) > 1e-4), after[-1][0])
        errors = [math.dist(p, held) for t, p in own if start <= t <= end]
        if errors:
            out.append(max(errors))
    return out


def summary(log_dir: Path, code: int, wall_s: float, hold_s: float) -> dict[str, object]:
    """The JSON line of one flight (module docstring)."""
    records = _records(log_dir)
    segs = [r["max_cross_track_m"] for r in records if r["event"] == "segment"]
    end = next((r for r in reversed(records) if r["event"] == "session_end"), {})
    times = [r["time_s"] for r in records if "time_s" in r and r["event"] in (
        "armed", "landed", "disarmed")]
    hover = hover_noise(records, read_tlog(log_dir / "flight.tlog"), hold_s)
    ct_max = max(segs) if segs else None
    h_max = max(hover) if hover else None
    return {
        "exit": code,
        "confirmed": sum(r["event"] == "capture" for r in records),
        "cross_track_max_m": round(ct_max, 3) if segs else None,
        "cross_track_median_m": round(statistics.median(segs), 3) if segs else None,
        "hover_max_m": round(h_max, 3) if hover else None,
        "hover_median_m": round(statistics.median(hover), 3) if hover else None,
        "beyond_hover_m": (round(ct_max - h_max, 3)
                           if ct_max is not None and h_max is not None else None),
        "track_holds": end.get("track_holds"),
        "mission_time_s": round(max(times) - min(times), 1) if times else None,
        "wall_s": round(wall_s, 1), "client_cpu_s": end.get("client_cpu_s")}


def _fly(path_csv: Path, config: Path, log_dir: Path, *args: str) -> tuple[int, float]:
    t = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "link.cli", str(path_csv), "--config",
                           str(config), "--log-dir", str(log_dir), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=1800)
    (log_dir / "client.out").write_text(done.stdout + done.stderr)
    return done.returncode, time.monotonic() - t


def main(argv: list[str]) -> None:
    """Fly once and print the summary line."""
    ap = argparse.ArgumentParser()
    ap.add_argument("path", type=Path)
    ap.add_argument("--vehicle", required=True,
                    choices=("ardupilot", "px4", "stub-ardupilot", "stub-px4"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--keep", type=Path, help="keep the log here")
    args = ap.parse_args(argv)
    vehicle = yaml.safe_load(VEHICLE_YAML.read_text())
    for item in args.set:
        key, value = item.split("=", 1)
        vehicle[key] = yaml.safe_load(value)
    with TemporaryDirectory() as tmp:
        config = Path(tmp) / "vehicle.yaml"
        config.write_text(yaml.safe_dump(vehicle))
        log_dir = args.keep or Path(tmp) / "log"
        if args.vehicle.startswith("stub-"):
            autopilot = args.vehicle.removeprefix("stub-")
            code, wall = _fly(args.path, config, log_dir, "--dry-run", "--autopilot",
                              autopilot, "--speedup", str(STUB_SPEEDUP),
                              "--sim-arg=--like-real")
        else:
            with running_sitl(args.vehicle, SLOT[args.vehicle]) as sitl:
                code, wall = _fly(args.path, config, log_dir, "--link", sitl.link,
                                  "--autopilot", args.vehicle)
        out = {"vehicle": args.vehicle, "set": args.set,
               **summary(log_dir, code, wall, vehicle["hold_s"])}
    print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
