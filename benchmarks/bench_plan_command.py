"""The whole ``plan-mission`` command on a site-sized cloud, and where its time goes.

Case "big": the demo church (``scenes.church``, seed 7) sampled at 1.7 cm on every
surface (the glass at 2 cm as in the demo) with 5 mm noise, 6.5 M points, written as a
binary PLY with float32 x, y, z and uchar colours (~97 MB, the layout of a real
scanner export).
Generated on demand into ``out/bench/`` (never committed). Case "demo": the demo
config as ``make demo`` runs it.

Whole command = a ``plan-mission`` subprocess from start to exit (median of
``--repeats`` runs, each with and without ``--plot``). The breakdown times the same
calls as ``planner/cli.py`` in this process (read, each stage, verification, document,
writing, plot) and takes start-up and imports from ``python -X importtime`` of a real
run. Run: ``nice -n 10 python benchmarks/bench_plan_command.py [--repeats 5] [--case big]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

BIG_DIR = REPO / "out" / "bench"
BIG_SPACING_M = 0.017
"""1.7 cm: at 2 cm the church has 4.7 M points; 1.7 cm gives the 6.5 M of a real scan."""
BIG_NOISE_M = 0.005
"""Range noise of a terrestrial scan at this density (the demo's 1.5 cm, meant to be
harsh on a 5 cm cloud, puts so many outliers in front of the glass at 1.7 cm that
P5 rejects cells: a known limit, see docs/benchmarks.md)."""
STAGES = ("plane", "cells", "grid", "poses", "tour", "paths")


def write_ply_float32(path: Path, points: np.ndarray, colors: np.ndarray) -> None:
    """A binary little-endian PLY: float32 x, y, z and uchar red, green, blue."""
    record = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                       ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    data = np.empty(len(points), record)
    for i, axis in enumerate("xyz"):
        data[axis] = points[:, i]
    rgb = np.clip(np.round(np.asarray(colors) * 255), 0, 255).astype(np.uint8)
    for i, channel in enumerate(("red", "green", "blue")):
        data[channel] = rgb[:, i]
    header = ("ply\nformat binary_little_endian 1.0\ncomment uav-capture benchmark: demo "
              f"church at {BIG_SPACING_M} m\nelement vertex {len(points)}\n"
              "property float x\nproperty float y\nproperty float z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n")
    tmp = path.with_suffix(".tmp")
    with tmp.open("wb") as handle:
        handle.write(header.encode("ascii"))
        data.tofile(handle)
    os.replace(tmp, path)


def big_case() -> Path:
    """The big case's mission YAML (generating its cloud on first use)."""
    cloud = BIG_DIR / "church_big.ply"
    config = BIG_DIR / "big.yaml"
    if not cloud.exists():
        from scenes.church import SceneSpec, generate_scene

        print(f"generating {cloud} ...", file=sys.stderr, flush=True)
        BIG_DIR.mkdir(parents=True, exist_ok=True)
        scene = generate_scene(SceneSpec(seed=7, spacing_m=BIG_SPACING_M,
                                         glass_spacing_m=0.02, noise_m=BIG_NOISE_M))
        write_ply_float32(cloud, scene.points, scene.colors)
    demo = (REPO / "configs" / "demo.yaml").read_text()
    text = re.sub(r"^(camera|planner|vehicle): (\S+)",
                  lambda m: f"{m[1]}: {REPO / 'configs' / m[2]}", demo, flags=re.M)
    text = re.sub(r"path: \S+.*", f"path: {cloud.name}", text)
    text = re.sub(r"\n\s*demo_scene_seed: \d+", "", text)
    config.write_text(text)
    return config


def demo_case() -> Path:
    """The demo mission YAML (the scene generated on first use, outside the timing)."""
    from mission.config import load_mission_config

    config = load_mission_config(REPO / "configs" / "demo.yaml")
    if not config.cloud_path.exists():
        from scenes.church import SceneSpec, ensure_scene
        ensure_scene(config.cloud_path.parent, SceneSpec(seed=config.cloud.demo_scene_seed))
    return REPO / "configs" / "demo.yaml"


def _env(tree: Path = REPO) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def whole_command(config: Path, plot: bool, out: Path, tree: Path = REPO) -> float:
    """Wall seconds of one ``plan-mission`` process (of the code in ``tree``), start to
    exit."""
    return whole_command_cpu(config, plot, out, tree)[0]


