"""Killing and interrupting fly-mission (issue 6): SIGKILL leaves a complete log that
--resume continues without repeating a photograph; Ctrl-C at any phase holds, lands and
exits 130. Judged on the simulator's state log."""

from __future__ import annotations

import os
import signal
import subprocess
from collections import Counter
from pathlib import Path

import pytest

from tests.integration.faults_support import (
    EXIT_INTERRUPTED,
    ROOT,
    SMALL_PATH_CAPTURE_ROWS,
    assert_landed_disarmed,
    assert_no_image_twice,
    children_of,
    dry,
    final_state,
    flight_records,
    fly_cmd,
    free_udp_port,
    log_has,
    logged_captures,
    pid_alive,
    popen,
    sim_cmd,
    sim_events,
    sim_log,
    states,
    stop,
    wait_until,
)

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 60
SPEEDUP = 10  # wider windows to hit each phase


def _fly_and_kill_after_the_second_capture(tmp_path: Path, log_dir: Path, link: str) -> None:
    """Fly the small path and SIGKILL the client once its second capture is logged."""
    client = popen(fly_cmd(log_dir, "--link", link), stdout=tmp_path / "first.out")
    try:
        wait_until(lambda: log_has(log_dir, lambda r: r["event"] == "capture"
                                   and r["index"] == 1), 25, "the second capture")
        os.kill(client.pid, signal.SIGKILL)
        client.wait(timeout=5)
    finally:
        stop(client)


def test_sigkill_leaves_a_valid_log_and_resume_flies_only_the_missing(tmp_path: Path):
    """The test runs sim-vehicle itself, so the vehicle outlives the killed client (its
    failsafe holds, then lands it), and the resumed session flies the same vehicle and
    camera: no capture lost, none repeated, across both sessions."""
    port = free_udp_port()
    log_dir = tmp_path / "log"
    log_dir.mkdir()
    state_log = tmp_path / "sim_state.jsonl"
    sim = popen(sim_cmd(port, state_log, "--seed", "4", speedup=SPEEDUP))
    link = f"udpin:127.0.0.1:{port}"
    try:
        _fly_and_kill_after_the_second_capture(tmp_path, log_dir, link)
        first = flight_records(log_dir)  # every line parses: nothing torn
        assert first[-1]["event"] != "session_end", "killed, not ended"
        done_rows = [r["row"] for r in logged_captures(first)]
        assert done_rows == [1, 2]
        # the vehicle's own failsafe brings it down; then it may be flown again
        wait_until(lambda: (lambda s: bool(s) and not s[-1]["armed"] and s[-1]["on_ground"])(
            states(sim_log(state_log))), 25, "the vehicle's failsafe landing")
        resumed = subprocess.run(fly_cmd(log_dir, "--link", link, "--resume", str(log_dir)),
                                 cwd=ROOT, capture_output=True, text=True, timeout=40)
    finally:
        stop(sim)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert "resuming: 2 captures done, 2 to fly" in resumed.stdout + resumed.stderr
    records = flight_records(log_dir)
    starts = [i for i, r in enumerate(records) if r["event"] == "session_start"]
    assert len(starts) == 2, "the resumed session appended to the same log"
    second = records[starts[1]:]
    assert second[0]["already_done"] == [1, 2]
    assert [r["row"] for r in logged_captures(second)] == [3, 4], "only the missing, in order"
    counts = Counter(r["row"] for r in logged_captures(records))
    assert counts == Counter(SMALL_PATH_CAPTURE_ROWS), f"each capture once: {counts}"
    sim_records = sim_log(state_log)
    assert_no_image_twice(sim_records, records)
    assert_landed_disarmed(sim_records)


