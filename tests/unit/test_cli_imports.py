"""Each command loads only what its run uses: a guard on the modules and import time of
real runs of plan-mission (with and without --plot), check-mission --box, fly-mission
(up to its pre-flight refusal) and sim-vehicle.

The modules a run imports are a property of the code, not of the machine, so they are
the guard: matplotlib only with --plot, never open3d's drawing modules (nor open3d at
all for a binary PLY), no MAVLink in the planner. Import *time* is bounded as well,
but only as a ratio to the import of numpy, scipy.spatial, yaml and rich measured in
the same test, and generously (3x + 0.3 s): on a shared 2-core machine one process can
be stalled for a second while its sibling is not, so a tight bound would fail on load,
not on code. Load only ever adds time, so a run over the bound is measured again, command
and baseline, and the fastest of each is compared (seen at load 10: 3.04 s against a
0.74 s baseline once, both well under the bound on the next try). The bound catches gross
creep (a second of new imports); the module lists catch the rest exactly.
"""

import os
import re
import socket
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from mission.path import MissionPath, PathRow, format_path_csv
from tests.scenes import REPO, wall_config, wall_scene

RUNNER = """
import atexit, runpy, sys
out, module, *args = sys.argv[1:]
atexit.register(lambda: open(out, "w").write("\\n".join(sorted(sys.modules))))
sys.argv = [module, *args]
runpy.run_module(module, run_name="__main__", alter_sys=True)
"""
BASELINE = "import numpy, scipy.spatial, yaml, rich.console"
"""What every command but sim-vehicle needs (with --plot also matplotlib.pyplot)."""
DRAWING = {"matplotlib", "PIL", "fontTools", "kiwisolver", "dash", "plotly", "flask",
           "IPython", "ipywidgets"}
"""Plotting and notebook stacks (open3d's top level pulls dash and plotly in)."""
HEAVY = {"open3d", "cv2", "pandas", "sklearn", "torch", "mavsdk", "grpc"}
TIME_ATTEMPTS = 3
"""Runs (command and baseline each) before an import time over the bound fails."""


def _run(tmp_path: Path, module: str, *args: str
         ) -> tuple[int, set[str], float, Callable[[], float]]:
    """(exit code, modules loaded at exit, import seconds, again) of ``python -m module
    args``; ``again()`` runs it once more and returns its import seconds, refusing a run
    that exits or imports differently (it would time other work)."""
    out = tmp_path / f"modules_{module}_{len(list(tmp_path.iterdir()))}.txt"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", RUNNER, str(out), module,
                           *args], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=120)
    rc, modules = done.returncode, set(out.read_text().split())

    def again() -> float:
        rc2, modules2, seconds, _ = _run(tmp_path, module, *args)
        assert (rc2, _packages(modules2)) == (rc, _packages(modules)), "a rerun differs"
        return seconds

    return rc, modules, _import_seconds(done.stderr), again


def _import_seconds(stderr: str) -> float:
    """Sum of the top-level cumulative times in ``-X importtime`` output."""
    total = 0
    for line in stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+(\d+) \| (\S)", line)
        if m:
            total += int(m[1])
    return total / 1e6


def _baseline(code: str) -> float:
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", code],
                          capture_output=True, text=True, timeout=60, check=True)
    return _import_seconds(done.stderr)


def _packages(modules: set[str]) -> set[str]:
    return {m.split(".")[0] for m in modules}


def _check(modules: set[str], seconds: float, again: Callable[[], float],
           forbidden: set[str], baseline: str = BASELINE) -> None:
    loaded = _packages(modules) & forbidden
    assert not loaded, f"loaded {sorted(loaded)}"
    base = _baseline(baseline)
    for _ in range(TIME_ATTEMPTS - 1):
        if seconds <= 3 * base + 0.3:
            return
        seconds, base = min(seconds, again()), min(base, _baseline(baseline))
    assert seconds <= 3 * base + 0.3, f"imports took {seconds:.2f} s, baseline {base:.2f} s"


@pytest.fixture(scope="module")
def wall_plan(tmp_path_factory):
    folder = tmp_path_factory.mktemp("imports")
    config = wall_config(folder, wall_scene(seed=4))
    from planner.cli import main  # a plan for check-mission to check

    assert main(["--config", str(config), "--out", str(folder / "plan")]) == 0
    return folder, config


def test_plan_mission_loads_no_drawing_and_no_open3d(wall_plan, tmp_path):
    folder, config = wall_plan
    rc, modules, seconds, again = _run(tmp_path, "planner.cli", "--config", str(config), "--out",
                                str(tmp_path / "plan"))
    assert rc == 0 and "planner.pipeline" in modules and "mission.pointfile" in modules
    _check(modules, seconds, again, DRAWING | HEAVY | {"pymavlink", "link", "sim", "scenes"})


def test_plan_mission_plot_loads_matplotlib_only(wall_plan, tmp_path):
    folder, config = wall_plan
    rc, modules, seconds, again = _run(tmp_path, "planner.cli", "--config", str(config), "--out",
                                str(tmp_path / "plan"), "--plot")
    assert rc == 0 and (tmp_path / "plan" / "plan.png").is_file()
    assert "matplotlib.pyplot" in modules  # the guard above can fail: here it would
    _check(modules, seconds, again, (DRAWING - {"matplotlib", "PIL", "fontTools", "kiwisolver"})
           | HEAVY | {"pymavlink", "link", "sim", "scenes"}, BASELINE + ", matplotlib.pyplot")


def test_check_mission_box_loads_no_drawing(wall_plan, tmp_path):
    folder, config = wall_plan
    rc, modules, seconds, again = _run(tmp_path, "mission.cli", str(folder / "plan" / "path.csv"),
                                "--config", str(config), "--cloud", str(folder / "wall.ply"),
                                "--box", "-0.2", "-0.1", "0.9", "8.2", "0.1", "7.1", "0")
    assert rc == 0 and "planner.verify" in modules
    _check(modules, seconds, again, DRAWING | HEAVY | {"pymavlink", "link", "sim", "scenes"})


def test_fly_mission_loads_no_drawing_and_no_planner(tmp_path):
    # 100 m above the take-off point: over max_altitude_m, refused by the pre-flight check
    high = MissionPath((PathRow(0.0, 0.0, 0.0, 0.0, 0.0, False),
                        PathRow(1.0, 0.0, 100.0, 0.0, 1.0, True)), "high.csv")
    path = tmp_path / "high.csv"
    path.write_text(format_path_csv(high))
    rc, modules, seconds, again = _run(tmp_path, "link.cli", str(path), "--config",
                                str(REPO / "configs" / "vehicle.yaml"), "--log-dir",
                                str(tmp_path / "log"), "--link", f"udpin:127.0.0.1:{_port()}")
    assert rc == 1 and "link.flight" in modules  # refused before it connects
    # no cloud to check against, so no KD-tree: scipy is 0.35 s of the client's CPU
    _check(modules, seconds, again, DRAWING | HEAVY | {"planner", "sim", "scenes", "scipy"})


def _port() -> int:
    """A free loopback UDP port (nobody listens there)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_sim_vehicle_loads_none_of_the_rest(tmp_path):
    rc, modules, seconds, again = _run(tmp_path, "sim.cli", "--duration", "0.2", "--link",
                                f"udpout:127.0.0.1:{_port()}")
    assert rc == 0 and "sim.vehicle" in modules and "pymavlink" in _packages(modules)
    _check(modules, seconds, again, DRAWING | HEAVY | {"scipy", "planner", "mission", "link",
                                                "scenes"})
