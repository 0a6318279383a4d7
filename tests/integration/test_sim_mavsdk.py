"""MAVSDK (an independent C++ MAVLink implementation) flies sim-vehicle.

MAVSDK times itself on the wall clock (0.5 s command timeouts, 3 s heartbeat timeout), so
this test uses a moderate speed-up. What really happened is checked in the state log.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest

from tests.integration.conftest import free_udp_port, read_jsonl, start_sim

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import Offboard, PositionNedYaw  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 60.0
SPEEDUP = 4.0
TARGETS = [(3.0, 0.0, -4.0, 90.0), (3.0, 3.0, -4.0, 180.0)]


def _poll(predicate, timeout_s: float, period_s: float = 0.05):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(period_s)
    return predicate()


def _connect(port: int) -> tuple[Mavsdk, object]:
    drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    drone.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = drone.first_autopilot(10.0)
    assert system is not None, "MAVSDK did not discover the simulated autopilot"
    return drone, system


def _states(log: Path) -> list[dict]:
    return [r for r in read_jsonl(log) if r["kind"] == "state"]


def _reached(log: Path, n: float, e: float, d: float, yaw_deg: float) -> bool:
    for s in reversed(_states(log)[-5:]):
        dist = math.dist((s["north_m"], s["east_m"], s["down_m"]), (n, e, d))
        yaw_err = abs((math.degrees(s["yaw_rad"]) - yaw_deg + 180.0) % 360.0 - 180.0)
        if dist <= 0.5 and yaw_err <= 5.0 and s["mode"] == "OFFBOARD":
            return True
    return False


def test_mavsdk_flies_px4_flavour_offboard_to_two_targets(tmp_path: Path) -> None:
    port = free_udp_port()
    log = tmp_path / "state.jsonl"
    args = ["--link", f"udpout:127.0.0.1:{port}", "--speedup", str(SPEEDUP),
            "--estimate-delay", "3", "--state-log", str(log), "--state-log-rate", "20"]
    with start_sim(args):
        drone, system = _connect(port)
        try:
            telemetry, action, offboard = Telemetry(system), Action(system), Offboard(system)
            assert _poll(lambda: telemetry.health().is_global_position_ok, 10.0)
            assert _poll(lambda: telemetry.health().is_home_position_ok, 10.0)
            home = telemetry.home()
            assert abs(home.latitude_deg - 49.5938) < 1e-6
            assert abs(home.longitude_deg - 17.2509) < 1e-6
            assert _poll(lambda: telemetry.battery().remaining_percent > 90.0, 5.0)
            assert telemetry.battery().voltage_v > 14.0
            assert not telemetry.armed()
            assert telemetry.flight_mode() == FlightMode.HOLD

            action.arm()
            assert _poll(telemetry.armed, 3.0)
            action.takeoff()
            assert _poll(lambda: telemetry.in_air(), 10.0)
            assert _poll(lambda: telemetry.position().relative_altitude_m > 2.3, 15.0)
            assert _poll(lambda: telemetry.flight_mode() == FlightMode.HOLD, 10.0)

            n, e, d, yaw = TARGETS[0]
            offboard.set_position_ned(PositionNedYaw(n, e, d, yaw))
            offboard.start()
            assert _poll(lambda: telemetry.flight_mode() == FlightMode.OFFBOARD, 5.0)
            for n, e, d, yaw in TARGETS:
                offboard.set_position_ned(PositionNedYaw(n, e, d, yaw))
                assert _poll(lambda n=n, e=e, d=d, yaw=yaw: _reached(log, n, e, d, yaw), 20.0), \
                    f"target {(n, e, d, yaw)} not reached; last state {_states(log)[-1]}"
                pos = telemetry.position()
                assert abs(pos.relative_altitude_m - (-d)) < 0.5

            offboard.stop()
            assert _poll(lambda: telemetry.flight_mode() == FlightMode.HOLD, 5.0)
            action.land()
            assert _poll(lambda: not telemetry.armed(), 30.0), "did not disarm after landing"
            assert not telemetry.in_air()
        finally:
            drone.destroy()
    records = read_jsonl(log)
    states = [r for r in records if r["kind"] == "state"]
    assert states[-1]["on_ground"] and not states[-1]["armed"]
    # No teleporting: consecutive true positions never jump faster than the speed limit.
    for a, b in zip(states, states[1:], strict=False):
        dt = b["t_s"] - a["t_s"]
        if dt > 0:
            step = math.dist((a["north_m"], a["east_m"], a["down_m"]),
                             (b["north_m"], b["east_m"], b["down_m"]))
            assert step / dt <= 1.5 * 1.05 + 0.8, (a, b)
    modes = [r["mode"] for r in records if r.get("event") == "mode"]
    assert modes[:4] == ["TAKEOFF", "LOITER", "OFFBOARD", "LOITER"], modes
    assert "LAND" in modes


def test_mavsdk_flies_ardupilot_flavour_after_requesting_streams(tmp_path: Path) -> None:
    """ArduPilot streams nothing until asked: MAVSDK must set rates (SET_MESSAGE_INTERVAL)."""
    port = free_udp_port()
    log = tmp_path / "state.jsonl"
    args = ["--autopilot", "ardupilot", "--link", f"udpout:127.0.0.1:{port}", "--speedup",
            str(SPEEDUP), "--estimate-delay", "2", "--state-log", str(log),
            "--state-log-rate", "20"]
    with start_sim(args):
        drone, system = _connect(port)
        try:
            telemetry, action, offboard = Telemetry(system), Action(system), Offboard(system)
            time.sleep(1.0)
            assert math.isnan(telemetry.position().latitude_deg), "streams must start at rate 0"
            telemetry.set_rate_position(10.0)
            telemetry.set_rate_position_velocity_ned(10.0)
            telemetry.set_rate_battery(2.0)
            telemetry.set_rate_in_air(2.0)
            assert _poll(lambda: abs(telemetry.position().latitude_deg - 49.5938) < 1e-5, 5.0)
            assert _poll(lambda: telemetry.battery().remaining_percent > 90.0, 5.0)

            action.arm()
            assert _poll(telemetry.armed, 3.0)
            action.takeoff()  # MAVSDK: GUIDED, then NAV_TAKEOFF with its takeoff altitude
            assert _poll(lambda: telemetry.position().relative_altitude_m > 1.8, 15.0)
            # MAVSDK 4.1 reports ArduPilot GUIDED as OFFBOARD.
            assert telemetry.flight_mode() == FlightMode.OFFBOARD

            for n, e, d, yaw in TARGETS:
                offboard.set_position_ned(PositionNedYaw(n, e, d, yaw))
                if not offboard.is_active():
                    offboard.start()
                assert _poll(lambda n=n, e=e, d=d, yaw=yaw: _reached_guided(log, n, e, d, yaw),
                             20.0), f"target {(n, e, d, yaw)} not reached: {_states(log)[-1]}"
            offboard.stop()
            action.land()
            assert _poll(lambda: not telemetry.armed(), 30.0), "did not disarm after landing"
        finally:
            drone.destroy()
    records = read_jsonl(log)
    assert [r["command"] for r in records if r.get("event") == "command"
            and r["command"] == 511], "no SET_MESSAGE_INTERVAL seen"
    states = [r for r in records if r["kind"] == "state"]
    assert states[-1]["on_ground"] and not states[-1]["armed"]


def _reached_guided(log: Path, n: float, e: float, d: float, yaw_deg: float) -> bool:
    for s in reversed(_states(log)[-5:]):
        dist = math.dist((s["north_m"], s["east_m"], s["down_m"]), (n, e, d))
        yaw_err = abs((math.degrees(s["yaw_rad"]) - yaw_deg + 180.0) % 360.0 - 180.0)
        if dist <= 0.5 and yaw_err <= 5.0 and s["mode"] == "GUIDED":
            return True
    return False
