"""PX4-flavoured sim-vehicle against a plain pymavlink ground station.

Each test checks one rule of the real autopilot (MAVLINK_NOTES sections 1, 3, 4, 7) on the
wire, and what really happened in the simulator's --state-log.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from tests.integration.conftest import free_udp_port, read_jsonl, start_sim
from tests.integration.sim_client import PX4_HOLD, PX4_OFFBOARD, Gcs, mavlink, px4_mode

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 30.0
SPEEDUP = 10.0
M = mavlink
LOITER = px4_mode(4, 3)
OFFBOARD = px4_mode(6, 0)
LAND = px4_mode(4, 6)


@contextmanager
def px4_sim(tmp_path: Path, *extra: str, speedup: float = SPEEDUP,
            estimate_delay_s: float = 1.0) -> Iterator[tuple[Gcs, Path]]:
    """A PX4-flavoured sim sending to a fresh Gcs; yields (gcs, state log)."""
    port = free_udp_port()
    log = tmp_path / "state.jsonl"
    gcs = Gcs(port, speedup=speedup)
    args = ["--link", f"udpout:127.0.0.1:{port}", "--speedup", str(speedup),
            "--estimate-delay", str(estimate_delay_s), "--state-log", str(log), *extra]
    try:
        with start_sim(args):
            assert gcs.wait_heartbeat(10.0) is not None
            gcs.start_gcs_heartbeat()
            yield gcs, log
    finally:
        gcs.close()


def _events(log: Path, name: str) -> list[dict]:
    return [r for r in read_jsonl(log) if r.get("event") == name]


def _arm_and_take_off(gcs: Gcs) -> None:
    ack = gcs.command_ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    nan = math.nan
    ack = gcs.command_ack(M.MAV_CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan, nan, nan)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait_mode(LOITER, 10.0) is not None  # AUTO.TAKEOFF, then AUTO.LOITER


def test_arming_is_refused_until_the_position_estimate_is_ready(tmp_path: Path) -> None:
    with px4_sim(tmp_path, estimate_delay_s=4.0) as (gcs, log):
        ack = gcs.command_ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
        assert gcs.saw_text("Arming denied", 1.0)
        deadline = time.monotonic() + gcs.wall_s(8.0)
        result = ack.result
        while result != M.MAV_RESULT_ACCEPTED and time.monotonic() < deadline:
            time.sleep(gcs.wall_s(0.5))
            result = gcs.command_ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result
        assert result == M.MAV_RESULT_ACCEPTED
        assert gcs.wait_armed(True, 2.0) is not None
    armed = _events(log, "armed")
    assert armed and armed[0]["armed"] and armed[0]["t_s"] >= 4.0


def test_nan_takeoff_uses_mis_takeoff_alt_and_offboard_needs_a_stream(tmp_path: Path) -> None:
    # --ideal: the take-off height (MIS_TAKEOFF_ALT) is told to 0.2 m on the estimate,
    # which wanders 0.3 m on the default PX4 flavour
    with px4_sim(tmp_path, "--ideal") as (gcs, log):
        gcs.m.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 3.0, M.MAV_PARAM_TYPE_REAL32)
        echo = gcs.recv("PARAM_VALUE", 2.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT")
        assert echo is not None and echo.param_value == pytest.approx(3.0)
        time.sleep(gcs.wall_s(1.5))
        _arm_and_take_off(gcs)
        assert gcs.wait_position(0.0, 0.0, -3.0, 0.2, 5.0) is not None

        ack = gcs.set_mode_px4(*PX4_OFFBOARD)  # armed, no setpoint stream yet
        assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED
        gcs.start_setpoints(2.0, 0.0, -3.0, 0.0)
        time.sleep(gcs.wall_s(1.2))
        ack = gcs.set_mode_px4(*PX4_OFFBOARD)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert gcs.wait_mode(OFFBOARD, 3.0) is not None
        assert gcs.wait_position(2.0, 0.0, -3.0, 0.3, 5.0) is not None
    states = [r for r in read_jsonl(log) if r["kind"] == "state"]
    assert max(-s["down_m"] for s in states) == pytest.approx(3.0, abs=0.15)


def test_offboard_loss_holds_then_lands_and_disarms(tmp_path: Path) -> None:
    # --ideal: reaching the setpoint and holding the height are told to 0.2 m, below the
    # default PX4 flavour's hover wander
    with px4_sim(tmp_path, "--failsafe-land-after", "3", "--ideal") as (gcs, log):
        time.sleep(gcs.wall_s(1.0))
        _arm_and_take_off(gcs)
        gcs.start_setpoints(0.0, 1.0, -2.5, 0.0)
        time.sleep(gcs.wall_s(1.2))
        assert gcs.set_mode_px4(*PX4_OFFBOARD).result == M.MAV_RESULT_ACCEPTED
        assert gcs.wait_position(0.0, 1.0, -2.5, 0.2, 5.0) is not None
        gcs.stop_setpoints()
        stopped_s = gcs.recv("LOCAL_POSITION_NED", 1.0).time_boot_ms / 1000.0
        assert gcs.wait_mode(LOITER, gcs.wall_s(3.0)) is not None
        assert gcs.saw_text("offboard signal lost", 1.0)
        assert gcs.wait_mode(LAND, gcs.wall_s(6.0)) is not None
        assert gcs.wait_armed(False, gcs.wall_s(15.0)) is not None
    records = read_jsonl(log)
    modes = [r for r in records if r.get("event") == "mode"]
    hold = next(r for r in modes if r["reason"] == "offboard signal lost")
    land = next(r for r in modes if r["reason"] == "failsafe hold timed out")
    assert land["t_s"] - hold["t_s"] == pytest.approx(3.0, abs=0.2)
    assert 0.8 <= hold["t_s"] - stopped_s <= 1.4  # COM_OF_LOSS_T = 1 s
    states = [r for r in records if r["kind"] == "state"]
    during_hold = [s for s in states if hold["t_s"] + 0.5 < s["t_s"] < land["t_s"]]
    assert during_hold and all(abs(s["down_m"] + 2.5) < 0.2 for s in during_hold)
    assert states[-1]["on_ground"] and not states[-1]["armed"]


def test_repeated_commands_are_acked_but_run_once(tmp_path: Path) -> None:
    with px4_sim(tmp_path) as (gcs, log):
        # MAVSDK-style resend: same command, same params, confirmation 0, twice.
        for _ in range(2):
            gcs.command(M.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 0, target_component=100)
        acks = [gcs.ack(M.MAV_CMD_IMAGE_START_CAPTURE, 2.0) for _ in range(2)]
        assert all(a is not None and a.result == M.MAV_RESULT_ACCEPTED for a in acks)
        assert all(a.get_srcComponent() == 100 for a in acks)
        assert gcs.recv("CAMERA_IMAGE_CAPTURED", 1.0) is not None
        assert gcs.recv("CAMERA_IMAGE_CAPTURED", gcs.wall_s(1.0)) is None
        # An unknown command still gets an ack, quickly.
        t0 = time.monotonic()
        ack = gcs.command_ack(31999, 1, 2, 3)
        assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED
        assert time.monotonic() - t0 < 0.5
    captures = [r for r in read_jsonl(log) if r["kind"] == "capture"]
    assert len(captures) == 1
    assert len(_events(log, "command_duplicate")) == 1


def test_camera_sequence_numbers_never_take_a_second_photo(tmp_path: Path) -> None:
    # --ideal: a repeat is told from a new photo by its position too (home, to 1e-7 deg);
    # the default PX4 flavour's estimate wanders on the ground as in the air
    with px4_sim(tmp_path, "--ideal") as (gcs, log):
        cam_hb = gcs.recv("HEARTBEAT", 3.0, lambda m: m.get_srcComponent() == 100)
        assert cam_hb is not None and cam_hb.type == M.MAV_TYPE_CAMERA
        indices = []
        for seq in (1, 2, 2, 3):
            # the answers within 2 vehicle s (20 wall s only if the vehicle goes silent)
            gcs.command(M.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, seq, target_component=100)
            ack = gcs.recv("COMMAND_ACK", 20.0, sim_timeout_s=2.0,
                           cond=lambda m: m.command == M.MAV_CMD_IMAGE_START_CAPTURE)
            assert ack is not None, "no ack within 2 vehicle s"
            assert ack.result == M.MAV_RESULT_ACCEPTED and ack.get_srcComponent() == 100
            img = gcs.recv("CAMERA_IMAGE_CAPTURED", 20.0, sim_timeout_s=2.0)
            assert img is not None and img.get_srcComponent() == 100 and img.capture_result == 1
            assert img.lat == pytest.approx(495938000, abs=2) and img.relative_alt == 0
            indices.append(img.image_index)
            # beyond the simulator's 2 s command de-duplication window, on its clock: it
            # stamps a command when it reads it, at or before the shot, and reads the next
            # one after a message stamped 2.5 s past the shot
            assert gcs.wait_until_vehicle_s(img.time_boot_ms / 1000.0 + 2.5)
        assert indices == [0, 1, 1, 2]
    captures = [r for r in read_jsonl(log) if r["kind"] == "capture"]
    assert [c["seq"] for c in captures] == [1, 2, 3]
    assert len(_events(log, "capture_repeat")) == 1


def test_ground_station_basics(tmp_path: Path) -> None:
    with px4_sim(tmp_path) as (gcs, _):
        ack = gcs.command_ack(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        version = gcs.recv("AUTOPILOT_VERSION", 2.0)
        assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        gcs.m.mav.param_request_list_send(1, 1)
        values = {}
        while True:
            pv = gcs.recv("PARAM_VALUE", 1.0)
            if pv is None:
                break
            values[pv.param_index] = pv
        counts = {pv.param_count for pv in values.values()}
        assert len(counts) == 1 and len(values) == counts.pop()
        names = {pv.param_id for pv in values.values()}
        assert {"MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "COM_OBL_RC_ACT"} <= names
        gcs.m.mav.mission_request_list_send(1, 1, 0)
        count = gcs.recv("MISSION_COUNT", 2.0)
        assert count is not None and count.count == 0
        ack = gcs.command_ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 1e6)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert gcs.set_mode_px4(*PX4_HOLD).result == M.MAV_RESULT_ACCEPTED
