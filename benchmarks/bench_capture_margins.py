"""The capture policy on the real autopilots: per-axis margins against the scalar tolerance.

    PYTHONPATH=$PWD python benchmarks/bench_capture_margins.py PATH.csv [--vehicle px4]
        [--runs N] [--keep DIR]

Flies PATH (a plan with the margin columns: plan-mission's path.csv) with fly-mission at
the defaults of configs/vehicle.yaml on the real PX4 SIH (slot 1) and/or ArduPilot SITL
(slot 0) of tests/integration/sitl.py, and prints one JSON line per flight: captures
confirmed, first-window misses, revisits, capture error (the client's, on the vehicle's
estimate) and share of the margins used, mission time (vehicle clock, arming to
landing). Then it **replays** every capture window of that flight, from the .tlog's own
samples (LOCAL_POSITION_NED, ATTITUDE yaw, ESTIMATOR_STATUS accuracy), through
link.capture_policy twice: with the row's margins and with its scalar ``tolerance_m``
alone (the policy before the margins). Both see the same hover, so the counts compare
the policies, not two flights' luck. A replayed verdict is known only up to the moment
the flight decided (the vehicle flew on): ``take`` or ``miss`` before then, else
``open``. Docs: docs/flying.md, "Per-axis margins".
"""

from __future__ import annotations

import dataclasses
import json
import math
import statistics
import sys
from pathlib import Path
from tempfile import TemporaryDirectory

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.bench_sitl import fly  # noqa: E402
from link.capture_policy import CapturePolicy, Chooser, Sample, Verdict  # noqa: E402
from mission.config import VehicleConfig, load_vehicle  # noqa: E402
from mission.frames import Alignment, CloudPose, NedSetpoint, view_offset, wrap_pi  # noqa: E402
from mission.path import MissionPath, read_path_csv  # noqa: E402
from tests.integration.sitl import read_tlog, running_sitl  # noqa: E402

CONFIG = ROOT / "configs" / "vehicle.yaml"
SLOTS = {"ardupilot": 0, "px4": 1}
EARLY_S = 0.15
"""A window's first sample may be this much older than its start (the decision is made
on the latest sample, which arrived before the window began)."""
LATE_S = 0.3
"""A miss is recorded this long at most after the sample that ended its window."""


@dataclasses.dataclass(frozen=True, slots=True)
class Window:
    """One capture window of a flight: its path row, start, end (the flight's decision,
    vehicle clock), length, what the flight did and whether it was a revisit."""

    row: int
    start_s: float
    decided_s: float
    window_s: float
    flown: str  # "take" or "miss"
    revisit: bool


def _records(log_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (log_dir / "flight.jsonl").read_text().splitlines()]


def windows(records: list[dict], vehicle: VehicleConfig) -> list[Window]:
    """The capture windows a flight log records (misses for position only)."""
    out, revisit = [], False
    for r in records:
        revisit = revisit or r["event"] == "revisit"
        if r["event"] == "capture":
            out.append(Window(r["row"], r["time_s"] - r["waited_s"], r["time_s"],
                              r.get("window_s", vehicle.capture_window_s), "take", revisit))
        elif r["event"] == "capture_missing" and r["kind"] == "out_of_tolerance":
            window = float(r["reason"].split("during the ")[1].split(" s window")[0])
            out.append(Window(r["row"], r["time_s"] - window - 0.1, r["time_s"] + LATE_S,
                              window, "miss", revisit))
    return out


def hover_samples(tlog: Path) -> list[tuple[float, NedSetpoint, float, float | None]]:
    """(time, pose with yaw, speed, accuracy) per LOCAL_POSITION_NED of a .tlog."""
    yaw, accuracy, out = 0.0, None, []
    for m in read_tlog(tlog):
        kind = m.get_type()
        if kind == "ATTITUDE":
            yaw = m.yaw
        elif kind == "ESTIMATOR_STATUS":
            a = float(m.pos_horiz_accuracy)
            accuracy = a if math.isfinite(a) and a > 0 else None
        elif kind == "LOCAL_POSITION_NED":
            out.append((m.time_boot_ms / 1000, NedSetpoint(m.x, m.y, m.z, yaw),
                        math.sqrt(m.vx ** 2 + m.vy ** 2 + m.vz ** 2), accuracy))
    return out


