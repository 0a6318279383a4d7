"""Suite-wide settings and the one demo plan the suite shares.

Under CI (``CI`` set, as `.ci/run` is called) hypothesis runs derandomized, so a red
build always replays the same examples; on a developer's machine it keeps exploring.

plan-mission on configs/demo.yaml is deterministic and takes seconds; tests that only
read its output share one run (``demo_plan_once``) instead of planning it again each.
"""

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "configs" / "demo.yaml"


@dataclass(frozen=True, slots=True)
class PlannedDemo:
    """plan-mission's output folder for configs/demo.yaml and what it printed on stderr."""

    out: Path
    stderr: str


@pytest.fixture(scope="session")
def demo_plan_once(tmp_path_factory: pytest.TempPathFactory) -> PlannedDemo:
    """`python -m planner.cli --config configs/demo.yaml` (the real command, generating
    the scene on first use), run once per session; its users only read the files."""
    out = tmp_path_factory.mktemp("demo-plan") / "plan"
    done = subprocess.run([sys.executable, "-m", "planner.cli", "--config", str(DEMO),
                           "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                          timeout=180)
    assert done.returncode == 0, done.stderr
    return PlannedDemo(out, done.stderr)
