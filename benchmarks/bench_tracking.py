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
- ``moving_p95_m`` / ``hover_p95_m`` / ``beyond_hover_p95_m``: the same per sample, as
  95th percentiles (independent of how long the vehicle moved or hovered: PX4 SIH hovers
  in 8 s capture windows, far longer than its segments);
- captures confirmed, mission time (arming to landing, vehicle clock), track holds.
"""

from __future__ import annotations

import argparse
import bisect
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

from link.tracking import cross_track_m  # noqa: E402
from tests.integration.sitl import read_tlog, running_sitl  # noqa: E402

VEHICLE_YAML = ROOT / "configs" / "vehicle.yaml"
SLOT = {"ardupilot": 0, "px4": 2}
STUB_SPEEDUP = 20


def _records(log_dir: Path) -> list[dict]:
    path = log_dir / "flight.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def _quantile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def tracking_samples(records: list[dict], tlog: list, hold_s: float
                     ) -> tuple[list[float], list[float], list[float]]:
    """From the flight log and the .tlog: the cross-track error of every LOCAL_POSITION_NED
    sample while a planned segment's setpoint moves (from its first move to the client's
    ``segment`` record, against the segment from the held setpoint to the one at that
    record), the distance of every sample from the fixed setpoint while holding at a
    capture row (from ``hold_s`` after its ``waypoint`` record, settled, until the setpoint
    moves on), and the largest of those per hold."""
    sent = [(m.time_boot_ms / 1000.0, (m.x, m.y, m.z)) for m in tlog
            if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    own = [(m.time_boot_ms / 1000.0, (m.x, m.y, m.z)) for m in tlog
           if m.get_type() == "LOCAL_POSITION_NED" and m.get_srcSystem() != 255]
    times = [t for t, _ in sent]

    def sent_at(t: float) -> tuple[float, tuple]:
        i = max(0, bisect.bisect_right(times, t) - 1)
        return sent[i]

    def first_move(t: float) -> float | None:
        i = max(0, bisect.bisect_right(times, t) - 1)
        held = sent[i][1]
        return next((tt for tt, p in sent[i:] if math.dist(p, held) > 1e-4), None)

    captured = {r["row"] for r in records if r["event"] == "capture"}
    moving: list[float] = []
    hover: list[float] = []
    hover_max: list[float] = []
    last_wp: float | None = None
    for r in records:
        if r["event"] == "waypoint":
            last_wp = r["time_s"]
            if r["row"] in captured:
                start = r["time_s"] + hold_s
                held = sent_at(start)[1]
                end = first_move(start) or sent[-1][0]
                errors = [math.dist(p, held) for t, p in own if start <= t <= end]
                hover += errors
                if errors:
                    hover_max.append(max(errors))
        elif r["event"] == "segment" and last_wp is not None:
            t0 = first_move(last_wp)
            if t0 is None:
                continue
            a, b = sent_at(last_wp)[1], sent_at(r["time_s"])[1]
            moving += [cross_track_m(p, a, b) for t, p in own if t0 <= t <= r["time_s"]]
    return moving, hover, hover_max


def summary(log_dir: Path, code: int, wall_s: float, hold_s: float) -> dict[str, object]:
    """The JSON line of one flight (module docstring)."""
    records = _records(log_dir)
    segs = [r["max_cross_track_m"] for r in records if r["event"] == "segment"]
    end = next((r for r in reversed(records) if r["event"] == "session_end"), {})
    times = [r["time_s"] for r in records if "time_s" in r and r["event"] in (
        "armed", "landed", "disarmed")]
    moving, hover, hover_max = tracking_samples(records, read_tlog(log_dir / "flight.tlog"),
                                                hold_s)
    out: dict[str, object] = {
        "exit": code,
        "confirmed": sum(r["event"] == "capture" for r in records),
        "cross_track_max_m": round(max(segs), 3) if segs else None,
        "cross_track_median_m": round(statistics.median(segs), 3) if segs else None,
        "hover_max_m": round(max(hover_max), 3) if hover_max else None,
        "hover_median_m": round(statistics.median(hover_max), 3) if hover_max else None}
    if moving and hover:
        out["beyond_hover_m"] = round(max(segs) - max(hover_max), 3)
        out["moving_p95_m"] = round(_quantile(moving, 0.95), 3)
        out["hover_p95_m"] = round(_quantile(hover, 0.95), 3)
        out["beyond_hover_p95_m"] = round(out["moving_p95_m"] - out["hover_p95_m"], 3)
    out.update({"track_holds": end.get("track_holds"),
                "mission_time_s": round(max(times) - min(times), 1) if times else None,
                "wall_s": round(wall_s, 1), "client_cpu_s": end.get("client_cpu_s")})
    return out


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
    ap.add_argument("--analyse", action="store_true", help="only analyse the --keep log")
    args = ap.parse_args(argv)
    vehicle = yaml.safe_load(VEHICLE_YAML.read_text())
    if args.analyse:
        print(json.dumps(summary(args.keep, 0, 0.0, vehicle["hold_s"])))
        return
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