def replay(window: Window, path: MissionPath, samples: list, alignment: Alignment,
           vehicle: VehicleConfig, axes: bool) -> str:
    """``take``, ``miss`` or ``open``: what the policy would have done in ``window``."""
    row = path.rows[window.row]
    planned = CloudPose(row.x_m, row.y_m, row.z_m, row.yaw_rad)
    target = alignment.to_ned(planned)
    policy = CapturePolicy(vehicle.settle_position_m, row.tolerance_m or
                           vehicle.capture_tolerance_m, vehicle.capture_latency_s,
                           vehicle.settle_yaw_rad, window.window_s,
                           row.margins if axes else None)
    chooser = Chooser(policy, window.start_s)
    for t, pose, speed, accuracy in samples:
        if t < window.start_s - EARLY_S:
            continue
        if t > window.decided_s + 1e-6:
            break
        error = math.dist((pose.north_m, pose.east_m, pose.down_m),
                          (target.north_m, target.east_m, target.down_m))
        sample = Sample(t, error, speed, abs(wrap_pi(pose.yaw_rad - target.yaw_rad)),
                        accuracy, view_offset(planned, alignment.to_cloud(pose), row.pitch_rad))
        verdict = chooser.offer(sample)
        if verdict is Verdict.TAKE:
            return "take"
        if verdict is Verdict.GIVE_UP:
            return "miss"
    return "open"


def summary(autopilot: str, log_dir: Path, code: int, wall_s: float, path_csv: Path,
            vehicle: VehicleConfig) -> dict:
    """One flight's line: outcome, errors, margins used, time, and the replay counts."""
    path = read_path_csv(path_csv)
    records = _records(log_dir)
    caps = [r for r in records if r["event"] == "capture"]
    times = [r["time_s"] for r in records if r["event"] in ("armed", "landed", "disarmed")]
    errors = [c["position_error_m"] for c in caps]
    uses = [c["margin_use"] for c in caps if "margin_use" in c]
    align = Alignment.for_path(path.rows[0].position_m, vehicle.takeoff_height_m, None,
                               vehicle.heading_rad)
    samples = hover_samples(log_dir / "flight.tlog")
    replayed = {}
    for name, axes in (("scalar", False), ("axes", True)):
        for part, again in (("first", False), ("revisit", True)):
            verdicts = [replay(w, path, samples, align, vehicle, axes)
                        for w in windows(records, vehicle) if w.revisit is again]
            replayed[f"replay_{name}_{part}"] = {k: verdicts.count(k)
                                                 for k in ("take", "miss", "open")}
    def median(v: list[float]) -> float | None:
        return round(statistics.median(v), 3) if v else None
    return {"vehicle": autopilot, "exit": code, "confirmed": len(caps),
            "planned": len(path.captures),
            "first_window_misses": sum(1 for w in windows(records, vehicle)
                                       if w.flown == "miss" and not w.revisit),
            "revisits": sum(1 for r in records if r["event"] == "revisit"),
            "capture_error_median_m": median(errors),
            "capture_error_max_m": round(max(errors), 3) if errors else None,
            "beyond_scalar_tolerance": sum(1 for c in caps if c["score_m"] > c["tolerance_m"]),
            "margin_use_median": median(uses),
            "margin_use_max": round(max(uses), 3) if uses else None,
            "mission_time_s": round(max(times) - min(times), 1) if times else None,
            "wall_s": round(wall_s, 1), **replayed}


def main(argv: list[str]) -> None:
    """Fly and replay; one JSON line per flight."""
    path_csv = Path(argv[0])
    chosen = [argv[argv.index("--vehicle") + 1]] if "--vehicle" in argv else list(SLOTS)
    runs = int(argv[argv.index("--runs") + 1]) if "--runs" in argv else 1
    keep = Path(argv[argv.index("--keep") + 1]) if "--keep" in argv else None
    vehicle = load_vehicle(CONFIG)
    with TemporaryDirectory() as tmp:
        base = keep or Path(tmp)
        for autopilot in chosen:
            for run in range(runs):
                log_dir = base / f"{autopilot}-{run}"
                with running_sitl(autopilot, SLOTS[autopilot]) as sitl:
                    code, wall = fly(path_csv, CONFIG, log_dir, "--link", sitl.link,
                                     "--autopilot", autopilot)
                line = summary(f"{autopilot} SITL ({sitl.speedup:g}x)", log_dir, code, wall,
                               path_csv, vehicle)
                print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
