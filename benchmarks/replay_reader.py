"""The flight client's reader in situ: a recorded flight's messages replayed at their times.

Sends the vehicle's messages of a ``.tlog`` (every system but ours, 255) over loopback
UDP at the times they were logged, from another process, into a real ``Wire`` with the
listeners a flight has (``Telemetry``, ``Commander``, ``CameraClient``, ``GimbalClient``),
and prints the reader thread's CPU per message. ``--flood`` sends them back to back
instead (the reader's cost with hot caches); ``--bare`` leaves the listeners out;
``--batch-hz F`` reads the socket only F times a second (the wake-ups saved by batching,
at the price of up to 1/F s of latency).

Why: the reader's CPU per message in a dry run was 6-10 times what a microbenchmark of
the same code gives (benchmarks/bench_wire.py); this tells wake-ups, caches and listeners
apart on the machine at hand.

    python benchmarks/replay_reader.py /path/to/flight.tlog --seconds 20
    python benchmarks/replay_reader.py /path/to/flight.tlog --batch-hz 20
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import sys
import threading
import time
import types
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pymavlink import mavutil  # noqa: E402

from link import wire  # noqa: E402
from link.camera import CameraClient  # noqa: E402
from link.commands import Commander  # noqa: E402
from link.gimbal import GimbalClient  # noqa: E402
from link.telemetry import Telemetry  # noqa: E402

GCS_SYSTEM_ID = 255


def vehicle_frames(tlog: Path, seconds: float) -> list[tuple[float, bytes]]:
    """(s after the first, frame bytes) of the vehicle's messages in the first
    ``seconds`` after the first 1,000 (the connection's set-up)."""
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    frames = []
    while (msg := log.recv_match()) is not None:
        if msg.get_srcSystem() != GCS_SYSTEM_ID:
            frames.append((msg._timestamp, bytes(msg.get_msgbuf())))
    frames = frames[1000:]
    t0 = frames[0][0]
    return [(t - t0, b) for t, b in frames if t - t0 < seconds]


def replay_once(frames: list[tuple[float, bytes]], *, flood: bool, bare: bool,
                batch_hz: float | None) -> float:
    """The reader thread's CPU microseconds per message for one replay."""
    cpu: dict[str, float] = {}
    original_run = threading.Thread.run

    def timed_run(self: threading.Thread) -> None:
        try:
            original_run(self)
        finally:
            cpu[self.name] = time.thread_time()

    threading.Thread.run = timed_run  # type: ignore[method-assign]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    link = wire.Wire(f"udpin:127.0.0.1:{port}", None)
    if not bare:
        telemetry = Telemetry(link)
        commander = Commander(link, telemetry.clock, 0.5, 3)
        CameraClient(link, commander, telemetry.clock, component_id=100, on_autopilot=False,
                     timeout_s=1.0, retries=1)
        GimbalClient(link, commander, telemetry.clock, autopilot="px4")
    saved_select = wire.select
    if batch_hz is not None:
        period = 1.0 / batch_hz
        due = [time.monotonic()]

        def batched_select(r, w, x, timeout=None):  # wakes on its timer only
            now = time.monotonic()
            due[0] = max(due[0] + period, now)
            time.sleep(due[0] - now)
            return list(r), [], []

        wire.select = types.SimpleNamespace(select=batched_select)
    link.start()
    pid = os.fork()
    if pid == 0:  # the vehicle: another process, as in a dry run
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            start = time.monotonic()
            for t, frame in frames:
                delay = start + t - time.monotonic()
                if delay > 0 and not flood:
                    time.sleep(delay)
                tx.sendto(frame, ("127.0.0.1", port))
        os._exit(0)
    os.waitpid(pid, 0)
    time.sleep(0.3)
    link.close()
    wire.select = saved_select
    threading.Thread.run = original_run  # type: ignore[method-assign]
    return cpu.get("mavlink-reader", 0.0) / max(1, link.stats.received) * 1e6


def main(argv: list[str] | None = None) -> int:
    """Replay and print the reader's CPU per message (median of the repeats)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tlog", type=Path)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--flood", action="store_true")
    parser.add_argument("--bare", action="store_true")
    parser.add_argument("--batch-hz", type=float, default=None)
    args = parser.parse_args(argv)
    frames = vehicle_frames(args.tlog, args.seconds)
    runs = [replay_once(frames, flood=args.flood, bare=args.bare, batch_hz=args.batch_hz)
            for _ in range(args.repeats)]
    load = os.getloadavg()[0]
    print(f"{len(frames)} messages over {args.seconds:g} s; reader CPU per message "
          f"(us): median {statistics.median(runs):.1f}, runs "
          f"{', '.join(f'{r:.1f}' for r in runs)}; load average {load:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
