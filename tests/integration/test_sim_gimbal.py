"""sim-vehicle's gimbal on the wire, as the real PX4 and ArduPilot expose theirs.

A plain pymavlink ground station (tests/integration/sim_client.py, not the project's link/)
discovers the gimbal, commands it and reads back what each flavour reports; the simulator's
state log says where the gimbal really pointed. The expected answers are the ones measured
on the real SITLs (docs/simulator.md, "Gimbal: what the real autopilots do").
"""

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
TEST_TIMEOUT_S = 40.0
SPEEDUP = 10.0
M = mavlink
NAN = math.nan
PITCHYAW = M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW
CONFIGURE = M.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE
REQUEST = M.MAV_CMD_REQUEST_MESSAGE
GIMBAL = M.MAV_COMP_ID_GIMBAL
RATE_DEG_S = 30.0


@contextmanager
def sim(tmp_path: Path, autopilot: str, *extra: str) -> Iterator[tuple[Gcs, Path]]:
    """A sim-vehicle of `autopilot` flavour sending to a fresh Gcs; yields (gcs, state log)."""
    port = free_udp_port()
    log = tmp_path / "state.jsonl"
    gcs = Gcs(port, speedup=SPEEDUP)
    args = ["--autopilot", autopilot, "--link", f"udpout:127.0.0.1:{port}", "--speedup",
            str(SPEEDUP), "--estimate-delay", "1", "--state-log", str(log),
            "--gimbal-rate", str(RATE_DEG_S), *extra]
    try:
        with start_sim(args):
            assert gcs.wait_heartbeat(10.0) is not None
            gcs.start_gcs_heartbeat()
            yield gcs, log
    finally:
        gcs.close()


def pitch_deg(msg) -> float:
    """Pitch of GIMBAL_DEVICE_ATTITUDE_STATUS.q (ZYX Euler), degrees, positive up."""
    w, x, y, z = msg.q
    return math.degrees(math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x)))))


def attitudes(gcs: Gcs, sim_s: float, component: int) -> list:
    """Every GIMBAL_DEVICE_ATTITUDE_STATUS from `component` for sim_s simulated seconds."""
    out = []
    end = time.monotonic() + gcs.wall_s(sim_s)
    while (left := end - time.monotonic()) > 0:
        msg = gcs.recv("GIMBAL_DEVICE_ATTITUDE_STATUS", left,
                       lambda m: m.get_srcComponent() == component)
        if msg is not None:
            out.append(msg)
    return out


