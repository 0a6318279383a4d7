"""Where the flight client's CPU goes: cProfile of every thread of one dry run.

Runs ``fly-mission --dry-run`` in this process (the sim-vehicle is its own process, as
always) with a cProfile profiler in each thread (the main thread, the MAVLink reader, the
setpoint stream, the GCS heartbeat), timed by ``time.thread_time`` so that the numbers
are CPU seconds of that thread, not time spent blocked. Prints the CPU seconds per
thread and the functions with the most own CPU time over all threads; ``--out FILE``
also writes the merged pstats for ``python -m pstats`` or snakeviz. Profiling slows
each Python call down, so read the shares, not the absolute seconds.

    python benchmarks/profile_flight.py --path out/plan/path.csv --speedup 20
    python benchmarks/profile_flight.py --speedup 1 --sim-arg=--ideal   # the still stub
    python benchmarks/profile_flight.py --speedup 1 --sim-arg=--ideal --no-profile

``--no-profile`` also prints each thread's voluntary context switches (its wake-ups, from
``/proc/self/task/TID/status``; Linux only): CPU per wake-up tells a cost per message
from a cost per wake-up.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    """Profile one dry run and print the summary."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--path", type=Path, default=ROOT / "out" / "plan" / "path.csv",
                        help="the path.csv to fly (default: out/plan/path.csv, the demo)")
    parser.add_argument("--config", default=str(ROOT / "configs" / "demo.yaml"))
    parser.add_argument("--speedup", type=float, default=20.0)
    parser.add_argument("--top", type=int, default=30, help="functions to list")
    parser.add_argument("--out", type=Path, default=None, help="write the merged pstats")
    parser.add_argument("--sim-arg", action="append", default=[], metavar="ARG",
                        help="pass ARG to sim-vehicle, e.g. --sim-arg=--ideal (repeatable)")
    parser.add_argument("--no-profile", action="store_true",
                        help="no cProfile: only each thread's own CPU seconds "
                             "(time.thread_time at its end), not inflated")
    args = parser.parse_args(argv)
    if args.no_profile:
        return _thread_times(args)

    per_thread: list[tuple[str, cProfile.Profile]] = []
    original_run = threading.Thread.run

    def profiled_run(self: threading.Thread) -> None:
        profile = cProfile.Profile(time.thread_time)
        per_thread.append((self.name, profile))
        profile.enable()
        try:
            original_run(self)
        finally:
            profile.disable()

    threading.Thread.run = profiled_run  # type: ignore[method-assign]
    main_profile = cProfile.Profile(time.thread_time)
    with tempfile.TemporaryDirectory() as tmp:
        main_profile.enable()
        from link import cli  # imports are part of what the client costs

        code = cli.main([str(args.path), "--config", args.config, "--dry-run",
                         "--speedup", f"{args.speedup:g}", "--log-dir", tmp,
                         *(f"--sim-arg={arg}" for arg in args.sim_arg)])
        main_profile.disable()
    threading.Thread.run = original_run  # type: ignore[method-assign]
    print(f"\nexit {code}; CPU seconds per thread (profiled, so inflated):")
    totals: dict[str, float] = {}
    for name, profile in [("main", main_profile), *per_thread]:
        stats = pstats.Stats(profile)
        key = name.split(" ")[0]
        totals[key] = totals.get(key, 0.0) + stats.total_tt
    for name, seconds in sorted(totals.items(), key=lambda kv: -kv[1]):
        print(f"  {name:24s} {seconds:7.3f}")
    merged = pstats.Stats(main_profile)
    for _, profile in per_thread:
        merged.add(profile)
    print(f"  {'all':24s} {merged.total_tt:7.3f}\n")
    merged.sort_stats("tottime").print_stats(args.top)
    if args.out is not None:
        merged.dump_stats(args.out)
    return code


def _thread_times(args: argparse.Namespace) -> int:
    """One dry run with each thread's CPU seconds taken as it ends (and the main
    thread's before and after the flight's imports)."""
    cpu: dict[str, float] = {}
    switches: dict[str, int] = {}
    lock = threading.Lock()
    original_run = threading.Thread.run

    def timed_run(self: threading.Thread) -> None:
        try:
            original_run(self)
        finally:
            key = self.name.split(" ")[0]
            woken = _voluntary_switches()
            with lock:
                cpu[key] = cpu.get(key, 0.0) + time.thread_time()
                switches[key] = switches.get(key, 0) + woken

    threading.Thread.run = timed_run  # type: ignore[method-assign]
    start = time.thread_time()
    with tempfile.TemporaryDirectory() as tmp:
        from link import cli

        imported = time.thread_time()
        code = cli.main([str(args.path), "--config", args.config, "--dry-run",
                         "--speedup", f"{args.speedup:g}", "--log-dir", tmp,
                         *(f"--sim-arg={arg}" for arg in args.sim_arg)])
        done = time.thread_time()
    threading.Thread.run = original_run  # type: ignore[method-assign]
    cpu["main (imports)"] = imported - start
    cpu["main (run)"] = done - imported
    switches["main (run)"] = _voluntary_switches()
    print(f"\nexit {code}; CPU seconds and voluntary context switches per thread:")
    for name, seconds in sorted(cpu.items(), key=lambda kv: -kv[1]):
        woken = switches.get(name)
        per = "" if not woken else f" {woken:7d}  {seconds / woken * 1e6:6.0f} us a wake-up"
        print(f"  {name:24s} {seconds:7.3f}{per}")
    print(f"  {'all':24s} {sum(cpu.values()):7.3f}")
    return code


def _voluntary_switches() -> int:
    """The calling thread's voluntary context switches so far (0 where /proc lacks them)."""
    try:
        status = Path(f"/proc/self/task/{threading.get_native_id()}/status").read_text()
    except OSError:
        return 0
    for line in status.splitlines():
        if line.startswith("voluntary_ctxt_switches:"):
            return int(line.split()[1])
    return 0


if __name__ == "__main__":
    sys.exit(main())
