"""ArduPilot-flavoured sim-vehicle against a plain pymavlink ground station (notes 2, 9)."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from tests.integration.conftest import free_udp_port, read_jsonl, start_sim
from tests.integration.sim_client import Gcs, mavlink

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 30.0
SPEEDUP = 10.0
M = mavlink
GUIDED, LOITER = 4, 5
CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


@contextmanager
def ap_sim(tmp_path: Path, *extra: str) -> Iterator[tuple[Gcs, Path]]:
    """An ArduPilot-flavoured sim sending to a fresh Gcs; yields (gcs, state log)."""
    port = free_udp_port()
    log = tmp_path / "state.jsonl"
    gcs = Gcs(port, speedup=SPEEDUP)
    args = ["--autopilot", "ardupilot", "--link", f"udpout:127.0.0.1:{port}", "--speedup",
            str(SPEEDUP), "--estimate-delay", "1", "--state-log", str(log), *extra]
    try:
        with start_sim(args):
            hb = gcs.wait_heartbeat(10.0)
            assert hb is not None and hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
            gcs.start_gcs_heartbeat()
            time.sleep(gcs.wall_s(1.2))  # position estimate ready
            yield gcs, log
    finally:
        gcs.close()


def _mode(gcs: Gcs, number: int) -> int:
    return gcs.command_ack(M.MAV_CMD_DO_SET_MODE, CUSTOM, number).result


def _count(gcs: Gcs, seconds_sim: float) -> dict[str, int]:
    counts: dict[str, int] = {}
    deadline = time.monotonic() + gcs.wall_s(seconds_sim)
    while time.monotonic() < deadline:
        msg = gcs.m.recv_match(blocking=True, timeout=0.05)
        if msg is not None:
            counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    return counts


def test_streams_are_silent_until_requested(tmp_path: Path) -> None:
    with ap_sim(tmp_path) as (gcs, _):
        quiet = _count(gcs, 3.0)
        assert set(quiet) <= {"HEARTBEAT", "HOME_POSITION", "STATUSTEXT"}, quiet
        ack = gcs.command_ack(M.MAV_CMD_SET_MESSAGE_INTERVAL,
                              M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 100_000)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        gcs.m.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTENDED_STATUS, 2, 1)
        first = gcs.recv("LOCAL_POSITION_NED", 2.0)
        later = None
        for _ in range(20):
            later = gcs.recv("LOCAL_POSITION_NED", 2.0)
        rate_hz = 20 / ((later.time_boot_ms - first.time_boot_ms) / 1000.0)
        assert rate_hz == pytest.approx(10.0, rel=0.1)  # simulated-time rate
        assert gcs.recv("SYS_STATUS", 2.0) is not None


def test_guided_takeoff_rules_and_position_targets_only_in_guided(tmp_path: Path) -> None:
    with ap_sim(tmp_path) as (gcs, log):
        assert gcs.command_ack(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3).result == \
            M.MAV_RESULT_FAILED  # not armed
        assert _mode(gcs, 99) == M.MAV_RESULT_FAILED
        ack = gcs.command_ack(M.MAV_CMD_DO_SET_MODE, 0, GUIDED)  # no CUSTOM_MODE flag
        assert ack.result == M.MAV_RESULT_UNSUPPORTED
        assert gcs.command_ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        assert gcs.command_ack(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3).result == \
            M.MAV_RESULT_FAILED  # STABILIZE does not take off
        assert _mode(gcs, GUIDED) == M.MAV_RESULT_ACCEPTED
        assert gcs.command_ack(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3).result == \
            M.MAV_RESULT_ACCEPTED
        assert gcs.command_ack(M.MAV_CMD_SET_MESSAGE_INTERVAL,
                               M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50_000).result == 0
        assert gcs.wait_position(0, 0, -3, 0.15, 5.0) is not None
        assert gcs.command_ack(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5).result == \
            M.MAV_RESULT_FAILED  # already flying
        assert _mode(gcs, LOITER) == M.MAV_RESULT_ACCEPTED
        for _ in range(10):
            gcs.send_setpoint(4.0, 0.0, -3.0, 0.0)  # ignored outside GUIDED
            time.sleep(gcs.wall_s(0.1))
        time.sleep(gcs.wall_s(1.0))
        assert gcs.wait_position(0, 0, -3, 0.15, 1.0) is not None
        assert _mode(gcs, GUIDED) == M.MAV_RESULT_ACCEPTED
        gcs.start_setpoints(4.0, 0.0, -3.0, math.pi / 2)
        assert gcs.wait_position(4, 0, -3, 0.3, 5.0) is not None
        gcs.stop_setpoints()
        time.sleep(gcs.wall_s(4.0))  # a position target is held, not timed out
        assert gcs.wait_position(4, 0, -3, 0.3, 1.0) is not None
        assert gcs.command_ack(M.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan).result == 0
        assert gcs.wait_armed(False, gcs.wall_s(15.0)) is not None  # disarms after landing
    states = [r for r in read_jsonl(log) if r["kind"] == "state"]
    in_loiter = [s for s in states if s["mode"] == "LOITER"]
    assert in_loiter and max(abs(s["north_m"]) for s in in_loiter) < 0.2
    assert states[-1]["on_ground"] and not states[-1]["armed"]


def test_armed_without_takeoff_disarms_after_disarm_delay(tmp_path: Path) -> None:
    with ap_sim(tmp_path) as (gcs, log):
        assert _mode(gcs, GUIDED) == M.MAV_RESULT_ACCEPTED
        assert gcs.command_ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert gcs.wait_armed(False, gcs.wall_s(12.0)) is not None
    armed = [r for r in read_jsonl(log) if r.get("event") == "armed"]
    assert [a["armed"] for a in armed] == [True, False]
    assert armed[1]["t_s"] - armed[0]["t_s"] == pytest.approx(10.0, abs=0.2)


def test_arming_refused_with_reason_and_nan_params_rejected_loudly(tmp_path: Path) -> None:
    port = free_udp_port()
    gcs = Gcs(port, speedup=SPEEDUP)
    args = ["--autopilot", "ardupilot", "--link", f"udpout:127.0.0.1:{port}", "--speedup",
            str(SPEEDUP), "--estimate-delay", "5"]
    try:
        with start_sim(args) as proc:
            assert gcs.wait_heartbeat(10.0) is not None
            gcs.send_heartbeat()
            ack = gcs.command_ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert ack.result == M.MAV_RESULT_FAILED
            assert gcs.saw_text("Need Position Estimate", 1.0)
            ack = gcs.command_ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE,
                                  1e5, math.nan, math.nan, math.nan, math.nan, math.nan)
            assert ack.result == M.MAV_RESULT_DENIED
            assert gcs.saw_text("NaN in param3", 1.0)
            assert proc.poll() is None
    finally:
        gcs.close()


def test_camera_feedback_from_the_autopilot(tmp_path: Path) -> None:
    with ap_sim(tmp_path) as (gcs, log):
        ack = gcs.command_ack(M.MAV_CMD_DO_DIGICAM_CONTROL, 0, 0, 0, 0, 1, 0, 7)
        assert ack.result == M.MAV_RESULT_ACCEPTED and ack.get_srcComponent() == 1
        fb = gcs.recv("CAMERA_FEEDBACK", 2.0)
        assert fb is not None and fb.get_srcComponent() == 1 and fb.img_idx == 1
        ack = gcs.command_ack(M.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 8)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        fb = gcs.recv("CAMERA_FEEDBACK", 2.0)
        assert fb.img_idx == 2 and fb.completed_captures == 2
        time.sleep(gcs.wall_s(2.5))
        gcs.command_ack(M.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 8)  # same seq: no new photo
        assert gcs.recv("CAMERA_FEEDBACK", 2.0).img_idx == 2
    assert len([r for r in read_jsonl(log) if r["kind"] == "capture"]) == 2
