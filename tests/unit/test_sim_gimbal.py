"""sim/gimbal.py and sim/gimbal_manager.py without a socket: motion, limits, the stall fault,
the quaternion convention and each flavour's command rules (docs/simulator.md, "Gimbal")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.gimbal import GimbalDevice, GimbalSpec, euler_quaternion
from sim.gimbal_manager import CONFIGURE, MOUNT_CONTROL, PITCHYAW, GimbalManager
from sim.wire import mavlink, new_mav, new_parser

M = mavlink
NAN = math.nan
SPEC = GimbalSpec(rate_rad_s=math.radians(30.0))


class Frames:
    """Collects what a component sends (the bytes a socket would carry)."""

    def __init__(self) -> None:
        self.data = b""

    def write(self, data: bytes) -> None:
        """pymavlink's writer interface."""
        self.data += data

    def messages(self) -> list:
        """Everything sent so far, decoded."""
        return new_parser().parse_buffer(self.data) or []


def _manager(flavour: str, spec: GimbalSpec = SPEC) -> tuple[GimbalManager, Frames, list]:
    out, events = Frames(), []
    mav = new_mav(out, 1)
    dev = new_mav(out, M.MAV_COMP_ID_GIMBAL) if flavour == "px4" else None
    manager = GimbalManager(flavour, spec, np.random.default_rng(0), mav, dev, lambda: 0.0,
                            lambda: 0.0, lambda name, **kw: events.append((name, kw)))
    return manager, out, events


def test_quaternion_is_the_one_the_real_px4_sent():
    assert euler_quaternion(math.radians(20), math.radians(30)) == pytest.approx(
        [0.9513, -0.0449, 0.1677, 0.2549], abs=1e-4)
    assert euler_quaternion(math.radians(-45), 0.0) == pytest.approx(
        [0.9239, 0.0, -0.3827, 0.0], abs=1e-4)


def test_device_moves_at_its_rate_and_stops_at_its_limits():
    d = GimbalDevice(SPEC, np.random.default_rng(0))
    d.point(math.radians(-60), 0.0, False, 0.0)
    d.step(1.0, 0.0)
    assert math.degrees(d.pitch_rad) == pytest.approx(-30.0)
    assert math.degrees(d.pitch_rate_rad_s) == pytest.approx(-30.0)
    d.step(1.5, 0.0)
    assert math.degrees(d.pitch_rad) == pytest.approx(-60.0)
    d.point(math.radians(80), 0.0, False, 0.0)
    d.step(10.0, 0.0)
    assert math.degrees(d.pitch_rad) == pytest.approx(30.0)  # the +30 limit


def test_yaw_lock_holds_north_while_the_vehicle_turns():
    d = GimbalDevice(GimbalSpec(rate_rad_s=10.0), np.random.default_rng(0))
    d.point(0.0, 0.0, True, 0.0)
    d.step(1.0, math.radians(40))
    assert math.degrees(d.yaw_rad) == pytest.approx(-40.0)


@pytest.mark.parametrize("seed", range(5))
def test_stall_fault_stops_between_a_fifth_and_four_fifths(seed: int):
    d = GimbalDevice(GimbalSpec(fail_probability=1.0), np.random.default_rng(seed))
    d.point(math.radians(-50), 0.0, False, 0.0)
    d.step(30.0, 0.0)
    assert -40.0 <= math.degrees(d.pitch_rad) <= -10.0
    assert d.stalls == 1