def take_control(gcs: Gcs) -> None:
    """DO_GIMBAL_MANAGER_CONFIGURE: this GCS (255/190) becomes primary control."""
    ack = gcs.command_ack(CONFIGURE, 255, 190, -1, -1, 0, 0, 0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED


def point(gcs: Gcs, pitch: float, yaw: float = 0.0, flags: int = 0):
    """DO_GIMBAL_MANAGER_PITCHYAW with NaN rates (as MAVSDK sends it); its ack."""
    return gcs.command_ack(PITCHYAW, pitch, yaw, NAN, NAN, flags, 0, 0)


def gimbal_states(log: Path) -> list[tuple[float, float]]:
    """(t_s, true pitch deg) from the state log's state records."""
    return [(r["t_s"], math.degrees(r["gimbal_pitch_rad"])) for r in read_jsonl(log)
            if r["kind"] == "state" and "gimbal_pitch_rad" in r]


def test_px4_discovery_device_component_and_manager(tmp_path: Path) -> None:
    with sim(tmp_path, "px4") as (gcs, _):
        hb = gcs.recv("HEARTBEAT", 3.0, lambda m: m.get_srcComponent() == GIMBAL)
        assert hb is not None and hb.type == M.MAV_TYPE_GIMBAL
        assert hb.autopilot == M.MAV_AUTOPILOT_INVALID
        status = gcs.recv("GIMBAL_MANAGER_STATUS", gcs.wall_s(5.0))  # 0.5 Hz unasked
        assert status.get_srcComponent() == 1 and status.gimbal_device_id == GIMBAL
        assert (status.primary_control_sysid, status.primary_control_compid) == (0, 0)
        reports = attitudes(gcs, 1.5, GIMBAL)
        stamps = [m.time_boot_ms for m in reports]
        gaps = sorted(b - a for a, b in zip(stamps, stamps[1:], strict=False))
        assert len(gaps) >= 5 and 90 <= gaps[len(gaps) // 2] <= 110  # 10 Hz (vehicle clock)
        assert reports[-1].gimbal_device_id == 0 and abs(pitch_deg(reports[-1])) < 1e-3

        assert gcs.command_ack(REQUEST, 280).result == M.MAV_RESULT_ACCEPTED
        info = gcs.recv("GIMBAL_MANAGER_INFORMATION", 2.0)
        assert info.get_srcComponent() == 1 and info.gimbal_device_id == GIMBAL
        assert info.cap_flags == 132530  # as the real PX4 1.15
        ack = gcs.command_ack(REQUEST, 283, target_component=GIMBAL)
        assert ack.result == M.MAV_RESULT_ACCEPTED and ack.get_srcComponent() == GIMBAL
        dev = gcs.recv("GIMBAL_DEVICE_INFORMATION", 2.0)
        assert dev.get_srcComponent() == GIMBAL
        assert math.degrees(dev.pitch_min) == pytest.approx(-90.0)
        assert math.degrees(dev.pitch_max) == pytest.approx(30.0)
        for msg_id in (283, 158):  # not the autopilot's to give (PX4 says DENIED)
            assert gcs.command_ack(REQUEST, msg_id).result == M.MAV_RESULT_DENIED


def test_px4_pitchyaw_needs_control_then_moves_at_the_rate_limit(tmp_path: Path) -> None:
    with sim(tmp_path, "px4") as (gcs, log):
        assert point(gcs, -60.0).result == M.MAV_RESULT_DENIED  # nobody took control
        take_control(gcs)
        status = gcs.recv("GIMBAL_MANAGER_STATUS", gcs.wall_s(5.0),
                          lambda m: m.primary_control_sysid == 255)
        assert status is not None and status.primary_control_compid == 190
        ack = point(gcs, -60.0)
        assert ack.result == M.MAV_RESULT_ACCEPTED and ack.get_srcComponent() == 1
        reports = attitudes(gcs, 3.0, GIMBAL)
        pitches = [pitch_deg(m) for m in reports]
        times = [m.time_boot_ms / 1000.0 for m in reports]
        assert pitches[-1] == pytest.approx(-60.0, abs=0.01)
        moving = [i for i in range(1, len(pitches)) if abs(pitches[i] - pitches[i - 1]) > 0.01]
        assert len(moving) >= 10  # ~2 s of motion at 30 deg/s, reported at 10 Hz
        for i in moving:
            rate = abs(pitches[i] - pitches[i - 1]) / (times[i] - times[i - 1])
            assert rate <= RATE_DEG_S * 1.15
        # Beyond the limits: accepted (PX4 does not check), the device stops at +30.
        assert point(gcs, 60.0).result == M.MAV_RESULT_ACCEPTED
        assert pitch_deg(attitudes(gcs, 3.6, GIMBAL)[-1]) == pytest.approx(30.0, abs=0.01)
        # Released: refused again.
        assert gcs.command_ack(CONFIGURE, -3, -3, -1, -1, 0, 0, 0).result == 0
        assert point(gcs, 0.0).result == M.MAV_RESULT_DENIED
    truth = gimbal_states(log)
    assert min(p for _, p in truth) == pytest.approx(-60.0, abs=0.01)
    assert max(p for _, p in truth) == pytest.approx(30.0, abs=0.01)


def test_px4_aux_reports_the_servo_command_from_the_autopilot(tmp_path: Path) -> None:
    with sim(tmp_path, "px4", "--px4-gimbal", "aux") as (gcs, log):
        assert gcs.recv("HEARTBEAT", gcs.wall_s(2.5),
                        lambda m: m.get_srcComponent() == GIMBAL) is None
        assert gcs.command_ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, 285, 100_000).result == 0
        take_control(gcs)
        assert point(gcs, -60.0).result == M.MAV_RESULT_ACCEPTED
        reports = attitudes(gcs, 0.5, 1)
        assert reports and all(m.flags == 30 and m.gimbal_device_id == 0 for m in reports)
        assert pitch_deg(reports[0]) == pytest.approx(-60.0, abs=0.01)  # at once
        assert point(gcs, 20.0, 30.0).result == M.MAV_RESULT_ACCEPTED
        m = attitudes(gcs, 0.3, 1)[-1]
        assert pitch_deg(m) == pytest.approx(20.0, abs=0.01)
        w, x, y, z = m.q  # the real PX4 reported [0.9513, -0.0449, 0.1677, 0.2549]
        assert (w, x, y, z) == pytest.approx((0.9513, -0.0449, 0.1677, 0.2549), abs=1e-4)
    truth = gimbal_states(log)
    after = [p for t, p in truth if p < -1.0]
    assert after and after[0] > -10.0  # the servo itself moved at 30 deg/s, not at once


def test_ardupilot_mount_inside_the_autopilot(tmp_path: Path) -> None:
    with sim(tmp_path, "ardupilot") as (gcs, log):
        assert gcs.recv("GIMBAL_DEVICE_ATTITUDE_STATUS", gcs.wall_s(2.0)) is None  # unasked
        assert gcs.command_ack(REQUEST, 280).result == M.MAV_RESULT_ACCEPTED
        info = gcs.recv("GIMBAL_MANAGER_INFORMATION", 2.0)
        assert info.gimbal_device_id == 1 and info.cap_flags == 205027
        assert math.degrees(info.pitch_min) == pytest.approx(-90.0)
        assert math.degrees(info.pitch_max) == pytest.approx(30.0)
        assert gcs.command_ack(REQUEST, 285).result == M.MAV_RESULT_ACCEPTED
        boot = gcs.recv("GIMBAL_DEVICE_ATTITUDE_STATUS", 2.0)
        assert boot.flags == 44 and boot.gimbal_device_id == 1
        assert pitch_deg(boot) == pytest.approx(-30.0, abs=0.01)  # RC targeting, centred
        for msg_id in (158, 283):
            assert gcs.command_ack(REQUEST, msg_id).result == M.MAV_RESULT_FAILED
        assert gcs.command_ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, 285, 100_000).result == 0
        assert point(gcs, -120.0).result == M.MAV_RESULT_ACCEPTED  # anyone; clamped
        down = attitudes(gcs, 0.3, 1)[-1]
        assert pitch_deg(down) == pytest.approx(-90.0, abs=0.05)  # float32 q
        assert point(gcs, 10.0, 30.0, flags=16).result == M.MAV_RESULT_ACCEPTED
        m = attitudes(gcs, 0.3, 1)[-1]
        assert pitch_deg(m) == pytest.approx(10.0, abs=0.01) and m.flags == 60  # tilt only
        assert point(gcs, -20.0).result == M.MAV_RESULT_ACCEPTED
        assert gcs.command_ack(PITCHYAW, -20, 0, NAN, NAN, 0, 0, 154).result == \
            M.MAV_RESULT_FAILED  # no gimbal device 154
        assert gcs.command_ack(M.MAV_CMD_DO_MOUNT_CONTROL, -50, 0, 0, 0, 0, 0, 2).result == 0
        assert pitch_deg(attitudes(gcs, 0.3, 1)[-1]) == pytest.approx(-50.0, abs=0.01)
        gcs.m.mav.gimbal_manager_set_pitchyaw_send(1, 1, 0, 0, math.radians(-5), 0, NAN, NAN)
        assert pitch_deg(attitudes(gcs, 0.3, 1)[-1]) == pytest.approx(-5.0, abs=0.01)
    truth = gimbal_states(log)
    assert truth[0][1] == pytest.approx(-30.0, abs=0.01)
    # The servo report is open loop: it said -90 while the mount was still on its way.
    when = down.time_boot_ms / 1000.0
    true_then = min(truth, key=lambda tp: abs(tp[0] - when))[1]
    assert -70.0 < true_then < -30.0  # 30 deg/s: -90 is more than 2 s away


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_no_gimbal_answers_as_the_real_autopilot_without_one(tmp_path: Path,
                                                             autopilot: str) -> None:
    commands = [(PITCHYAW, -30, 0, NAN, NAN, 0, 0, 0), (CONFIGURE, 255, 190, -1, -1, 0, 0, 0),
                (M.MAV_CMD_DO_MOUNT_CONTROL, -30, 0, 0, 0, 0, 0, 2),
                (M.MAV_CMD_DO_MOUNT_CONFIGURE, 2, 0, 0, 0, 0, 0, 0)]
    with sim(tmp_path, autopilot, "--no-gimbal") as (gcs, _):
        for command, *params in commands:
            ack = gcs.command_ack(command, *params, timeout_s=gcs.wall_s(2.0))
            if autopilot == "px4":
                assert ack is None, command  # PX4 never acks them without its gimbal module
            else:
                assert ack.result == M.MAV_RESULT_FAILED, command
        requested = {msg_id: gcs.command_ack(REQUEST, msg_id).result
                     for msg_id in (280, 281, 285, 158, 283)}
        if autopilot == "px4":
            assert set(requested.values()) == {M.MAV_RESULT_DENIED}
        else:
            assert requested == {280: 0, 281: 0, 285: 0, 158: 4, 283: 4}
        assert gcs.command_ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, 285, 100_000).result == 0
        no_stream = gcs.command_ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, 158, 100_000).result
        assert no_stream == (M.MAV_RESULT_FAILED if autopilot == "px4" else M.MAV_RESULT_DENIED)
        assert gcs.recv(["GIMBAL_DEVICE_ATTITUDE_STATUS", "GIMBAL_MANAGER_INFORMATION",
                         "GIMBAL_MANAGER_STATUS"], gcs.wall_s(2.0)) is None
        assert gcs.recv("HEARTBEAT", 0.1, lambda m: m.get_srcComponent() == GIMBAL) is None


