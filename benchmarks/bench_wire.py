"""Wire fast-path microbenchmark: CPU per message of the flight client's reader and
per setpoint of its stream, pymavlink's path against link.wire's fast paths.

Reader: for each hot kind, 2,000 frames with flight-like values (pymavlink's
encode+pack) go through what the reader thread does with one datagram after
``recvfrom``: ``_decode_whole_frame`` + ``Wire._handle`` (pymavlink's path) or
``_decode_fast_frame`` + ``Wire._handle_fast``: decode, count, tlog record (to a temp
file), bound-system filter, events to one listener. The socket wait is not in it.
"mix" weights the kinds as the 201 s demo dry run at --speedup 1 received them.

Sender: ``send_position_target`` (the three masks in turn) through a udpout Wire to a
local socket, with a tlog: pymavlink's encode+pack+send (``_SETPOINT`` off) or the
fast pack; sendto is in both.

Each number is the median of REPEATS runs, in microseconds per message of one thread's
CPU time. Run: python benchmarks/bench_wire.py
"""

from __future__ import annotations

import math
import os
import random
import socket
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

os.environ["MAVLINK20"] = "1"
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from link import wire  # noqa: E402

FRAMES_PER_KIND = 2000
SETPOINTS = 3000
REPEATS = 9
LOOP_REPEATS = 3
BURST = 10  # datagrams sent back to back in the reader-loop run
BURST_GAP_S = 0.002
DEMO_COUNTS = {  # messages of each kind fly-mission received in the 201 s demo dry run
    "ATTITUDE": 3351, "GIMBAL_DEVICE_ATTITUDE_STATUS": 3310, "LOCAL_POSITION_NED": 3301,
    "HEARTBEAT": 1008, "SYS_STATUS": 671, "EXTENDED_SYS_STATE": 671,
    "ESTIMATOR_STATUS": 671, "BATTERY_STATUS": 336, "MISSION_CURRENT": 336,
    "GIMBAL_MANAGER_STATUS": 168, "HOME_POSITION": 165, "COMMAND_ACK": 70,
}


def _flight_like(rng: random.Random) -> dict[str, list[bytes]]:
    """Frames as PX4 (sim-vehicle's PX4 flavour) sends them: system 1, autopilot 1,
    gimbal device 154 for its attitude."""
    ap = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    gimbal = mav.MAVLink(None, srcSystem=1, srcComponent=154)
    u = rng.uniform
    makers: dict[str, Callable[[int], bytes]] = {
        "LOCAL_POSITION_NED": lambda t: ap.local_position_ned_encode(
            t, u(-50, 50), u(-50, 50), u(-30, 0), u(-3, 3), u(-3, 3), u(-1, 1)).pack(ap),
        "ATTITUDE": lambda t: ap.attitude_encode(
            t, u(-0.1, 0.1), u(-0.1, 0.1), u(-3, 3), u(-0.5, 0.5), u(-0.5, 0.5),
            u(-0.5, 0.5)).pack(ap),
        "GIMBAL_DEVICE_ATTITUDE_STATUS": lambda t: gimbal.gimbal_device_attitude_status_encode(
            0, 0, t, 12, [math.cos(0.2), 0.0, -math.sin(0.2), 0.0], math.nan, math.nan,
            math.nan, 0, math.nan, math.nan, 0).pack(gimbal),
        "HEARTBEAT": lambda t: ap.heartbeat_encode(2, 12, 157, 393216, 4, 3).pack(ap),
        "SYS_STATUS": lambda t: ap.sys_status_encode(
            0x3FFFFF, 0x3FFFFF, 0x3FFFFF, 300, 16000, 1200, 80, 0, 0, 0, 0, 0, 0, 0, 0,
            0).pack(ap),
        "EXTENDED_SYS_STATE": lambda t: ap.extended_sys_state_encode(0, 2).pack(ap),
        "ESTIMATOR_STATUS": lambda t: ap.estimator_status_encode(
            t * 1000, 831, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0, 0.5, 0.8).pack(ap),
        "BATTERY_STATUS": lambda t: ap.battery_status_encode(
            0, 1, 1, 2500, [16000] + [65535] * 9, 1200, -1, -1, 80).pack(ap),
        "MISSION_CURRENT": lambda t: ap.mission_current_encode(3, 10, 2, 1).pack(ap),
        "GIMBAL_MANAGER_STATUS": lambda t: ap.gimbal_manager_status_encode(
            t, 12, 154, 255, 190, 0, 0).pack(ap),
        "HOME_POSITION": lambda t: ap.home_position_encode(
            473977420, 85455940, 488000, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0,
            0.0, t * 1000).pack(ap),
        "COMMAND_ACK": lambda t: ap.command_ack_encode(511, 0, 0, 0, 255, 190).pack(ap),
    }
    frames = {}
    for name, make in makers.items():
        batch = []
        for i in range(FRAMES_PER_KIND):
            batch.append(make(100_000 + 33 * i))
            ap.seq = gimbal.seq = (ap.seq + 1) % 256
        frames[name] = batch
    return frames


def _bound_wire(tlog: Path) -> wire.Wire:
    link = wire.Wire("udpin:127.0.0.1:0", tlog)
    link.bind(1, frozenset({1, 154, 100}))
    link.listen(lambda event: None)
    return link


def _cpu_per_item_us(run: Callable[[], int]) -> float:
    """Median over REPEATS of ``run``'s thread CPU time per item it reports."""
    samples = []
    for _ in range(REPEATS):
        start = time.thread_time()
        count = run()
        samples.append((time.thread_time() - start) / count * 1e6)
    return statistics.median(samples)


