"""Benchmark of the flight client: dry-run wall time, setpoint jitter, client CPU.

Runs ``fly-mission --dry-run`` (the real sim-vehicle as its own process on loopback)
at speed-ups 1, 10 and 50 and prints, per run: the simulated mission time T (the
simulator's clock from start to stop, from its state log), the wall time, the target
``T/20 + 5 s`` at 50x, the setpoint interval statistics at 20 Hz and the client's CPU
seconds (``client_cpu_s`` of the flight log's session_end record).

Setpoint intervals are read from the client's ``flight.tlog``: the microsecond
timestamps of the outgoing SET_POSITION_TARGET_LOCAL_NED frames, converted to the
vehicle's clock (multiplied by the speed-up), so an interval of 50 ms is nominal at
every speed-up. The tlog is parsed here by hand (8-byte timestamp + MAVLink 2 frame):
pymavlink stays inside link/ and sim/.

    python benchmarks/bench_flight.py            # all three speed-ups
    python benchmarks/bench_flight.py --quick    # 10x and 50x only
"""

from __future__ import annotations

import argparse
import json
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SMALL_PATH = ROOT / "tests" / "integration" / "data" / "small_path.csv"
SHORT_PATH_TEXT = """x,y,z,yaw,hold_s,capture
12.0,9.5,1.5,0.0,0,0
12.0,9.0,1.8,0.0,1.0,1
12.5,9.0,1.8,0.0,1.0,1
"""
CONFIG = ROOT / "configs" / "vehicle.yaml"
SET_POSITION_TARGET_LOCAL_NED = 84
GCS_SYSTEM_ID = 255


def setpoint_times_s(tlog: Path) -> list[float]:
    """Wall timestamps (s) of our outgoing SET_POSITION_TARGET_LOCAL_NED frames."""
    data = tlog.read_bytes()
    out: list[float] = []
    i = 0
    while i + 8 + 12 <= len(data):
        (usec,) = struct.unpack(">Q", data[i:i + 8])
        start = i + 8
        magic = data[start]
        if magic == 0xFD:
            length, incompat = data[start + 1], data[start + 2]
            sysid = data[start + 5]
            msgid = int.from_bytes(data[start + 7:start + 10], "little")
            size = 10 + length + 2 + (13 if incompat & 1 else 0)
        elif magic == 0xFE:
            length = data[start + 1]
            sysid = data[start + 3]
            msgid = data[start + 5]
            size = 6 + length + 2
        else:
            i += 1  # not a record boundary (should not happen in our own tlog)
            continue
        if msgid == SET_POSITION_TARGET_LOCAL_NED and sysid == GCS_SYSTEM_ID:
            out.append(usec / 1e6)
        i = start + size
    return out


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    k = min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))
    return ordered[k]


def run_once(speedup: float, path: Path, workdir: Path) -> dict:
    log_dir = workdir / f"log-{speedup:g}x"
    cmd = [sys.executable, "-m", "link.cli", str(path), "--dry-run", "--speedup",
           f"{speedup:g}", "--config", str(CONFIG), "--log-dir", str(log_dir)]
    started = time.monotonic()
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    wall = time.monotonic() - started
    if done.returncode != 0:
        raise SystemExit(f"bench_flight: dry run at {speedup:g}x failed "
                         f"({done.returncode}): {done.stderr.strip().splitlines()[-1:]}")
    states = [json.loads(line) for line in (log_dir / "sim_state.jsonl").read_text()
              .splitlines() if line.strip()]
    sim_s = max(r["t_s"] for r in states)
    end = [json.loads(line) for line in (log_dir / "flight.jsonl").read_text().splitlines()
           if line.strip()][-1]
    times = setpoint_times_s(log_dir / "flight.tlog")
    # the stream's steady part: between the first and last setpoint
    intervals_ms = [(b - a) * 1000.0 * speedup for a, b in zip(times, times[1:], strict=False)]
    jitter_ms = [abs(x - 50.0) for x in intervals_ms]
    return {
        "speedup": speedup, "path": path.name, "sim_s": sim_s, "wall_s": wall,
        "target_s": sim_s / 20 + 5 if speedup >= 50 else None,
        "setpoints": len(times),
        "interval_median_ms": statistics.median(intervals_ms),
        "interval_p99_ms": _percentile(intervals_ms, 99),
        "jitter_p99_ms": _percentile(jitter_ms, 99),
        "cpu_s": end.get("client_cpu_s"), "captures": end.get("captures"),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip the 1x run")
    parser.add_argument("--path", type=Path, default=None,
                        help="fly this path.csv at every speed-up (e.g. the demo plan, "
                             "out/plan/path.csv) instead of the small test missions")
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        short = work / "short_path.csv"
        short.write_text(SHORT_PATH_TEXT)
        if args.path is not None:
            plan = [(speedup, args.path) for speedup in ((10.0, 50.0) if args.quick
                                                         else (1.0, 10.0, 50.0))]
        else:
            plan = [] if args.quick else [(1.0, short)]
            plan += [(10.0, SMALL_PATH), (50.0, SMALL_PATH)]
        for speedup, path in plan:
            rows.append(run_once(speedup, path, work))
    header = (f"{'speed-up':>8} {'mission':>16} {'T sim (s)':>9} {'wall (s)':>8} "
              f"{'target (s)':>10} {'setpoints':>9} {'interval med/p99 (ms)':>22} "
              f"{'|jitter| p99 (ms)':>17} {'client CPU (s)':>14} {'CPU/wall':>8}")
    print(header)
    for r in rows:
        target = "-" if r["target_s"] is None else f"{r['target_s']:.1f}"
        cpu = r["cpu_s"] or 0.0
        print(f"{r['speedup']:>7g}x {r['path']:>16} {r['sim_s']:9.1f} {r['wall_s']:8.2f} "
              f"{target:>10} {r['setpoints']:9d} "
              f"{r['interval_median_ms']:10.2f} / {r['interval_p99_ms']:8.2f} "
              f"{r['jitter_p99_ms']:17.2f} {cpu:14.2f} {cpu / r['wall_s']:8.0%}")
    fast = [r for r in rows if r["target_s"] is not None]
    for r in fast:
        verdict = "meets" if r["wall_s"] <= r["target_s"] else "MISSES"
        print(f"{r['speedup']:g}x: wall {r['wall_s']:.2f} s vs target {r['target_s']:.2f} s "
              f"({verdict}); ratio T/wall = {r['sim_s'] / r['wall_s']:.1f}")
    one = [r for r in rows if r["speedup"] == 1.0]
    for r in one:
        verdict = "meets" if r["jitter_p99_ms"] <= 10.0 else "MISSES"
        print(f"1x setpoint jitter p99 {r['jitter_p99_ms']:.2f} ms (target <= 10 ms: {verdict})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
