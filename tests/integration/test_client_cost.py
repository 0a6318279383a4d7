"""Guards on what the flight client costs per second, counted, not timed.

The client's CPU at 1x was mostly waking up: 50 idle wake-ups a second in every wait,
the MAVLink reader's 25 ms polls, 60 display updates a second (docs/benchmarks.md,
"Dry-run speed"). These tests count the things that cost, on a real loopback link, so
that they fail when a poll or a stream comes back and never because the machine is slow
(a loaded machine wakes a waiter less often, never more).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from link import wire
from link.results import FlightOptions
from link.session import Session
from link.telemetry import WAIT_POLL_S, Telemetry, VehicleState, evolve
from mission.config import load_vehicle
from mission.frames import NedSetpoint
from tests.integration.conftest import free_udp_port, start_sim

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
VEHICLE = load_vehicle(ROOT / "configs" / "vehicle.yaml")


def test_an_idle_wait_wakes_ten_times_a_vehicle_second_not_fifty(tmp_path: Path) -> None:
    # a link nobody talks on: the vehicle's clock is unknown, so the wait runs on the wall
    # clock at rate 1, and nothing but its own timer can wake it
    link = wire.Wire(f"udpin:127.0.0.1:{free_udp_port()}", tmp_path / "idle.tlog")
    telemetry = Telemetry(link)
    link.start()
    checks = [0]

    def never(_state: object) -> bool:
        checks[0] += 1
        return False

    try:
        assert telemetry.wait_for(never, 1.0, wall_floor=False) is None
    finally:
        link.close()
    # one check on entry, then one per WAIT_POLL_S (0.1 s): about 11; the 20 ms wall
    # timer of before made it 51
    assert checks[0] <= 1.0 / WAIT_POLL_S + 3, f"{checks[0]} checks in 1 s of waiting"
    assert checks[0] >= 5, "the wait must still look at its condition while nothing comes"


@contextlib.contextmanager
def _connected(tmp_path: Path, speedup: float
               ) -> Iterator[tuple[Session, collections.Counter[str]]]:
    """A real Session connected to a sim-vehicle (PX4 flavour, no gimbal: a MAVLink gimbal
    device streams its attitude and heartbeat unasked, whatever the client asks), with a
    count of the events heard since the connection, kind by kind."""
    port = free_udp_port()
    with start_sim(["--link", f"udpout:127.0.0.1:{port}", "--speedup", f"{speedup:g}",
                    "--estimate-delay", "0", "--state-log-rate", "0", "--no-gimbal"]):
        vehicle = dataclasses.replace(VEHICLE, connect_timeout_s=20.0)
        options = FlightOptions(connection=f"udpin:127.0.0.1:{port}", log_dir=tmp_path)
        session = Session(vehicle, options)
        kinds: collections.Counter[str] = collections.Counter()
        session.link.listen(lambda event: kinds.update([type(event).__name__]))
        session.start()
        try:
            session.connect()
            kinds.clear()
            yield session, kinds
        finally:
            session.stop()
            session.close()


def test_the_client_hears_only_the_streams_it_asks_for(tmp_path: Path) -> None:
    with _connected(tmp_path, speedup=10.0) as (session, kinds):
        received = session.link.stats.received
        start_s = session.clock.now_s()
        session.pause(20.0)
        span_s = session.clock.now_s() - start_s
        received = session.link.stats.received - received
    per_s = {kind: n / span_s for kind, n in kinds.items()}
    # the unused streams are asked to stop without a round trip each; the acks, read
    # later in order, name the ones the vehicle would not stop (sim-vehicle streams only
    # GLOBAL_POSITION_INT, VFR_HUD and GPS_RAW_INT of them, and refuses the rest)
    records = [json.loads(line) for line in (tmp_path / "flight.jsonl").open()]
    not_stopped = {r["stream"] for r in records if r["event"] == "stream_not_stopped"}
    assert not_stopped == {"HIGHRES_IMU", "ATTITUDE_QUATERNION", "ODOMETRY", "ALTITUDE",
                           "DISTANCE_SENSOR", "ATTITUDE_TARGET", "POSITION_TARGET",
                           "SERVO_OUTPUT"}, not_stopped
    # asked for (link/telemetry.py STREAM_RATES_HZ): position and attitude at 10 Hz; PX4's
    # default of 30 Hz for the position and its unasked GLOBAL_POSITION_INT, VFR_HUD and
    # GPS_RAW_INT (turned off) would show here
    # (a loaded host may make the simulator skip slots, never add some: no lower bound
    # beyond "it streams")
    assert 3.0 <= per_s["LocalPosition"] <= 11.0, per_s
    assert 3.0 <= per_s["Attitude"] <= 11.0, per_s
    # all messages, decoded or not: 10 + 10 + 2 SYS_STATUS + 2 EXTENDED_SYS_STATE +
    # 1 BATTERY_STATUS + 2 ESTIMATOR_STATUS + 1 MISSION_CURRENT + 0.5 HOME_POSITION +
    # 2 HEARTBEAT (autopilot, camera) = 30.5 a vehicle second
    assert received / span_s <= 33.0, f"{received / span_s:.1f} messages a vehicle second"


def test_evolve_is_replace() -> None:
    # the reader thread's faster dataclasses.replace: same result, same refusal
    state = VehicleState(time_boot_s=1.0, armed=True, custom_mode=3, battery_percent=80.0)
    changed = evolve(state, time_boot_s=2.5, pose=NedSetpoint(1.0, 2.0, -3.0, 0.5))
    assert changed == dataclasses.replace(state, time_boot_s=2.5,
                                          pose=NedSetpoint(1.0, 2.0, -3.0, 0.5))
    assert state.time_boot_s == 1.0 and changed.armed and changed.battery_percent == 80.0
    with pytest.raises(TypeError):
        evolve(state, no_such_field=1)


def test_a_hover_wakes_the_flight_with_the_position_not_the_attitude(tmp_path: Path) -> None:
    """A wait during a hover looks at its condition once per position (10 Hz asked) and
    its idle timer, not also at every attitude (10 Hz, another phase): those woke the
    flight's thread 10 more times a vehicle second, for a yaw every wait reads with the
    next position anyway."""
    checks = [0]

    def never(_state: VehicleState) -> bool:
        checks[0] += 1
        return False

    with _connected(tmp_path, speedup=5.0) as (session, kinds):
        start_s = session.clock.now_s()
        session.telemetry.wait_for(never, 10.0, wall_floor=False)
        span_s = session.clock.now_s() - start_s
    assert kinds["Attitude"] / span_s >= 3.0, "the attitude must still stream"
    # positions (<= 10) + other non-quiet messages (heartbeat 1, mission current 1, home
    # 0.5, clock samples) + the idle timer when a position is late: measured 13.7-13.9
    # a vehicle second at 5x; with the attitude waking it too, 18.2
    assert checks[0] / span_s <= 16.0, f"{checks[0] / span_s:.1f} checks a vehicle second"
