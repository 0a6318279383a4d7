"""ArduPilot's GUID_TIMEOUT and feed-forward (issue 9): the client sends velocity and
acceleration with its setpoints only once the vehicle has taken GUID_TIMEOUT 0.25 s (a
stalled client would otherwise let GUIDED fly the target on for 3 s: 3.56 m off the
path on ArduPilot SITL, docs/flying.md). When the firmware lacks the parameter or denies
the write, the whole flight is flown with position-only setpoints, said once and logged.
What was sent is read from the client's own .tlog, what the vehicle kept from its
state log."""

from __future__ import annotations

import os
import signal
import subprocess
from collections import Counter
from pathlib import Path

import pytest

from tests.integration.faults_support import (
    ROOT,
    SMALL_PATH_CAPTURE_ROWS,
    assert_landed_disarmed,
    flight_records,
    fly,
    fly_cmd,
    free_udp_port,
    log_has,
    logged_captures,
    popen,
    sim_cmd,
    sim_events,
    sim_log,
    stop,
    wait_until,
)
from tests.integration.sim_client import Gcs, mavlink
from tests.integration.sitl import read_tlog

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 60
SPEEDUP = 20
TAKE_OVER_SPEEDUP = 10  # wider windows to kill the client in the air
POSITION_ONLY = 2552  # position + yaw (velocity, acceleration and yaw rate ignored)
WITH_ACCELERATION = 2048  # position, velocity, acceleration and yaw
NOTE = ("could not set GUID_TIMEOUT to 0.25 s: flying with position-only setpoints (a "
        "stalled link would let feed-forward fly on for the vehicle's timeout)")


def _sent_masks(log_dir: Path) -> Counter:
    """type_mask of every SET_POSITION_TARGET_LOCAL_NED fly-mission sent."""
    return Counter(m.type_mask for m in read_tlog(log_dir / "flight.tlog")
                   if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED")


@pytest.mark.parametrize("firmware", ["present", "absent", "read-only"])
def test_feed_forward_needs_guided_timeout_set(tmp_path: Path, firmware: str):
    """present: set and read back before arming, then acceleration feed-forward; absent
    (an older build: the set goes unanswered) or read-only (answered with the old value
    and "Param write denied"): position-only setpoints throughout, every capture still
    taken, the vehicle's GUID_TIMEOUT untouched."""
    sim_arg = {"present": [], "absent": ["--sim-arg=--without-param=GUID_TIMEOUT"],
               "read-only": ["--sim-arg=--read-only-param=GUID_TIMEOUT"]}[firmware]
    done, log_dir = fly(tmp_path, "--dry-run", "--speedup", f"{SPEEDUP:g}", "--seed", "3",
                        "--autopilot", "ardupilot", *sim_arg)
    out = done.stdout + done.stderr
    assert done.returncode == 0, out
    records = flight_records(log_dir)
    events = [r["event"] for r in records]
    assert Counter(r["row"] for r in logged_captures(records)) == Counter(
        SMALL_PATH_CAPTURE_ROWS)
    masks = _sent_masks(log_dir)
    sim = sim_log(log_dir)
    vehicle_set = [r for r in sim_events(sim, "param_set") if r["name"] == "GUID_TIMEOUT"]
    assert_landed_disarmed(sim)
    if firmware == "present":
        set_at = events.index("param_set")
        assert records[set_at]["name"] == "GUID_TIMEOUT" and records[set_at]["value"] == 0.25
        assert set_at < events.index("armed"), "set before arming"
        assert [r["value"] for r in vehicle_set] == [0.25]
        assert "feed_forward_off" not in events and NOTE not in out
        assert masks[WITH_ACCELERATION] > 20, masks
        return
    off = events.index("feed_forward_off")
    assert records[off]["reason"] == "GUID_TIMEOUT not set"
    assert off < events.index("armed"), "decided before arming"
    assert "param_set" not in events and not vehicle_set
    assert out.count(NOTE) == 1, out
    assert set(masks) == {POSITION_ONLY} and masks[POSITION_ONLY] > 100, masks
    denied = [r for r in sim_events(sim, "statustext")
              if r["text"] == "Param write denied (GUID_TIMEOUT)"]
    assert bool(denied) is (firmware == "read-only")


def _factory_gcs_failsafe_off(port: int) -> None:
    """FS_GCS_ENABLE 0, ArduCopter's factory value (the stub's default is 5, Land): the
    vehicle keeps its GUIDED target while no client listens."""
    gcs = Gcs(port, speedup=TAKE_OVER_SPEEDUP)
    try:
        assert gcs.wait_heartbeat(5) is not None
        for _ in range(5):
            gcs.m.mav.param_set_send(1, 1, b"FS_GCS_ENABLE", 0.0, mavlink.MAV_PARAM_TYPE_INT32)
            if gcs.recv("PARAM_VALUE", 1.0, lambda m: m.param_id == "FS_GCS_ENABLE"
                        and m.param_value == 0.0) is not None:
                return
        raise AssertionError("FS_GCS_ENABLE not set")
    finally:
        gcs.close()


def test_a_take_over_in_the_air_falls_back_too(tmp_path: Path):
    """--resume taking over a flying ArduPilot whose firmware lacks GUID_TIMEOUT: the
    take-over tries to set it before its first setpoint and, unanswered, flies
    position-only as the first session did (no feed-forward mask in the .tlog of either
    session); every capture once, landed."""
    port = free_udp_port()
    log_dir = tmp_path / "log"
    log_dir.mkdir()
    state_log = tmp_path / "sim_state.jsonl"
    sim = popen(sim_cmd(port, state_log, "--autopilot", "ardupilot", "--seed", "5",
                        "--without-param", "GUID_TIMEOUT", speedup=TAKE_OVER_SPEEDUP))
    link = f"udpin:127.0.0.1:{port}"
    try:
        _factory_gcs_failsafe_off(port)
        client = popen(fly_cmd(log_dir, "--link", link), stdout=tmp_path / "first.out")
        try:
            wait_until(lambda: log_has(log_dir, lambda r: r["event"] == "capture"), 40,
                       "the first capture")
            os.kill(client.pid, signal.SIGKILL)
            client.wait(timeout=5)
        finally:
            stop(client)
        resumed = subprocess.run(fly_cmd(log_dir, "--link", link, "--resume", str(log_dir)),
                                 cwd=ROOT, capture_output=True, text=True, timeout=50)
    finally:
        stop(sim)
    out = resumed.stdout + resumed.stderr
    assert resumed.returncode == 0, out
    records = flight_records(log_dir)
    second = records[[i for i, r in enumerate(records) if r["event"] == "session_start"][1]:]
    events = [r["event"] for r in second]
    assert "taken_over" in events and "armed_by_client" not in events
    assert events.index("feed_forward_off") < events.index("taken_over"), events
    assert NOTE in out
    masks = _sent_masks(log_dir)
    assert set(masks) == {POSITION_ONLY} and masks[POSITION_ONLY] > 100, masks
    assert Counter(r["row"] for r in logged_captures(records)) == Counter(
        SMALL_PATH_CAPTURE_ROWS)
    assert_landed_disarmed(sim_log(state_log))