def test_gimbal_fail_acks_but_stops_short(tmp_path: Path) -> None:
    with sim(tmp_path, "px4", "--gimbal-fail", "1", "--seed", "3") as (gcs, log):
        take_control(gcs)
        assert point(gcs, -60.0).result == M.MAV_RESULT_ACCEPTED
        final = pitch_deg(attitudes(gcs, 3.0, GIMBAL)[-1])
        assert -48.0 <= final <= -12.0  # stalled 20-80 % of the way, and reported so
    events = [r for r in read_jsonl(log) if r.get("event") == "gimbal_command"]
    assert events and events[-1]["stalls"] is True
    assert gimbal_states(log)[-1][1] == pytest.approx(final, abs=0.05)


def test_capture_record_carries_the_true_gimbal_pitch(tmp_path: Path) -> None:
    with sim(tmp_path, "px4") as (gcs, log):
        take_control(gcs)
        assert point(gcs, -45.0).result == M.MAV_RESULT_ACCEPTED
        ack = gcs.command_ack(M.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 1,
                              target_component=M.MAV_COMP_ID_CAMERA)  # at once: still moving
        assert ack.result == M.MAV_RESULT_ACCEPTED
        time.sleep(gcs.wall_s(2.0))
        ack = gcs.command_ack(M.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 2,
                              target_component=M.MAV_COMP_ID_CAMERA)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert gcs.recv("CAMERA_IMAGE_CAPTURED", 2.0, lambda m: m.image_index == 1)
    records = read_jsonl(log)
    captures = [r for r in records if r["kind"] == "capture"]
    assert len(captures) == 2
    commanded_s = next(r["t_s"] for r in records if r.get("event") == "gimbal_command")
    # From level towards -45 at 30 deg/s: where it truly was when the shutter opened (within
    # one simulator step, 0.05 s), however late the client's capture command came.
    expected = max(-45.0, -RATE_DEG_S * (captures[0]["t_s"] - commanded_s))
    assert math.degrees(captures[0]["gimbal_pitch_rad"]) == pytest.approx(expected, abs=2.0)
    assert math.degrees(captures[1]["gimbal_pitch_rad"]) == pytest.approx(-45.0, abs=0.01)


