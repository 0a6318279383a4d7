"""fly-mission --mode mission --resume against the real sim-vehicle (both flavours).

The test runs sim-vehicle itself, so the vehicle outlives the client: SIGKILL the client
mid-mission (the vehicle flies on), resume while it flies; Ctrl-C it (it holds and
lands before the end), resume and it starts again from the first item not done; resume
against a vehicle holding another mission is refused. Every capture is logged exactly
once across the sessions, each for an image the simulated camera really took once, and
the vehicle ends landed and disarmed (the simulator's own record).
"""

from __future__ import annotations

import os
import signal
import subprocess
from collections import Counter
from pathlib import Path

import pytest
import yaml

from tests.integration.conftest import read_jsonl
from tests.integration.faults_support import (
    ROOT,
    SMALL_PATH,
    SMALL_PATH_CAPTURE_ROWS,
    assert_landed_disarmed,
    assert_no_image_twice,
    flight_records,
    fly_cmd,
    free_udp_port,
    images_taken,
    log_has,
    logged_captures,
    popen,
    sim_cmd,
    sim_log,
    stop,
    wait_until,
)

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 120
DEMO = ROOT / "configs" / "demo.yaml"
VEHICLE = DEMO.parent / yaml.safe_load(DEMO.read_text())["vehicle"]
SPEEDUP = 10
LONG_PATH = Path(__file__).parent / "data" / "mission_resume_path.csv"
"""Eight captures along the demo's wall: some are taken while no client listens, and
some after the resumed client is back (a new Python process takes seconds to start on
a loaded machine)."""
LONG_PATH_CAPTURE_ROWS = tuple(range(1, 9))


def _mission(log_dir: Path, link: str, *args: str, path: Path = SMALL_PATH) -> list[str]:
    return fly_cmd(log_dir, "--mode", "mission", "--link", link, *args, config=DEMO,
                   path=path)


def _sim(tmp_path: Path, autopilot: str, name: str = "sim_state.jsonl",
         speedup: float = SPEEDUP) -> tuple[subprocess.Popen, str, Path]:
    port = free_udp_port()
    state_log = tmp_path / name
    sim = popen(sim_cmd(port, state_log, "--autopilot", autopilot, "--seed", "3",
                        speedup=speedup, config=VEHICLE))
    return sim, f"udpin:127.0.0.1:{port}", state_log


def _resume(log_dir: Path, link: str, path: Path = SMALL_PATH) -> subprocess.CompletedProcess:
    return subprocess.run(_mission(log_dir, link, "--resume", str(log_dir), path=path),
                          cwd=ROOT, capture_output=True, text=True, timeout=90)


def _assert_every_capture_once(log_dir: Path, state_log: Path,
                               rows: tuple[int, ...] = SMALL_PATH_CAPTURE_ROWS) -> list[dict]:
    records = flight_records(log_dir)
    counts = Counter(r["row"] for r in logged_captures(records))
    assert counts == Counter(rows), f"each capture once: {counts}"
    sim = sim_log(state_log)
    assert_no_image_twice(sim, records)
    assert_landed_disarmed(sim)
    return records


def _images(state_log: Path) -> int:
    return len(images_taken(read_jsonl(state_log))) if state_log.exists() else 0


