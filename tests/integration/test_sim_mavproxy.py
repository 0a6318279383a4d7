"""MAVProxy (from PyPI) connects to sim-vehicle and shows the vehicle and its mode."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.integration.conftest import free_udp_port, start_process, start_sim

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 30.0
MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))


def _mavproxy_output(port: int, want: list[str], tmp_path: Path, timeout_s: float) -> str:
    cmd = [sys.executable, MAVPROXY, "--master", f"udpin:127.0.0.1:{port}", "--non-interactive",
           "--state-basedir", str(tmp_path)]
    seen = ""
    with start_process(cmd) as proc:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not all(w in seen for w in want):
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                break
            seen += line
        proc.send_signal(subprocess.signal.SIGTERM)
    return seen


@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py is not installed in this venv")
@pytest.mark.parametrize(("flavour", "mode"), [("px4", "LOITER"), ("ardupilot", "STABILIZE")])
def test_mavproxy_detects_the_vehicle_and_its_mode(tmp_path: Path, flavour: str,
                                                  mode: str) -> None:
    port = free_udp_port()
    with start_sim(["--autopilot", flavour, "--link", f"udpout:127.0.0.1:{port}",
                    "--speedup", "5"]):
        out = _mavproxy_output(port, ["Detected vehicle 1:1", f"Mode {mode}"], tmp_path, 15.0)
    assert "Detected vehicle 1:1" in out, out
    assert f"Mode {mode}" in out, out
    assert "fence breach" not in out