def upload(gcs: Gcs, items: list[tuple[int, int, tuple[float, ...], int, int, float]]) -> int:
    """Upload (frame, command, params 1-4, x, y, z) items; the MISSION_ACK type."""
    gcs.m.mav.mission_count_send(1, 1, len(items), 0)
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        msg = gcs.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 1.0)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            return msg.type
        frame, command, params, x, y, z = items[msg.seq]
        gcs.m.mav.mission_item_int_send(1, 1, msg.seq, frame, command, 0, 1, *params, x, y, z,
                                        0)
    raise AssertionError("no MISSION_ACK")


REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
CMD = M.MAV_FRAME_MISSION
CAPTURE = (CMD, M.MAV_CMD_IMAGE_START_CAPTURE, (0, 0, 1, 1), 0, 0, 0.0)


@pytest.mark.parametrize(("autopilot", "gimbal_items", "expected_deg"), [
    ("px4", [(CMD, CONFIGURE, (-2, -2, -1, -1), 0, 0, 0.0),
             (CMD, PITCHYAW, (-45, 0, NAN, NAN), 0, 0, 0.0)], -45.0),
    ("px4", [(CMD, PITCHYAW, (-45, 0, NAN, NAN), 0, 0, 0.0)], 0.0),  # never took control
    ("px4", [(CMD, M.MAV_CMD_DO_MOUNT_CONTROL, (-45, 0, 0, 0), 0, 0, 2.0)], -45.0),
    ("ardupilot", [(CMD, PITCHYAW, (-45, 0, NAN, NAN), 0, 0, 0.0)], -45.0),
    ("ardupilot", [(CMD, M.MAV_CMD_DO_MOUNT_CONTROL, (-45, 0, 0, 0), 0, 0, 2.0)], -45.0),
], ids=["px4-configure-pitchyaw", "px4-pitchyaw-without-control", "px4-mount-control",
        "ardupilot-pitchyaw", "ardupilot-mount-control"])