def test_px4_denies_pitchyaw_until_configure_and_after_release():
    g, _, events = _manager("px4")
    me = (255, 190)
    assert g.command(PITCHYAW, (-30, 0, NAN, NAN, 0, 0, 0), me) == M.MAV_RESULT_DENIED
    assert events[-1][0] == "gimbal_denied"
    assert g.command(CONFIGURE, (255, 190, -1, -1, 0, 0, 0), me) == M.MAV_RESULT_ACCEPTED
    assert g.command(PITCHYAW, (-30, 0, NAN, NAN, 0, 0, 0), me) == M.MAV_RESULT_ACCEPTED
    assert g.command(CONFIGURE, (-3, -3, -1, -1, 0, 0, 0), (9, 9)) == 0  # not in control
    assert g.primary == me
    g.command(CONFIGURE, (-3, -3, -1, -1, 0, 0, 0), me)
    assert g.primary == (0, 0)
    assert g.command(PITCHYAW, (-30, 0, NAN, NAN, 0, 0, 0), me) == M.MAV_RESULT_DENIED


def test_px4_mission_mount_control_takes_control_itself():
    g, _, _ = _manager("px4")
    assert g.mission_command(PITCHYAW, (-30, 0, NAN, NAN, 0, 0, 0)) == M.MAV_RESULT_DENIED
    assert g.mission_command(MOUNT_CONTROL, (-30, 0, 0, 0, 0, 0, 2)) == M.MAV_RESULT_ACCEPTED
    assert g.primary == (1, 1)
    assert math.degrees(g.device.target_pitch_rad) == pytest.approx(-30.0)


def test_ardupilot_clamps_accepts_anyone_and_reports_the_servo_command():
    g, out, _ = _manager("ardupilot")
    assert math.degrees(g.device.pitch_rad) == pytest.approx(-30.0)  # RC centre of -90..30
    assert g.command(PITCHYAW, (-120, 0, NAN, NAN, 0, 0, 0), (7, 7)) == M.MAV_RESULT_ACCEPTED
    assert g.command(PITCHYAW, (NAN, 0, 5, NAN, 0, 0, 0), (7, 7)) == M.MAV_RESULT_FAILED
    g.attitude_status()
    msg = [m for m in out.messages() if m.get_type() == "GIMBAL_DEVICE_ATTITUDE_STATUS"][-1]
    w, x, y, z = msg.q
    assert math.degrees(math.asin(2 * (w * y - z * x))) == pytest.approx(-90.0, abs=0.05)
    assert math.degrees(g.device.pitch_rad) == pytest.approx(-30.0)  # not moved yet


def test_without_a_gimbal_the_routes_are_the_real_ones():
    px4, _, _ = _manager("px4", GimbalSpec(present=False))
    assert px4.route(PITCHYAW, 1) == "silent"
    assert px4.route(PITCHYAW, M.MAV_COMP_ID_GIMBAL) is None
    assert px4.request_message(280) == (M.MAV_RESULT_DENIED, None)
    ap, _, _ = _manager("ardupilot", GimbalSpec(present=False))
    assert ap.route(PITCHYAW, 1) == "autopilot"
    assert ap.command(PITCHYAW, (-30, 0, NAN, NAN, 0, 0, 0), (7, 7)) == M.MAV_RESULT_FAILED
    assert ap.request_message(158) == (M.MAV_RESULT_FAILED, None)
    result, sender = ap.request_message(285)
    assert result == M.MAV_RESULT_ACCEPTED and sender is not None


def test_px4_landing_levels_the_gimbal_and_takes_control_away():
    g, _, _ = _manager("px4")
    me = (255, 190)
    g.command(CONFIGURE, (255, 190, -1, -1, 0, 0, 0), me)
    g.command(PITCHYAW, (-60, 0, NAN, NAN, 0, 0, 0), me)
    g.landing()
    assert g.device.target_pitch_rad == 0.0 and g.primary == (0, 0)
    assert g.command(PITCHYAW, (-60, 0, NAN, NAN, 0, 0, 0), me) == M.MAV_RESULT_DENIED
    ap, _, _ = _manager("ardupilot")
    ap.command(PITCHYAW, (-60, 0, NAN, NAN, 0, 0, 0), me)
    ap.landing()
    assert math.degrees(ap.device.target_pitch_rad) == pytest.approx(-60.0)