def test_sigkill_in_the_air_then_resume_takes_the_vehicle_over(tmp_path: Path):
    """The client dies mid-mission and the vehicle holds in the air (PX4's offboard-loss
    Hold, here for up to 300 simulated s); --resume takes it over where it hovers: no
    second arming or take-off, on along the path to the captures not yet logged, each
    capture once across both sessions, landed."""
    port = free_udp_port()
    log_dir = tmp_path / "log"
    log_dir.mkdir()
    state_log = tmp_path / "sim_state.jsonl"
    sim = popen(sim_cmd(port, state_log, "--seed", "6", "--failsafe-land-after", "300",
                        speedup=SPEEDUP))
    link = f"udpin:127.0.0.1:{port}"
    try:
        _fly_and_kill_after_the_second_capture(tmp_path, log_dir, link)
        killed_at = states(sim_log(state_log))[-1]["t_s"]
        # the vehicle noticed: its failsafe holds it in the air
        wait_until(lambda: (lambda s: bool(s) and s[-1]["mode"] == "LOITER")(
            states(sim_log(state_log))), 10, "the vehicle's failsafe Hold")
        resumed = subprocess.run(fly_cmd(log_dir, "--link", link, "--resume", str(log_dir)),
                                 cwd=ROOT, capture_output=True, text=True, timeout=40)
    finally:
        stop(sim)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    records = flight_records(log_dir)
    second = records[[i for i, r in enumerate(records) if r["event"] == "session_start"][1]:]
    events = [r["event"] for r in second]
    assert "flying_on_connect" in events and "taken_over" in events
    assert "armed_by_client" not in events and "takeoff_done" not in events
    counts = Counter(r["row"] for r in logged_captures(records))
    assert counts == Counter(SMALL_PATH_CAPTURE_ROWS), f"each capture once: {counts}"
    sim_records = sim_log(state_log)
    taken_at = next(r for r in second if r["event"] == "taken_over")["time_s"]
    between = [s for s in states(sim_records) if killed_at < s["t_s"] < taken_at]
    assert between and not any(s["on_ground"] for s in between), (
        "the vehicle stayed in the air between the sessions")
    arms = [r for r in sim_events(sim_records, "command") if r["command"] == 400
            and r["t_s"] > killed_at]
    assert not arms, "not armed again"
    assert_no_image_twice(sim_records, records)
    assert_landed_disarmed(sim_records)


def test_sigkill_of_a_dry_run_takes_its_simulator_down(tmp_path: Path):
    """--dry-run's sim-vehicle is fly-mission's child: it must not outlive a kill -9."""
    log_dir = tmp_path / "log"
    client = popen(fly_cmd(log_dir, *dry(speedup=SPEEDUP)))
    try:
        wait_until(lambda: log_has(log_dir, lambda r: r["event"] == "connected"), 20,
                   "the connection")
        sims = children_of(client.pid)
        assert len(sims) == 1
        os.kill(client.pid, signal.SIGKILL)
        client.wait(timeout=5)
    finally:
        stop(client)
    wait_until(lambda: not pid_alive(sims[0]), 5, "the orphaned simulator to exit")
    flight_records(log_dir)  # valid
    assert sim_log(log_dir)[-1]["kind"] == "stop", "the simulator stopped cleanly (SIGTERM)"


PHASES = {
    "before_arming": lambda r: r["event"] == "connected",
    "climbing": lambda r: r["event"] == "landed_state" and r["state"] in ("in_air", "takeoff"),
    "between_captures": lambda r: r["event"] == "capture" and r["index"] == 0,
    "during_capture": lambda r: r["event"] == "waypoint" and r["row"] == 2,
}


@pytest.mark.parametrize("phase", list(PHASES))
def test_ctrl_c_holds_then_lands_and_exits_130(tmp_path: Path, phase: str):
    log_dir = tmp_path / "log"
    client = popen(fly_cmd(log_dir, *dry(speedup=SPEEDUP)), stdout=tmp_path / "out")
    try:
        wait_until(lambda: log_has(log_dir, PHASES[phase]), 25, phase)
        client.send_signal(signal.SIGINT)  # fly-mission only: its sim has its own session
        code = client.wait(timeout=30)
    finally:
        stop(client)
    out = (tmp_path / "out").read_text()
    assert code == EXIT_INTERRUPTED, out
    records = flight_records(log_dir)
    events = [r["event"] for r in records]
    assert "interrupted" in events and events[-1] == "session_end"
    assert records[-1]["outcome"] == "interrupted"
    sim = sim_log(log_dir)
    assert_landed_disarmed(sim)
    interrupted_at = next(r for r in records if r["event"] == "interrupted")["time_s"]
    assert not [s for s in sim if s["kind"] == "capture" and s["t_s"] > interrupted_at + 0.5]
    texts = [r.get("text", "") for r in sim_events(sim, "statustext")]
    assert not [t for t in texts if "offboard signal lost" in t.lower()], texts
    if phase == "before_arming":
        assert not any(s["armed"] for s in states(sim)), "never armed"
    else:
        after = events[events.index("interrupted"):]
        assert "hold" in after and "land" in after and after.index("hold") < after.index(
            "land"), "held, then landed"
        assert final_state(sim)["mode"] in ("LAND", "LOITER")
        if phase == "climbing":
            assert not log_has(log_dir, lambda r: r["event"] == "takeoff_done")
    assert_no_image_twice(sim, records)
