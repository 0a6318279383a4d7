"""Simulator benchmark: highest speed-up that keeps the telemetry rates under a 20 Hz
setpoint stream, and CPU use at 1x.

For each speed-up the real sim-vehicle runs for a fixed span of simulated time while this
script streams SET_POSITION_TARGET_LOCAL_NED at 20 simulated Hz and counts what arrives.
"Keeps its rates" = every stream (LOCAL_POSITION_NED 30 Hz, GLOBAL_POSITION_INT 10 Hz,
ATTITUDE 10 Hz, HEARTBEAT 1 Hz) reaches >= 95 % of its rate in simulated time and the
vehicle saw >= 95 % of the setpoints. Run: python benchmarks/bench_sim.py
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SIM_SPAN_S = 20.0
EXPECTED_HZ = {"LOCAL_POSITION_NED": 30.0, "GLOBAL_POSITION_INT": 10.0, "ATTITUDE": 10.0,
               "HEARTBEAT": 1.0}
NAMES = {getattr(mavlink, f"MAVLINK_MSG_ID_{n}"): n for n in EXPECTED_HZ}
SPEEDUPS = (1, 10, 25, 50, 75, 100, 150, 200, 300)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run(speedup: float, span_s: float = SIM_SPAN_S) -> dict[str, float]:
    """One run: rates achieved (fraction of expected) and CPU share of one core."""
    port = _free_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)  # the counter must not drop
    sock.settimeout(0.2)
    log = Path(tempfile.mkdtemp()) / "state.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "--link",
                             f"udpout:127.0.0.1:{port}", "--speedup", str(speedup),
                             "--estimate-delay", "0", "--state-log-rate", "0",
                             "--state-log", str(log)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    packer = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    setpoint = packer.set_position_target_local_ned_encode(
        0, 1, 1, 1, 2552, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack(packer)
    counts: dict[str, list[int]] = {k: [] for k in EXPECTED_HZ}
    peer: list[tuple[str, int]] = []
    stop = threading.Event()
    sent = [0]
    received = [0]

    def stream() -> None:
        period = 0.05 / speedup
        nxt = time.monotonic()
        while not stop.is_set():
            if peer:
                sock.sendto(setpoint, peer[0])
                sent[0] += 1
            nxt += period
            delay = nxt - time.monotonic()
            if delay > 0:
                time.sleep(delay)  # behind schedule: send the next one at once (catch up)

    streamer = threading.Thread(target=stream, daemon=True)
    try:
        t_start = time.monotonic()
        streamer.start()
        wall_span = span_s / speedup
        t_end = None
        cpu0 = wall0 = None
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except TimeoutError:
                continue
            received[0] += 1
            if not peer:
                peer.append(addr)
                t_end = time.monotonic() + wall_span + 1.0
                cpu0, wall0 = _cpu_s(proc.pid), time.monotonic()
            # Decode only the header (and time_boot_ms, the first payload field): a full
            # pymavlink parse per datagram would make this counter the bottleneck.
            if len(data) < 12 or data[0] != 0xFD or data[6] != 1:
                continue
            name = NAMES.get(data[7] | data[8] << 8 | data[9] << 16)
            if name is None:
                continue
            if name == "HEARTBEAT":
                counts[name].append(time.monotonic_ns())
            else:
                payload = data[10:10 + data[1]]  # MAVLink 2 trims trailing zero bytes
                stamp = int.from_bytes(payload[:4].ljust(4, b"\0"), "little")
                counts[name].append(int(stamp * 1e6 / speedup))
            if time.monotonic() > t_end:
                break
        cpu = (_cpu_s(proc.pid) - cpu0) / (time.monotonic() - wall0)
        stop.set()
        stop_setpoints_s = (time.monotonic() - t_start) * speedup
        streamer.join()
    finally:
        proc.terminate()
        proc.wait(5)
        sock.close()
    records = [json.loads(line) for line in log.read_text().splitlines()]
    shutil.rmtree(log.parent)
    stop_record = records[-1]
    first_setpoint_s = (wall0 - t_start) * speedup
    result: dict[str, float] = {"cpu": cpu}
    for name, stamps in counts.items():
        if len(stamps) < 2:
            result[name] = 0.0
            continue
        # Rate over the central window of the run, converted to simulated time.
        span_wall = (stamps[-1] - stamps[0]) / 1e9
        result[name] = (len(stamps) - 1) / (span_wall * speedup) / EXPECTED_HZ[name]
    # Setpoints the vehicle received per simulated second, while the stream ran.
    result["setpoints_sent_hz"] = stop_record["datagrams_received"] / max(
        1e-9, stop_setpoints_s - first_setpoint_s)
    result["delivered"] = received[0] / max(1, stop_record["datagrams_sent"])
    return result


def main() -> int:
    """Print the table and the verdict."""
    cpu_model = next((line.split(":", 1)[1].strip() for line in
                      Path("/proc/cpuinfo").read_text().splitlines()
                      if line.startswith("model name")), platform.processor())
    print(f"machine: {os.cpu_count()} CPUs, {cpu_model}, Python {platform.python_version()}")
    print(f"{'speed-up':>8} {'LPN 30Hz':>9} {'GPI 10Hz':>9} {'ATT 10Hz':>9} {'HB 1Hz':>7} "
          f"{'setpoints/s(sim)':>16} {'CPU %':>6}  ok")
    best = 0.0
    for speedup in SPEEDUPS:
        r = run(speedup, SIM_SPAN_S if speedup > 1 else 10.0)
        ok = all(r[k] >= 0.95 for k in EXPECTED_HZ) and r["setpoints_sent_hz"] >= 19.0
        print(f"{speedup:>8} {r['LOCAL_POSITION_NED']:>8.0%} {r['GLOBAL_POSITION_INT']:>8.0%} "
              f"{r['ATTITUDE']:>8.0%} {r['HEARTBEAT']:>6.0%} {r['setpoints_sent_hz']:>16.1f} "
              f"{r['cpu'] * 100:>6.1f}  {'yes' if ok else 'NO'}  (delivered {r['delivered']:.1%})")
        if ok:
            best = speedup
        elif speedup > 50:
            break
    print(f"highest speed-up keeping all rates: {best:g}x (required: 50x)")
    return 0 if best >= 50 else 1


if __name__ == "__main__":
    sys.exit(main())
