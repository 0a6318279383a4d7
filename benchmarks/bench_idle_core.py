"""What an idle core costs the flight client: one 1x dry run per neighbour, flight CPU.

The client at 1x is idle between messages (some 45 wake-ups a second: the reader, the
setpoint stream, the flight's waits). This flies the demo mission at 1x with sim-vehicle
(PX4 flavour, ``--ideal``) pinned to core 0 and fly-mission pinned to core 1, next to a
``nice 19`` busy loop on

- ``none``: nothing (the client's core idles between its wake-ups, as in every other
  benchmark here);
- ``other``: core 0 (with the simulator);
- ``same``: core 1, the client's (which then never idles; the loop only gets the time
  the client leaves, so the client's own CPU time is its own work)

and prints the client's flight CPU (``session_end.client_cpu_s``) and its whole-process
user and system seconds. Needs two cores and ``out/plan/path.csv`` (``make demo``).

    python benchmarks/bench_idle_core.py                  # none, other, same; once each
    python benchmarks/bench_idle_core.py --repeats 3 --neighbours none,same
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SPIN = "while True: pass"


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _pinned(core: int):
    return lambda: os.sched_setaffinity(0, {core})


def _fly(path: Path, config: str, neighbour: str) -> tuple[float, float, float, int]:
    """(flight CPU s, user s, system s, captures) of one 1x dry run beside ``neighbour``."""
    port = _free_port()
    sim = subprocess.Popen([str(BIN / "sim-vehicle"), "--link", f"udpout:127.0.0.1:{port}",
                            "--autopilot", "px4", "--ideal", "--config", config,
                            "--duration", "600"], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, preexec_fn=_pinned(0), cwd=ROOT)
    spinner = None
    if neighbour != "none":
        spinner = subprocess.Popen(["nice", "-n", "19", sys.executable, "-c", SPIN],
                                   preexec_fn=_pinned(1 if neighbour == "same" else 0))
    try:
        with tempfile.TemporaryDirectory() as log_dir:
            client = subprocess.Popen([str(BIN / "fly-mission"), str(path), "--config", config,
                                       "--link", f"udpin:127.0.0.1:{port}",
                                       "--log-dir", log_dir], stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, preexec_fn=_pinned(1),
                                      cwd=ROOT)
            _, _, usage = os.wait4(client.pid, 0)
            records = [json.loads(line) for line in
                       (Path(log_dir) / "flight.jsonl").read_text().splitlines()]
    finally:
        for process in (spinner, sim):
            if process is not None:
                process.kill()
                process.wait()
    end = next(r for r in reversed(records) if r["event"] == "session_end")
    captures = sum(1 for r in records if r["event"] == "capture")
    return end["client_cpu_s"], usage.ru_utime, usage.ru_stime, captures


def main(argv: list[str] | None = None) -> int:
    """Fly once per neighbour and repeat; print the medians."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--path", type=Path, default=ROOT / "out" / "plan" / "path.csv")
    parser.add_argument("--config", default="configs/demo.yaml")
    parser.add_argument("--neighbours", default="none,other,same")
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args(argv)
    if len(os.sched_getaffinity(0)) < 2:
        print("bench_idle_core: needs two cores", file=sys.stderr)
        return 2
    neighbours = args.neighbours.split(",")
    runs: dict[str, list[tuple[float, float, float, int]]] = {n: [] for n in neighbours}
    for repeat in range(args.repeats):
        for neighbour in neighbours:  # alternating, so that the machine's hour is shared
            run = _fly(args.path, args.config, neighbour)
            runs[neighbour].append(run)
            print(f"run {repeat + 1} {neighbour}: flight CPU {run[0]:.2f} s, user {run[1]:.2f} s,"
                  f" system {run[2]:.2f} s, {run[3]} captures", flush=True)
    print(f"\nmedians of {args.repeats} (load average {os.getloadavg()[0]:.1f} at the end)")
    print(f"{'busy loop':10s} {'flight CPU s':>12s} {'user s':>7s} {'system s':>8s}")
    for neighbour, rows in runs.items():
        print(f"{neighbour:10s} {statistics.median(r[0] for r in rows):12.2f} "
              f"{statistics.median(r[1] for r in rows):7.2f} "
              f"{statistics.median(r[2] for r in rows):8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