def test_mission_gimbal_items_run_as_the_real_mission_engines(
        tmp_path: Path, autopilot: str, gimbal_items: list, expected_deg: float) -> None:
    takeoff = (REL, M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, NAN), 0, 0, 2.0)
    hover = (REL, M.MAV_CMD_NAV_WAYPOINT, (2.0, 0, 0, NAN), 0, 0, 2.0)  # hold 2 s
    land = (REL, M.MAV_CMD_NAV_LAND, (0, 0, 0, NAN), 0, 0, 0.0)
    # ArduPilot runs the DO items after a NAV item once the next NAV item starts.
    items = [takeoff, *gimbal_items, hover, CAPTURE, land]
    if autopilot == "ardupilot":
        items = [(REL, M.MAV_CMD_NAV_WAYPOINT, (0, 0, 0, 0), 0, 0, 0.0), *items]  # home
    with sim(tmp_path, autopilot) as (gcs, log):
        assert upload(gcs, items) == M.MAV_MISSION_ACCEPTED
        time.sleep(gcs.wall_s(1.5))  # the estimate is ready after 1 s
        if autopilot == "ardupilot":
            assert gcs.command_ack(M.MAV_CMD_DO_SET_MODE, 1, 4).result == 0  # GUIDED
        assert gcs.command_ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert gcs.command_ack(M.MAV_CMD_MISSION_START, 0, 0).result == 0
        assert gcs.recv(["CAMERA_IMAGE_CAPTURED", "CAMERA_FEEDBACK"], gcs.wall_s(20.0))
    records = read_jsonl(log)
    runs = [r for r in records if r.get("event") == "mission_gimbal"]
    assert [r["result"] for r in runs][-1] == (2 if expected_deg == 0.0 else 0)
    capture = next(r for r in records if r["kind"] == "capture")
    assert math.degrees(capture["gimbal_pitch_rad"]) == pytest.approx(expected_deg, abs=0.01)