def whole_command_cpu(config: Path, plot: bool, out: Path,
                      tree: Path = REPO) -> tuple[float, float]:
    """(wall s, CPU s) of one ``plan-mission`` process: CPU = its user + system time, all
    threads (steadier than wall on a shared machine: the work, not the wait)."""
    argv = [sys.executable, "-m", "planner.cli", "--config", str(config), "--out", str(out)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    done = subprocess.run(argv + (["--plot"] if plot else []), env=_env(tree), cwd=tree,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"plan-mission exited {done.returncode}: {done.stderr.strip()}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def startup_and_imports(config: Path, plot: bool, out: Path) -> tuple[float, float, int]:
    """(interpreter start-up s, imports s, modules imported) of a real run."""
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    startup = time.perf_counter() - t
    argv = [sys.executable, "-X", "importtime", "-m", "planner.cli", "--config", str(config),
            "--out", str(out)] + (["--plot"] if plot else [])
    done = subprocess.run(argv, env=_env(), cwd=REPO, capture_output=True, text=True)
    total_us, count = 0, 0
    for line in done.stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \| (\s*)(\S+)", line)
        if m:
            count += 1
            if not m[2]:  # top level: its cumulative time includes its children
                total_us += int(m[1])
    return startup, total_us / 1e6, count


def breakdown(config_path: Path, plot: bool, out: Path) -> dict[str, float]:
    """Seconds of each part of the command, the same calls as ``planner/cli.py``."""
    from mission.cloud import read_cloud
    from mission.config import load_mission_config
    from planner.output import plan_document, write_plan
    from planner.pipeline import plan_mission
    from planner.tour import straight_line_path_m
    from planner.verify import verify_plan

    times: dict[str, float] = {}
    clock = time.perf_counter
    t = clock()
    config = load_mission_config(config_path)
    points = read_cloud(config.cloud_path, config.cloud)
    times["read"] = clock() - t
    plan = plan_mission(points, config)
    times.update(plan.times_s)
    t = clock()
    fp = plan.path
    idx = fp.pose[fp.capture]
    verification = verify_plan(points, config, fp.waypoints_m, fp.capture, fp.yaw_rad,
                               (plan.poses.poses.view_centre_uv_m[idx],
                                plan.poses.poses.view_half_m[idx]))
    times["verify"] = clock() - t
    t = clock()
    document = plan_document(plan, verification, config.cloud_path, straight_line_path_m(plan))
    times["document"] = clock() - t
    t = clock()
    write_plan(out, plan, document, None, None)
    times["write"] = clock() - t
    if plot:
        from planner.plot import plot_plan

        t = clock()
        plot_plan(plan, points, out / "plan_bench.png", verification.footprints_uv_m)
        times["plot"] = clock() - t
    times["coverage"] = verification.coverage
    times["tested_points"] = verification.total_points
    times["points"] = len(points)
    return times


def _bare_open3d_read(cloud: Path) -> float:
    """Seconds of open3d's own ``read_point_cloud`` of the file (import excluded)."""
    import open3d as o3d

    t = time.perf_counter()
    o3d.io.read_point_cloud(str(cloud))
    return time.perf_counter() - t


_PEAK = """
import atexit, runpy, sys
out, *args = sys.argv[1:]
def hwm():
    with open("/proc/self/status") as status, open(out, "w") as f:
        f.write(next(line.split()[1] for line in status if line.startswith("VmHWM")))
atexit.register(hwm)
sys.argv = ["plan-mission", *args]
runpy.run_module("planner.cli", run_name="__main__", alter_sys=True)
"""


def _peak_mb(config: Path, out: Path) -> float:
    """Peak resident MB of one ``plan-mission`` process: its own VmHWM at exit (the
    children's ru_maxrss would count this process's memory, inherited at fork)."""
    report = out.with_suffix(".hwm")
    subprocess.run([sys.executable, "-c", _PEAK, str(report), "--config", str(config),
                    "--out", str(out)], env=_env(), cwd=REPO, capture_output=True, check=True)
    return int(report.read_text()) / 1024


def compare(tree: Path, repeats: int, case: str) -> int:
    """Whole-command medians of this code and of ``tree``'s, runs alternating."""
    cases = {"big": big_case, "demo": demo_case}
    names = ("big", "demo") if case == "both" else (case,)
    tmp = Path(tempfile.mkdtemp(prefix="bench_plan_"))
    print(f"load average {os.getloadavg()[0]:.1f}; medians of {repeats}, runs alternating")
    print(f"| case | --plot | this tree s | {tree} s | ratio | this tree CPU s | {tree} CPU s "
          "| CPU ratio |")
    print("|---|:-:|---:|---:|---:|---:|---:|---:|")
    try:
        for name in names:
            config = cases[name]()
            for plot in (False, True):
                ours, theirs = [], []
                for _ in range(repeats):
                    ours.append(whole_command_cpu(config, plot, tmp / "ours"))
                    theirs.append(whole_command_cpu(config, plot, tmp / "theirs", tree))
                a, b = (statistics.median(w for w, _ in ours),
                        statistics.median(w for w, _ in theirs))
                ca, cb = (statistics.median(c for _, c in ours),
                          statistics.median(c for _, c in theirs))
                print(f"| {name} | {'yes' if plot else 'no'} | {a:.2f} | {b:.2f} | "
                      f"{a / b:.2f} | {ca:.2f} | {cb:.2f} | {ca / cb:.2f} |", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    return 0


def main() -> int:
    """Run the cases and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--case", choices=("big", "demo", "both"), default="both")
    parser.add_argument("--against", type=Path, default=None, metavar="TREE",
                        help="only the whole command, alternating with the code in TREE "
                        "(e.g. `git archive main | tar -x -C /tmp/main`): ratios in one run")
    args = parser.parse_args()
    if args.against is not None:
        return compare(args.against.resolve(), args.repeats, args.case)
    cases = {"big": big_case, "demo": demo_case}
    names = ("big", "demo") if args.case == "both" else (args.case,)
    tmp = Path(tempfile.mkdtemp(prefix="bench_plan_"))
    rows = []
    try:
        for name in names:
            config = cases[name]()
            from mission.config import load_mission_config

            cloud = load_mission_config(config).cloud_path
            peak = _peak_mb(config, tmp / "peak")
            for plot in (False, True):
                print(f"running {name} plot={plot} ...", file=sys.stderr, flush=True)
                walls = [whole_command(config, plot, tmp / "whole") for _ in range(args.repeats)]
                imports = [startup_and_imports(config, plot, tmp / "imp")
                           for _ in range(max(1, args.repeats // 2))]
                parts = [breakdown(config, plot, tmp / "parts") for _ in range(args.repeats)]
                o3d = [_bare_open3d_read(cloud) for _ in range(3)]
                med = {k: statistics.median(p[k] for p in parts) for k in parts[0]}
                rows.append({"case": name, "plot": plot, "points": int(med.pop("points")),
                             "whole": statistics.median(walls),
                             "startup": statistics.median(i[0] for i in imports),
                             "imports": statistics.median(i[1] for i in imports),
                             "modules": int(statistics.median(i[2] for i in imports)),
                             "o3d_read": statistics.median(o3d), "peak_mb": peak, **med})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    cpu = next((line.split(":", 1)[1].strip() for line in
                Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("model name")),
               platform.processor())
    print(f"machine: {os.cpu_count()} cores, {cpu}, Python {platform.python_version()}, "
          f"load average {os.getloadavg()[0]:.1f}; medians of {args.repeats}")
    parts = ("startup", "imports", "read", *STAGES, "verify", "document", "write", "plot")
    print("| case | points | --plot | whole s | " + " | ".join(f"{p} s" for p in parts)
          + " | bare open3d read s | read / open3d | coverage | peak MB |")
    print("|---|---:|:-:|" + "---:|" * (len(parts) + 5))
    for r in rows:
        cells = [r["case"], f"{r['points']:,}", "yes" if r["plot"] else "no", f"{r['whole']:.2f}"]
        cells += [f"{r[p]:.3f}" if p in r else "-" for p in parts]
        cells += [f"{r['o3d_read']:.3f}", f"{r['read'] / r['o3d_read']:.2f}",
                  f"{r['coverage']:.4%}", f"{r['peak_mb']:.0f}"]
        print("| " + " | ".join(cells) + " |")
    print(json.dumps(rows), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