# Slower, for the resumed client to be back while the vehicle still flies; ArduPilot's
# CAMERA_FEEDBACK cannot be asked for again: an image taken while no client listened is
# proven only by a later one's img_idx, so the client must be back before the last image.
# PX4 at 3x since its waypoints are reached within the hover error (0.2 m): its mission
# ends 26 simulated s after the resumed client is back, 9 wall s at 3x (6 s at 4x).
@pytest.mark.parametrize(("autopilot", "speedup"), [("px4", 3), ("ardupilot", 3)])
def test_sigkill_mid_mission_then_resume_in_the_air(tmp_path: Path, autopilot: str,
                                                    speedup: float):
    log_dir = tmp_path / "log"
    sim, link, state_log = _sim(tmp_path, autopilot, speedup=speedup)
    try:
        client = popen(_mission(log_dir, link, path=LONG_PATH), stdout=tmp_path / "first.out")
        try:
            wait_until(lambda: log_has(log_dir, lambda r: r["event"] == "capture"
                                       and r["index"] == 0), 60, "the first capture")
            os.kill(client.pid, signal.SIGKILL)
            client.wait(timeout=5)
        finally:
            stop(client)
        assert flight_records(log_dir)[-1]["event"] != "session_end", "killed, not ended"
        # the second photograph is taken while no client listens
        wait_until(lambda: _images(state_log) >= 2, 30, "the second image")
        resumed = _resume(log_dir, link, LONG_PATH)
    finally:
        stop(sim)
    assert resumed.returncode == 0, resumed.stdout[-2000:] + resumed.stderr
    records = _assert_every_capture_once(log_dir, state_log, LONG_PATH_CAPTURE_ROWS)
    starts = [i for i, r in enumerate(records) if r["event"] == "session_start"]
    assert len(starts) == 2, "the resumed session appended to the same log"
    picked = [r for r in records[starts[1]:] if r["event"] == "mission_picked_up"]
    assert picked and picked[0]["vehicle"] == "flying", "picked up in the air"
    assert not [r for r in records[starts[1]:] if r["event"] == "mission_uploaded"], \
        "the vehicle's own mission was flown on, not uploaded again"
    away = [r for r in logged_captures(records[starts[1]:]) if r["recovered"]]
    assert away and away[0]["index"] == 1, "the image taken while away, recognised"
    assert away[0]["confirmation"] == ("camera_image_captured" if autopilot == "px4"
                                       else "camera_feedback_index")


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_ctrl_c_lands_then_resume_restarts_at_the_first_item_not_done(tmp_path: Path,
                                                                      autopilot: str):
    log_dir = tmp_path / "log"
    sim, link, state_log = _sim(tmp_path, autopilot)
    try:
        client = popen(_mission(log_dir, link), stdout=tmp_path / "first.out")
        try:
            wait_until(lambda: log_has(log_dir, lambda r: r["event"] == "capture"
                                       and r["index"] == 1), 40, "the second capture")
            client.send_signal(signal.SIGINT)
            assert client.wait(timeout=40) == 130
        finally:
            stop(client)
        first = logged_captures(flight_records(log_dir))
        assert 2 <= len(first) < 4, "stopped mid-mission"
        resumed = _resume(log_dir, link)
    finally:
        stop(sim)
    assert resumed.returncode == 0, resumed.stdout[-2000:] + resumed.stderr
    records = _assert_every_capture_once(log_dir, state_log)
    restart = [r for r in records if r["event"] == "mission_restart"]
    assert len(restart) == 1 and restart[0]["seq"] > 1, "started again mid-mission"
    order = [r["event"] for r in records]  # the log's own order (wall times tie at 1 ms)
    last_preflight = len(order) - 1 - order[::-1].index("preflight_ok")
    assert last_preflight < order.index("mission_restart"), \
        "the pre-flight checks ran before the restart"
    sim = sim_log(state_log)
    items = [r["seq"] for r in sim if r.get("event") == "mission_item"]
    resumed_at = items.index(restart[0]["seq"], 1)
    assert min(items[resumed_at:]) >= restart[0]["seq"], "nothing before it flown again"


def test_resume_against_another_mission_is_refused_in_one_line(tmp_path: Path):
    log_dir = tmp_path / "log"
    sim, link, _ = _sim(tmp_path, "px4")
    try:
        client = popen(_mission(log_dir, link), stdout=tmp_path / "first.out")
        try:
            wait_until(lambda: log_has(log_dir, lambda r: r["event"] == "mission_started"),
                       40, "the mission's start")
            os.kill(client.pid, signal.SIGKILL)
            client.wait(timeout=5)
        finally:
            stop(client)
    finally:
        stop(sim)
    fresh, link, state_log = _sim(tmp_path, "px4", "fresh_state.jsonl")  # no mission stored
    try:
        resumed = _resume(log_dir, link)
    finally:
        stop(fresh)
    assert resumed.returncode == 1
    lines = [line for line in resumed.stderr.splitlines() if "error" in line]
    assert len(lines) == 1 and "not this path's" in lines[0], resumed.stderr
    assert not [r for r in sim_log(state_log) if r.get("event") == "armed"
                and r.get("armed")], "never armed"

