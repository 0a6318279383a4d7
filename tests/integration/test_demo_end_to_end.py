"""The whole job on the demo scene: plan, check, then fly it in the simulator.

This is what `make demo` does, with the assertions the issues ask for: the plan passes
its verification, check-mission finds it fit to fly (clearance and coverage against the
cloud), and a dry run in each autopilot flavour confirms every capture as the capture
policy promises (test_fly_mission._assert_captures_on_pose), judged from the simulator's
own state log.

`make demo` flies the ArduPilot flavour at its defaults (it hovers within millimetres, as
the real ArduPilot SITL). The PX4 flavour flies an ideal vehicle here (--ideal): at its
defaults it hovers as PX4 SIH (0.2-0.4 m of GNSS wander) and holds for cross-track on
most segments: with the per-axis margins and 16 s windows 40 of 40 in 563 simulated s
(37 of 40 in 1021 s by the scalar tolerance in 8 s windows), where the ideal vehicle
takes 40 in 183 (docs/simulator.md, "The demo on the default stub").
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mission.config import load_mission_config
from mission.path import read_path_csv
from tests.integration.test_fly_mission import _assert_captures_on_pose

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 120

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "configs" / "demo.yaml"


def _run(*cmd: str, timeout_s: float = 90) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *cmd], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout_s)


@pytest.fixture(scope="module")
def demo_plan(demo_plan_once) -> Path:
    """plan-mission on the demo config (the session's one run: tests/conftest.py)."""
    return demo_plan_once.out


def test_demo_plan_verifies_and_covers_the_windows(demo_plan: Path):
    plan = json.loads((demo_plan / "plan.json").read_text())
    verification = plan["verification"]
    assert verification["passed"], verification
    assert verification["coverage"] >= 0.995
    assert not plan["rejected"]
    rows = (demo_plan / "path.csv").read_text().splitlines()
    assert rows[0] == ("x,y,z,yaw,hold_s,capture,tolerance_m,margin_along_m,margin_up_m,"
                       "margin_depth_m,margin_clear_m")
    path = read_path_csv(demo_plan / "path.csv")
    assert len(path.captures) == len(plan["poses"])
    # every capture carries its tolerance: the P7 / clearance margin, never above P7
    p7 = sorted(p["margins"]["P7"] for p in plan["poses"])
    tolerances = sorted(path.rows[i].tolerance_m for i in path.captures)
    assert all(t is not None and 0 < t for t in tolerances)
    assert all(t <= m + 1e-4 for t, m in zip(tolerances, p7, strict=True))
    # ...and its per-axis margins: the tolerance is the least of along, up and clearance
    # (P7 the least of along and up); the demo's images have more room along the wall
    for i in path.captures:
        m = path.rows[i].margins
        assert m is not None
        assert path.rows[i].tolerance_m == pytest.approx(min(m.along_m, m.up_m, m.clear_m),
                                                         abs=1e-4)
    tighter = [path.rows[i].margins.up_m < path.rows[i].margins.along_m for i in path.captures]
    assert sum(tighter) > len(tighter) / 2


def test_check_mission_finds_the_demo_plan_fit_to_fly(demo_plan: Path):
    config = load_mission_config(DEMO)
    box = [*config.box.min_m, *config.box.max_m, 0.0]
    done = _run("mission.cli", str(demo_plan / "path.csv"), "--config", str(DEMO),
                "--cloud", str(config.cloud_path), "--box", *map(str, box))
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_demo_dry_run_confirms_every_capture_on_pose(demo_plan: Path, tmp_path: Path,
                                                     autopilot: str):
    log_dir = tmp_path / "flight"
    ideal = ["--sim-arg=--ideal"] if autopilot == "px4" else []  # see the module docstring
    done = _run("link.cli", str(demo_plan / "path.csv"), "--config", str(DEMO), "--dry-run",
                "--speedup", "20", "--autopilot", autopilot, "--log-dir", str(log_dir),
                *ideal, timeout_s=110)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    _assert_captures_on_pose(log_dir, demo_plan / "path.csv")