def bench_reader(tmp: Path) -> dict[str, tuple[float, float]]:
    """{kind: (pymavlink path us, fast path us)} per message."""
    frames = _flight_like(random.Random(1))
    link = _bound_wire(tmp / "reader.tlog")
    mav_ = link._conn.mav
    out = {}
    try:
        for name, batch in frames.items():
            kind = wire._FAST_KINDS[getattr(mav, f"MAVLINK_MSG_ID_{name}")]

            def slow(batch=batch) -> int:
                for frame in batch:
                    link._handle(wire._decode_whole_frame(mav_, frame))
                return len(batch)

            def fast(batch=batch, kind=kind) -> int:
                for frame in batch:
                    link._handle_fast(kind, frame, wire._decode_fast_frame(mav_, kind, frame))
                return len(batch)

            out[name] = (_cpu_per_item_us(slow), _cpu_per_item_us(fast))
    finally:
        link.close()
    return out


def _reader_run(tmp: Path, fast: bool, frames: list[bytes]) -> float:
    """Reader-thread CPU per message (us) for ``frames`` sent as datagrams in bursts of
    BURST, the reader going idle (select) in between as it does in flight."""
    kept = wire._FAST_KINDS
    if not fast:
        wire._FAST_KINDS = {}  # read once, when the reader starts
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    link = wire.Wire("udpin:127.0.0.1:0", tmp / f"loop-{fast}.tlog")
    try:
        link.listen(lambda event: None)
        link.start()
        wire._FAST_KINDS = kept
        address = link._conn.port.getsockname()
        mav_ = link._conn.mav
        sender.sendto(frames[0], address)
        _wait(lambda: link.stats.received == 1)
        link.bind(1, frozenset({1, 154, 100}))
        clock = time.pthread_getcpuclockid(link._reader.ident)
        start = time.clock_gettime(clock)
        total = mav_.total_bytes_received
        for at in range(0, len(frames), BURST):
            for frame in frames[at:at + BURST]:
                sender.sendto(frame, address)
                total += len(frame)
            time.sleep(BURST_GAP_S)
        _wait(lambda: mav_.total_bytes_received == total)
        time.sleep(0.05)  # the last burst's events and the idle callback
        return (time.clock_gettime(clock) - start) / len(frames) * 1e6
    finally:
        wire._FAST_KINDS = kept
        link.close()
        sender.close()


def _wait(predicate: Callable[[], bool], timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError("the reader did not get through the datagrams")
        time.sleep(0.001)


def bench_reader_loop(tmp: Path) -> tuple[float, float]:
    """(pymavlink path us, fast path us): the reader thread's CPU per message, recvfrom
    and select included, for one demo flight's mix of frames."""
    frames = _flight_like(random.Random(3))
    mix = [frame for name, count in DEMO_COUNTS.items() for frame in frames[name][:count]]
    random.Random(4).shuffle(mix)
    slow, fast = [], []
    for _ in range(LOOP_REPEATS):
        slow.append(_reader_run(tmp, False, mix))
        fast.append(_reader_run(tmp, True, mix))
    return statistics.median(slow), statistics.median(fast)


def bench_sender(tmp: Path) -> tuple[float, float]:
    """(pymavlink path us, fast path us) per setpoint."""
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    link = wire.Wire(f"udpout:127.0.0.1:{sink.getsockname()[1]}", tmp / "sender.tlog")
    link.bind(1, frozenset({1}))
    rng = random.Random(2)
    calls = []
    for i in range(SETPOINTS):
        vel = (rng.uniform(-2, 2), rng.uniform(-2, 2), 0.1) if i % 3 else None
        acc = (0.1, -0.1, 0.0) if i % 3 == 2 else None
        calls.append((i * 0.05, rng.uniform(-50, 50), rng.uniform(-50, 50), -12.0,
                      rng.uniform(-3, 3), vel, acc))

    def send() -> int:
        for call in calls:
            link.send_position_target(*call)
        return len(calls)

    try:
        fast = _cpu_per_item_us(send)
        kept = wire._SETPOINT
        wire._SETPOINT = None  # pymavlink's encode + pack + send
        try:
            slow = _cpu_per_item_us(send)
        finally:
            wire._SETPOINT = kept
    finally:
        link.close()
        sink.close()
    return slow, fast


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = Path(tmp_dir)
        reader = bench_reader(tmp)
        loop = bench_reader_loop(tmp)
        sender = bench_sender(tmp)
    print(f"load average {os.getloadavg()[0]:.2f}, median of {REPEATS}, "
          f"us of CPU per message")
    print(f"{'message':32s} {'pymavlink':>10s} {'fast':>8s} {'ratio':>6s}")
    for name, (slow, fast) in reader.items():
        print(f"{name:32s} {slow:10.1f} {fast:8.1f} {slow / fast:6.1f}")
    total = sum(DEMO_COUNTS.values())
    slow_mix = sum(reader[n][0] * c for n, c in DEMO_COUNTS.items()) / total
    fast_mix = sum(reader[n][1] * c for n, c in DEMO_COUNTS.items()) / total
    print(f"{'mix (demo dry run)':32s} {slow_mix:10.1f} {fast_mix:8.1f} "
          f"{slow_mix / fast_mix:6.1f}")
    print(f"{'reader thread, mix, over UDP':32s} {loop[0]:10.1f} {loop[1]:8.1f} "
          f"{loop[0] / loop[1]:6.1f}")
    print(f"{'send_position_target':32s} {sender[0]:10.1f} {sender[1]:8.1f} "
          f"{sender[0] / sender[1]:6.1f}")


if __name__ == "__main__":
    main()
