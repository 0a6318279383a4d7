"""Soak benchmark of the flight loop under random faults (issue 6).

Flies ``--runs`` seeded dry-run missions (default 100) of the small test path, at most
``--jobs`` at a time (default 2: this is a 2-core machine), each with a random mix of
the simulator's faults: packet loss, latency and jitter, a link outage, rejected
commands, a failing camera, a sagging battery, a GPS glitch; PX4 or ArduPilot flavour.
Run ``i`` draws its faults from seed ``--seed + i``, so any row of the table can be
replayed alone (``--only SEED``).

Each mission runs fly-mission *in a child process of its own* (``--child``), which calls
``link.cli.main`` in-process and then reports the threads still alive and the file
descriptors still open (sockets included) beyond those it started with. Per run the
benchmark judges, from the simulator's own state log:

- safe: the vehicle ends landed and disarmed (``end_action: land``);
- no hang: the run ends within ``--timeout`` wall seconds;
- no leak: no thread, fd or socket left in the client, and no ``sim-vehicle`` process
  left in the process table;
- exactly once: every logged capture row once, and the camera took exactly one image
  per logged capture (an image taken but never logged would be retaken on --resume);
- the flight log is valid JSON, line by line, and ends with ``session_end``.

    python benchmarks/bench_soak.py                 # 100 runs, 2 at a time
    python benchmarks/bench_soak.py --runs 10       # a quick look
    python benchmarks/bench_soak.py --only 1017     # replay one seed, keep its logs
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SMALL_PATH = ROOT / "tests" / "integration" / "data" / "small_path.csv"
CONFIG = ROOT / "configs" / "vehicle.yaml"
EXIT_CODES = {0: "ok", 1: "refused/incomplete", 2: "bad input", 130: "interrupted"}


# ------------------------------------------------------------------ faults


def draw_faults(seed: int) -> list[str]:
    """A random, seeded mix of fault flags for one run."""
    rng = random.Random(seed)
    flags: list[str] = []
    if rng.random() < 0.3:
        flags += ["--autopilot", "ardupilot"]
    if rng.random() < 0.6:
        flags += ["--loss", f"{rng.choice((0.05, 0.1, 0.2)):g}"]
    if rng.random() < 0.5:
        flags += ["--latency", f"{rng.choice((10, 30, 50)):g}"]
        if rng.random() < 0.5:
            flags += ["--jitter", f"{rng.choice((5, 20)):g}"]
    if rng.random() < 0.35:
        flags += ["--outage", f"{rng.uniform(14, 40):.1f}:{rng.uniform(1.0, 4.0):.1f}"]
    if rng.random() < 0.35:
        flags += ["--reject-commands", f"{rng.choice((0.05, 0.1, 0.2)):g}"]
    if rng.random() < 0.5:
        flags += ["--camera-fail", f"{rng.choice((0.2, 0.4, 0.6)):g}"]
    if rng.random() < 0.2:
        flags.append("--battery-sag")
    if rng.random() < 0.15:
        flags += ["--gps-glitch", f"{rng.uniform(16, 40):.1f}:{rng.uniform(0.5, 3.0):.1f}"]
    return flags


def short(flags: list[str]) -> str:
    """The fault flags in a table cell: ``loss=0.1 cam=0.4 ap``."""
    names = {"--loss": "loss", "--latency": "lat", "--jitter": "jit", "--outage": "out",
             "--reject-commands": "rej", "--camera-fail": "cam", "--gps-glitch": "gps"}
    out, i = [], 0
    while i < len(flags):
        f = flags[i]
        if f == "--autopilot":
            out.append("ap")
            i += 2
        elif f == "--battery-sag":
            out.append("sag")
            i += 1
        else:
            out.append(f"{names[f]}={flags[i + 1]}")
            i += 2
    return " ".join(out) or "none"


# ------------------------------------------------------------------ one run


@dataclass
class RunResult:
    seed: int
    faults: str
    outcome: str = "?"
    exit_code: int | None = None
    confirmed: int = 0
    missing: int = 0
    images: int = 0
    unconfirmed: int = 0
    wall_s: float = 0.0
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def _read_jsonl(path: Path) -> tuple[list[dict], list[int]]:
    """Records, and the numbers of lines that do not parse."""
    records, bad = [], []
    if not path.exists():
        return records, bad
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            bad.append(number)
    return records, bad


def _sims_running(marker: str) -> list[int]:
    """Pids of sim-vehicle processes whose command line mentions ``marker``."""
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (proc / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if "sim.cli" in cmd and marker in cmd and state != "Z":
            found.append(int(proc.name))
    return found


def run_one(seed: int, speedup: float, timeout_s: float, work: Path) -> RunResult:
    flags = draw_faults(seed)
    result = RunResult(seed, short(flags))
    log_dir = work / f"run-{seed}"
    leak_file = log_dir.with_suffix(".leaks.json")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(leak_file), "--",
           str(SMALL_PATH), "--config", str(CONFIG), "--log-dir", str(log_dir), "--dry-run",
           "--speedup", f"{speedup:g}", "--seed", str(seed), *flags]
    start = time.monotonic()
    try:
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True,
                              timeout=timeout_s)
        result.exit_code = done.returncode
        if "Traceback" in done.stderr:
            result.problems.append("traceback: " + done.stderr.strip().splitlines()[-1])
        if done.returncode not in (0, 1):
            result.problems.append(f"exit {done.returncode}")
    except subprocess.TimeoutExpired:
        result.problems.append(f"hang: no end within {timeout_s:g} s")
    result.wall_s = time.monotonic() - start
    # the process table: nothing of this run may survive it
    deadline = time.monotonic() + 5.0
    while _sims_running(str(log_dir)) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = _sims_running(str(log_dir))
    if left:
        result.problems.append(f"sim-vehicle left running: {left}")
        for pid in left:
            try:
                os.kill(pid, 9)
            except OSError:
                pass
    if leak_file.exists():
        leaks = json.loads(leak_file.read_text())
        if leaks["threads"]:
            result.problems.append(f"threads left: {leaks['threads']}")
        if leaks["fds"]:
            result.problems.append(f"fds left: {leaks['fds']}")
    elif not any(p.startswith("hang") for p in result.problems):
        result.problems.append("no leak report from the client")
    # the client's log
    records, bad = _read_jsonl(log_dir / "flight.jsonl")
    if bad:
        result.problems.append(f"flight.jsonl: unparsable lines {bad[:3]}")
    if not records or records[-1].get("event") != "session_end":
        result.problems.append("flight.jsonl does not end with session_end")
    else:
        result.outcome = records[-1]["outcome"]
    captures = [r for r in records if r.get("event") == "capture"]
    result.confirmed = len(captures)
    result.missing = sum(1 for r in records if r.get("event") == "capture_missing")
    twice = [row for row, n in Counter(r["row"] for r in captures).items() if n > 1]
    if twice:
        result.problems.append(f"rows logged twice: {twice}")
    # the simulator's truth
    sim, _ = _read_jsonl(log_dir / "sim_state.jsonl")
    states = [r for r in sim if r.get("kind") == "state"]
    images = [r for r in sim if r.get("kind") == "capture" and r.get("result") == 1]
    result.images = len(images)
    if not states:
        result.problems.append("no simulator state")
    else:
        last = states[-1]
        if last["armed"] or not last["on_ground"]:
            result.problems.append(f"unsafe end: armed={last['armed']} "
                                   f"on_ground={last['on_ground']} mode={last['mode']}")
    # an image whose confirmation never came (the link, or a mission cut short) is
    # logged as unconfirmed: it may or may not exist, and is never counted as taken
    unknown = sum(1 for r in records if r.get("event") == "capture_unconfirmed"
                  or (r.get("event") == "capture_missing" and r.get("unconfirmed")))
    result.unconfirmed = unknown
    logged_indices = {r["image_index"] for r in captures}
    if not logged_indices <= {r["image_index"] for r in images}:
        result.problems.append("a logged capture the camera never took")
    if not len(captures) <= len(images) <= len(captures) + unknown:
        result.problems.append(f"camera took {len(images)} images for {len(captures)} "
                               f"logged captures (+{unknown} unconfirmed)")
    return result


# ------------------------------------------------------------------ the child


def child(leak_file: Path, argv: list[str]) -> int:
    """Run fly-mission in this process, then report what it left behind."""
    from link.cli import main

    def fds() -> set[str]:
        out = set()
        for fd in os.listdir("/proc/self/fd"):
            try:
                out.add(f"{fd}->{os.readlink(f'/proc/self/fd/{fd}')}")
            except OSError:
                pass
        return out

    before_threads = {t.ident for t in threading.enumerate()}
    before_fds = fds()
    code = main(argv)
    time.sleep(0.2)  # let daemon threads that were told to stop finish
    threads = [t.name for t in threading.enumerate() if t.ident not in before_threads]
    left = sorted(f for f in fds() - before_fds if not f.endswith("/proc/self/fd"))
    left = [f for f in left if "/proc/" not in f]
    leak_file.write_text(json.dumps({"threads": threads, "fds": left}))
    return code


# ------------------------------------------------------------------ report


def print_table(results: list[RunResult]) -> None:
    print(f"{'seed':>6}  {'faults':<44} {'outcome':<11} {'conf':>4} {'miss':>4} "
          f"{'img':>3} {'unk':>3} {'wall s':>6}  verdict")
    for r in results:
        verdict = "ok" if r.ok else "FAIL: " + "; ".join(r.problems)
        print(f"{r.seed:>6}  {r.faults[:44]:<44} {r.outcome:<11} {r.confirmed:>4} "
              f"{r.missing:>4} {r.images:>3} {r.unconfirmed:>3} {r.wall_s:>6.1f}  {verdict}")


def print_summary(results: list[RunResult], wall_s: float, args: argparse.Namespace) -> None:
    n = len(results)
    ok = sum(r.ok for r in results)
    outcomes = Counter(r.outcome for r in results)
    walls = sorted(r.wall_s for r in results)
    median = walls[n // 2] if n else 0.0
    print()
    print(f"runs: {n}, all checks passed: {ok}, failed: {n - ok}")
    print("outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())))
    print(f"captures confirmed: {sum(r.confirmed for r in results)} of {4 * n}, "
          f"missing: {sum(r.missing for r in results)}, unconfirmed (image may exist): "
          f"{sum(r.unconfirmed for r in results)}, images taken: "
          f"{sum(r.images for r in results)}")
    print(f"wall per run: median {median:.1f} s, max {walls[-1] if walls else 0:.1f} s; "
          f"total {wall_s:.0f} s with {args.jobs} at a time, speed-up {args.speedup:g}")
    cpu = os.cpu_count()
    model = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    print(f"machine: nproc {cpu}, {model}; python {sys.version.split()[0]}")


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        return child(Path(sys.argv[2]), sys.argv[4:])
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=100)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--seed", type=int, default=1000, help="first seed")
    p.add_argument("--speedup", type=float, default=20.0)
    p.add_argument("--timeout", type=float, default=90.0, help="wall s per run")
    p.add_argument("--only", type=int, default=None, help="replay one seed, keep its logs")
    p.add_argument("--keep", action="store_true", help="keep every run's logs")
    args = p.parse_args()
    work = Path(tempfile.mkdtemp(prefix="soak-"))
    seeds = [args.only] if args.only is not None else [args.seed + i for i in range(args.runs)]
    start = time.monotonic()
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        results = list(pool.map(lambda s: run_one(s, args.speedup, args.timeout, work), seeds))
    wall = time.monotonic() - start
    print_table(results)
    print_summary(results, wall, args)
    if args.keep or args.only is not None or not all(r.ok for r in results):
        print(f"logs: {work}")
    else:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if all(r.ok for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
