"""Dry-run speed of the demo mission: client CPU, sim-vehicle CPU and the stretch of
simulated time at high speed-ups.

Runs ``fly-mission --dry-run`` (the real sim-vehicle as its own process on loopback, PX4
flavour) on the demo mission, the one ``make demo`` plans (``plan-mission --config
configs/demo.yaml``, planned here into a temporary folder unless ``--path`` is given),
at each speed-up, ``--repeats`` times, and prints medians per speed-up of:

- client CPU: user + system seconds of the fly-mission process, from the resource usage
  ``os.wait4`` returns for it, less the sim-vehicle's (which wait4 includes, the client
  having reaped it); and ``flight CPU``, the client's own count from its start of flight
  to its end (``session_end.client_cpu_s``: no imports, no planning check);
- sim CPU: user + system seconds of the sim-vehicle process (``/proc/PID/stat``, read
  every 20 ms until it exits; the last 20 ms may be missed);
- T sim: the simulator's clock from its start to its stop (its state log): connection,
  pre-flight, flight and landing;
- flight: arming to disarming on the vehicle's clock (the flight log's time_s);
- wall: the fly-mission process from start to exit, and T sim / wall (the effective
  speed-up);
- stretch: T sim and flight against the reference speed-up's medians (the first one
  given; default 1x).

``--against DIR`` flies every run also with the code in DIR (another checkout, e.g.
``git archive main``), runs alternating, and prints its table and the ratios: before and
after within one run of a shared machine.

    python benchmarks/bench_flight_speed.py                       # 1, 20, 50, 100; 3 runs
    python benchmarks/bench_flight_speed.py --speedups 10,100 --repeats 5
    python benchmarks/bench_flight_speed.py --against /tmp/main --speedups 20,100
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = "configs/demo.yaml"
CLK_TCK = os.sysconf("SC_CLK_TCK")


def _proc_cpu_s(pid: int) -> float | None:
    """user + system seconds of a live process (None: it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def _child_pid(parent: int, needle: bytes) -> int | None:
    """The pid of a child of ``parent`` whose command line contains ``needle``."""
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            if ppid == parent and needle in Path(f"/proc/{entry}/cmdline").read_bytes():
                return int(entry)
        except (OSError, ValueError, IndexError):
            continue
    return None


class _SimWatcher(threading.Thread):
    """Reads the sim-vehicle child's CPU seconds until it exits."""

    def __init__(self, client_pid: int) -> None:
        super().__init__(daemon=True)
        self.client_pid = client_pid
        self.cpu_s = 0.0
        self.done = threading.Event()

    def run(self) -> None:
        pid = None
        while not self.done.is_set():
            if pid is None:
                pid = _child_pid(self.client_pid, b"sim.cli")
            else:
                cpu = _proc_cpu_s(pid)
                if cpu is None:
                    return
                self.cpu_s = cpu
            time.sleep(0.02)


def plan_demo(tree: Path, out: Path) -> Path:
    """Plan the demo mission as ``make demo`` does; return its path.csv."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    done = subprocess.run([sys.executable, "-m", "planner.cli", "--config", CONFIG,
                           "--out", str(out)], cwd=tree, env=env, capture_output=True,
                          text=True, timeout=600)
    if done.returncode != 0:
        raise SystemExit(f"bench_flight_speed: plan-mission failed: {done.stderr[-400:]}")
    return out / "path.csv"


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def run_once(tree: Path, path: Path, speedup: float, log_dir: Path,
             sim_args: tuple[str, ...] = ()) -> dict:
    """One dry run of ``path`` at ``speedup`` with the code in ``tree``; ``sim_args`` go
    to sim-vehicle (fly-mission's ``--sim-arg``)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, "-m", "link.cli", str(path), "--config", CONFIG, "--dry-run",
           "--speedup", f"{speedup:g}", "--log-dir", str(log_dir)]
    cmd += [f"--sim-arg={arg}" for arg in sim_args]
    started = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=tree, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    watcher = _SimWatcher(proc.pid)
    watcher.start()
    stderr = proc.stderr.read()  # until the client closes it (at its exit)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.monotonic() - started
    proc.returncode = os.waitstatus_to_exitcode(status)
    watcher.done.set()
    watcher.join()
    if proc.returncode != 0:  # reported in the table (a failsafe at 100x is a result)
        tail = stderr.decode(errors="replace").strip().splitlines()[-1:]
        print(f"bench_flight_speed: {tree} at {speedup:g}x exited {proc.returncode}: "
              f"{tail}", file=sys.stderr)
    states = _records(log_dir / "sim_state.jsonl")
    flight = _records(log_dir / "flight.jsonl")
    end = flight[-1]
    armed = [r["time_s"] for r in flight if r.get("event") == "armed"]
    disarmed = [r["time_s"] for r in flight if r.get("event") == "disarmed"]
    total_cpu = usage.ru_utime + usage.ru_stime
    return {
        "speedup": speedup, "wall_s": wall,
        "sim_s": max(r["t_s"] for r in states),
        "flight_s": (disarmed[-1] - armed[0]) if armed and disarmed else float("nan"),
        "client_cpu_s": total_cpu - watcher.cpu_s, "sim_cpu_s": watcher.cpu_s,
        "flight_cpu_s": end.get("client_cpu_s") or float("nan"),
        "captures": (end.get("captures") if proc.returncode == 0
                     else f"{end.get('captures')} exit {proc.returncode}"),
        "received": end.get("wire", {}).get("received"), "exit": proc.returncode,
    }


def medians(rows: list[dict]) -> dict:
    """Per-key medians of the numeric fields of the completed runs at one speed-up (of
    all runs when none completed); ``captures`` lists every run's."""
    done = [r for r in rows if r["exit"] == 0] or rows
    out = {"speedup": rows[0]["speedup"], "n": len(done),
           "captures": "/".join(str(r["captures"]) for r in rows)}
    for key in ("wall_s", "sim_s", "flight_s", "client_cpu_s", "sim_cpu_s", "flight_cpu_s",
                "received"):
        out[key] = statistics.median(r[key] for r in done)
    return out


def print_table(title: str, table: list[dict]) -> None:
    """The medians, with the stretch against the first row (the reference)."""
    ref = table[0]
    print(f"\n{title} (medians of the completed runs, n = {', '.join(str(m['n']) for m in table)}; "
          f"stretch against {ref['speedup']:g}x)")
    print(f"{'speed-up':>8} {'client CPU s':>12} {'flight CPU s':>12} {'sim CPU s':>9} "
          f"{'T sim s':>8} {'flight s':>8} {'wall s':>7} {'T/wall':>6} {'stretch T':>9} "
          f"{'stretch flight':>14} {'msgs in':>7}  captures")
    for m in table:
        print(f"{m['speedup']:>7g}x {m['client_cpu_s']:12.2f} {m['flight_cpu_s']:12.2f} "
              f"{m['sim_cpu_s']:9.2f} {m['sim_s']:8.1f} {m['flight_s']:8.1f} "
              f"{m['wall_s']:7.2f} {m['sim_s'] / m['wall_s']:6.1f} "
              f"{m['sim_s'] / ref['sim_s'] - 1:+9.1%} "
              f"{m['flight_s'] / ref['flight_s'] - 1:+14.1%} {m['received']:7.0f}  "
              f"{m['captures']}")


def main(argv: list[str] | None = None) -> int:
    """Run the dry runs and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speedups", default="1,20,50,100",
                        help="comma-separated; the first is the reference (default 1,20,50,100)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per speed-up (default 3)")
    parser.add_argument("--path", type=Path, default=None,
                        help="fly this path.csv instead of planning the demo")
    parser.add_argument("--against", type=Path, default=None,
                        help="also fly with the code in this folder, alternating")
    parser.add_argument("--sim-arg", action="append", default=[], metavar="ARG",
                        help="pass ARG to sim-vehicle, e.g. --sim-arg=--ideal (repeatable)")
    args = parser.parse_args(argv)
    speedups = [float(s) for s in args.speedups.split(",")]
    trees = {"this tree": ROOT}
    if args.against is not None:
        trees["against"] = args.against.resolve()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        path = args.path.resolve() if args.path else plan_demo(ROOT, work / "plan")
        runs: dict[str, dict[float, list[dict]]] = {name: {s: [] for s in speedups}
                                                    for name in trees}
        for repeat in range(args.repeats):
            for speedup in speedups:
                for name, tree in trees.items():
                    log_dir = work / f"{name.replace(' ', '_')}-{speedup:g}x-{repeat}"
                    row = run_once(tree, path, speedup, log_dir, tuple(args.sim_arg))
                    runs[name][speedup].append(row)
                    print(f"{name} {speedup:g}x run {repeat + 1}: client CPU "
                          f"{row['client_cpu_s']:.2f} s, T sim {row['sim_s']:.1f} s, wall "
                          f"{row['wall_s']:.2f} s", file=sys.stderr, flush=True)
    load = os.getloadavg()
    print(f"demo mission {path.name}; sim-vehicle {' '.join(args.sim_arg) or '(defaults)'}; "
          f"load average {load[0]:.1f} at the end; {os.cpu_count()} CPUs")
    tables = {name: [medians(runs[name][s]) for s in speedups] for name in trees}
    for name, table in tables.items():
        print_table(f"{name}: {trees[name]}", table)
    if args.against is not None:
        print("\nratios this tree / against (medians)")
        print(f"{'speed-up':>8} {'client CPU':>10} {'sim CPU':>8} {'T sim':>6} {'wall':>6}")
        for now, then in zip(tables["this tree"], tables["against"], strict=True):
            print(f"{now['speedup']:>7g}x {now['client_cpu_s'] / then['client_cpu_s']:10.2f} "
                  f"{now['sim_cpu_s'] / then['sim_cpu_s']:8.2f} "
                  f"{now['sim_s'] / then['sim_s']:6.2f} {now['wall_s'] / then['wall_s']:6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
