"""One mission on every vehicle: ArduPilot SITL, PX4 SIH and sim-vehicle, side by side.

    PYTHONPATH=$PWD python benchmarks/bench_sitl.py PATH.csv [--config FILE]

Flies PATH with fly-mission (defaults of the config) on: the real ArduPilot SITL, the real
PX4 SIH (../shared/sitl, via tests/integration/sitl.py), and sim-vehicle in both flavours
at its defaults (as the real autopilots) and `--ideal`. Prints one JSON line per
vehicle: captures confirmed, capture pose error (the client's, on the vehicle's
estimate; sim-vehicle also the TRUE error from its state log), cross-track (client's
per-segment maxima, on the estimate), flight time (vehicle clock), wall time and client
CPU. Docs: docs/benchmarks.md.
"""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path
from tempfile import TemporaryDirectory

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mission.frames import Alignment, CloudPose  # noqa: E402
from mission.path import read_path_csv  # noqa: E402
from tests.integration.sitl import running_sitl  # noqa: E402

STUB_SPEEDUP = 20


def _records(log_dir: Path, name: str) -> list[dict]:
    path = log_dir / name
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def _true_errors(log_dir: Path, path_csv: Path, config: Path) -> list[float]:
    """sim-vehicle only: distance of each photograph's TRUE pose from the planned one."""
    import yaml

    data = yaml.safe_load(config.read_text())
    vehicle = data if "takeoff_height_m" in data else yaml.safe_load(
        (config.parent / data["vehicle"]).read_text())
    path = read_path_csv(path_csv)
    align = Alignment.for_path(path.rows[0].position_m, vehicle["takeoff_height_m"], None,
                               math.radians(vehicle["heading_deg"]))
    shots = [r for r in _records(log_dir, "sim_state.jsonl")
             if r["kind"] == "capture" and r["result"] == 1]
    caps = [r for r in _records(log_dir, "flight.jsonl") if r["event"] == "capture"]
    out = []
    for cap, shot in zip(caps, shots, strict=False):
        want = align.to_ned(CloudPose(**{k: cap["planned"][k]
                                         for k in ("x_m", "y_m", "z_m", "yaw_rad")}))
        out.append(math.dist((shot["north_m"], shot["east_m"], shot["down_m"]),
                             (want.north_m, want.east_m, want.down_m)))
    return out


def _summary(name: str, log_dir: Path, code: int, wall_s: float, path_csv: Path,
             config: Path, stub: bool) -> dict[str, object]:
    records = _records(log_dir, "flight.jsonl")
    caps = [r for r in records if r["event"] == "capture"]
    segs = [r["max_cross_track_m"] for r in records if r["event"] == "segment"]
    end = next((r for r in reversed(records) if r["event"] == "session_end"), {})
    times = [r["time_s"] for r in records if "time_s" in r and r["event"] in (
        "takeoff", "armed", "landed", "disarmed")]
    errors = [c["position_error_m"] for c in caps]
    out: dict[str, object] = {
        "vehicle": name, "exit": code, "confirmed": len(caps),
        "planned": len(read_path_csv(path_csv).captures),
        "capture_error_median_m": round(statistics.median(errors), 3) if errors else None,
        "capture_error_max_m": round(max(errors), 3) if errors else None,
        "cross_track_max_m": end.get("max_cross_track_m"),
        "cross_track_segment_median_m": round(statistics.median(segs), 3) if segs else None,
        "track_holds": end.get("track_holds"),
        "mission_time_s": round(max(times) - min(times), 1) if times else None,
        "wall_s": round(wall_s, 1), "client_cpu_s": end.get("client_cpu_s")}
    if stub:
        true = _true_errors(log_dir, path_csv, config)
        out["true_capture_error_median_m"] = round(statistics.median(true), 3) if true else None
        out["true_capture_error_max_m"] = round(max(true), 3) if true else None
    return out


def fly(path_csv: Path, config: Path, log_dir: Path, *args: str) -> tuple[int, float]:
    """fly-mission PATH with args; (exit code, wall seconds)."""
    t = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "link.cli", str(path_csv), "--config",
                           str(config), "--log-dir", str(log_dir), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=1800)
    return done.returncode, time.monotonic() - t


def main(argv: list[str]) -> None:
    """Run every vehicle in turn and print its line."""
    path_csv = Path(argv[0])
    config = Path(argv[argv.index("--config") + 1]) if "--config" in argv else (
        ROOT / "configs" / "vehicle.yaml")
    with TemporaryDirectory() as tmp:
        for slot, autopilot in enumerate(("ardupilot", "px4")):
            with running_sitl(autopilot, slot) as sitl:
                log_dir = Path(tmp) / f"sitl-{autopilot}"
                code, wall = fly(path_csv, config, log_dir, "--link", sitl.link,
                                 "--autopilot", autopilot)
            name = f"{autopilot} SITL ({sitl.speedup:g}x)"
            print(json.dumps(_summary(name, log_dir, code, wall, path_csv, config, False)),
                  flush=True)
        for autopilot in ("ardupilot", "px4"):
            for extra in ([], ["--sim-arg=--ideal"]):
                log_dir = Path(tmp) / f"stub-{autopilot}-{len(extra)}"
                code, wall = fly(path_csv, config, log_dir, "--dry-run", "--autopilot",
                                 autopilot, "--speedup", str(STUB_SPEEDUP), *extra)
                name = f"sim-vehicle {autopilot} {'--ideal' if extra else 'default'}"
                print(json.dumps(_summary(name, log_dir, code, wall, path_csv, config, True)),
                      flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
