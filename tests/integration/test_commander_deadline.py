"""The Commander against a vehicle that answers IN_PROGRESS for ever: it must give up.

The vehicle here is a few lines of plain pymavlink on loopback UDP (not our simulator,
which never sends IN_PROGRESS): it acks every COMMAND_LONG with MAV_RESULT_IN_PROGRESS,
again and again. The Commander's whole wait has a deadline (issue 9).
"""

from __future__ import annotations

import os
import threading
import time

import pytest

from link import wire
from link.commands import Commander, LinkTimeout, params
from link.telemetry import Telemetry, VehicleClockEstimate
from tests.integration.conftest import free_udp_port

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 20
TIMEOUT_S = 0.1  # per ack; x6 after IN_PROGRESS, x5 rounds: 3 s in all


def _stubborn_vehicle(port: int, stop: threading.Event) -> None:
    """Heartbeat, then IN_PROGRESS to every command, every 50 ms, until ``stop``."""
    peer = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                      source_component=1, dialect="ardupilotmega")
    last_command = None
    try:
        while not stop.is_set():
            peer.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR,
                                    mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0)
            msg = peer.recv_match(type="COMMAND_LONG", blocking=True, timeout=0.05)
            if msg is not None:
                last_command = msg.command
            if last_command is not None:
                peer.mav.command_ack_send(last_command,
                                          mavutil.mavlink.MAV_RESULT_IN_PROGRESS, 50, 0, 255,
                                          190)
    finally:
        peer.close()


def test_in_progress_for_ever_ends_in_a_timeout_at_the_overall_deadline() -> None:
    port = free_udp_port()
    link = wire.Wire(f"udpin:127.0.0.1:{port}")
    stop = threading.Event()
    vehicle = threading.Thread(target=_stubborn_vehicle, args=(port, stop), daemon=True)
    link.start()
    vehicle.start()
    try:
        commander = Commander(link, VehicleClockEstimate(), TIMEOUT_S, retries=3)
        time.sleep(0.3)  # the vehicle's heartbeat tells the wire where to send
        started = time.monotonic()
        with pytest.raises(LinkTimeout, match="still in progress after 3 s"):
            commander.send(wire.Command.ARM_DISARM, params(1.0))
        took = time.monotonic() - started
        assert 2.9 <= took <= 8.0, took  # the deadline (wall clock: no vehicle clock here)
        assert commander.log[-1][2] == "in_progress"
    finally:
        stop.set()
        vehicle.join(timeout=2)
        link.close()


def _starved_vehicle(port: int, stop: threading.Event, stall_s: float | None) -> None:
    """A vehicle at 20x streaming ATTITUDE every 5 ms of wall time; on a command it goes
    quiet for ``stall_s`` wall seconds (a starved host: its clock runs on meanwhile) and
    then acks it, before the next ATTITUDE. ``stall_s`` None: it never acks."""
    peer = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                      source_component=1, dialect="ardupilotmega")
    t0 = time.monotonic()
    try:
        while not stop.is_set():
            boot_ms = int((time.monotonic() - t0) * 20_000)
            peer.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_QUADROTOR,
                                    mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0)
            peer.mav.attitude_send(boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            msg = peer.recv_match(type="COMMAND_LONG", blocking=True, timeout=0.005)
            if msg is not None and stall_s is not None:
                time.sleep(stall_s)
                peer.mav.command_ack_send(msg.command, mavutil.mavlink.MAV_RESULT_ACCEPTED,
                                          0, 0, 255, 190)
    finally:
        peer.close()


def _settled_telemetry(port: int) -> tuple[wire.Wire, Telemetry]:
    link = wire.Wire(f"udpin:127.0.0.1:{port}")
    telemetry = Telemetry(link)
    link.start()
    deadline = time.monotonic() + 10
    while not telemetry.clock.settled:
        assert time.monotonic() < deadline, "the vehicle's clock was not heard"
        time.sleep(0.02)
    link.bind(1, frozenset({1}))
    return link, telemetry


@pytest.mark.parametrize("stall_s", [None, 0.07])
def test_a_try_ends_once_the_vehicle_has_moved_past_it_not_on_the_estimate(stall_s):
    # A 0.5 s try at 20x is 25 ms of wall time (50 ms with the floor); the vehicle, starved
    # for 70 ms, acks after its clock ran 1.4 s on. The try lasts until the vehicle has said
    # a time past it, or 0.1 s (STALL_WALL_S) past it silent: the late ack is taken. (Ended
    # on the clock estimate alone, the one try timed out.) A vehicle that streams on and
    # never acks still ends the tries.
    port = free_udp_port()
    stop = threading.Event()
    vehicle = threading.Thread(target=_starved_vehicle, args=(port, stop, stall_s),
                               daemon=True)
    vehicle.start()
    link, telemetry = _settled_telemetry(port)
    try:
        commander = Commander(link, telemetry.clock, timeout_s=0.5, retries=0)
        if stall_s is None:
            with pytest.raises(LinkTimeout, match="after 1 tries"):
                commander.send(wire.Command.ARM_DISARM, params(1.0))
        else:
            ack = commander.send(wire.Command.ARM_DISARM, params(1.0))
            assert ack.result is wire.Result.ACCEPTED
    finally:
        stop.set()
        vehicle.join(timeout=2)
        link.close()
