"""The flight session: the link, the vehicle found on it, and the typed handles to it.

As MAVSDK's ``System`` hands out its plugins, a ``Session`` opens the wire and the flight
log, sends our GCS heartbeat at 1 Hz from the start (ArduPilot sends STATUSTEXT only to a
GCS it has heard), finds the vehicle (its heartbeat within ``connect_timeout_s`` of wall
clock: the vehicle's clock is unknown until it speaks), binds to its system and
components, tells PX4 from ArduPilot, asks for telemetry and finds its camera. It then
holds the handles the rest of the client uses: ``link`` (the wire), ``telemetry``,
``clock``, ``commander``, ``camera``, ``stream`` (the offboard setpoints) and ``log``.

Every wait of the flight goes through ``wait``/``pause``, whose ``poll`` watches the
link, the battery and the vehicle's mode; the flags it watches by (``in_control``,
``check_battery``...) live here, shared by the actions and the sequencers.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Protocol

from link import autopilots, wire
from link.autopilots import Flavour
from link.camera import CameraClient
from link.commands import CommandDenied, Commander, LinkTimeout, params
from link.estimate import PREFERRED_SOURCE
from link.flight_log import FlightLog
from link.offboard import SetpointStream
from link.results import FlightOptions, Outcome
from link.telemetry import STREAM_RATES_HZ, UNUSED_STREAMS, Telemetry, VehicleState
from mission.config import VehicleConfig
from mission.frames import NedSetpoint

CAMERA_DISCOVERY_S = 4.0
"""Listen this long (vehicle s) from the vehicle's first heartbeat for a camera
component's 1 Hz heartbeat: the stream requests and the clock's settling count, so at 1x
it is 4 s instead of the 2.3 s a 2 s pause after them gave, and at 100x 4 s instead of
6 (a 30 %-loss link misses four heartbeats in a row 0.8 % of the time, two 9 %)."""
LINK_LOSS_WALL_FLOOR_S = 0.3
"""A link is never called lost after less wall time than this, whatever the speed-up: a
loaded machine stalls a process for tens of milliseconds (at 20x, heartbeat_timeout_s of
1.5 s is only 75 ms of wall time)."""
LINK_HICCUP_S = 0.5
"""A silence this long (vehicle s) may have tripped the vehicle's setpoint-loss failsafe."""
LINK_HICCUP_WINDOW_S = 5.0
"""...if it ended within this long before the vehicle was seen in its hold mode."""
HEARTBEAT_PERIOD_S = 1.0
"""Our GCS heartbeat period."""
PROGRESS_PERIOD_S = 0.1
"""Wall seconds between updates of the live display (it redraws 4 times a second; the
waits poll up to 50 times a second)."""


class Reporter(Protocol):
    """Where the flight tells a human what is happening (the CLI's progress display)."""

    def update(self, **fields: object) -> None:
        """Show the latest value of some fields (phase, battery, captures...)."""

    def note(self, text: str, severity: int = 6) -> None:
        """Print one message (``severity`` as STATUSTEXT: 0 emergency .. 7 debug)."""


class SilentReporter:
    """A reporter that shows nothing (library use, tests)."""

    def update(self, **fields: object) -> None:
        """Show nothing."""

    def note(self, text: str, severity: int = 6) -> None:
        """Print nothing."""


class Abort(Exception):
    """End the mission: ``outcome`` and a one-line message."""

    def __init__(self, outcome: Outcome, message: str) -> None:
        self.outcome = outcome
        super().__init__(message)


class LinkLost(Exception):
    """Nothing from the vehicle (heartbeat or telemetry) for longer than heartbeat_timeout_s."""


class LowBattery(Exception):
    """Battery below battery_min_percent, or battery_budget_s of flight used."""


def ned_distance_m(a: NedSetpoint, b: NedSetpoint) -> float:
    """Straight-line distance between two NED positions, m (yaw ignored)."""
    return math.sqrt((a.north_m - b.north_m) ** 2 + (a.east_m - b.east_m) ** 2
                     + (a.down_m - b.down_m) ** 2)


def low_battery(battery_percent: float | None, flown_s: float | None,
                vehicle: VehicleConfig) -> str | None:
    """Why the flight must go home now (battery or flight-time budget), else None."""
    if battery_percent is not None and battery_percent < vehicle.battery_min_percent:
        return f"{battery_percent:.0f} % < {vehicle.battery_min_percent:g} %"
    if flown_s is not None and flown_s > vehicle.battery_budget_s:
        return f"flight time budget of {vehicle.battery_budget_s:g} s used"
    return None


def control_lost(flavour: Flavour, custom_mode: int | None,
                 recent_gap_s: Callable[[], float]) -> Exception | None:
    """What to raise when the vehicle is out of its control mode (None: still in it).

    In its hold mode right after a link gap longer than LINK_HICCUP_S (shorter than
    heartbeat_timeout_s, long enough for PX4's COM_OF_LOSS_T), its hold is about the link,
    not a pilot: ``LinkLost``, so control is taken back as after an outage. Any other
    mode is a failsafe or a pilot: ``Abort`` REFUSED. ``recent_gap_s`` is asked only then.
    """
    if flavour.in_mode(custom_mode, flavour.control_mode):
        return None
    if flavour.in_mode(custom_mode, flavour.hold_mode) and recent_gap_s() > LINK_HICCUP_S:
        return LinkLost()
    return Abort(Outcome.REFUSED, f"the vehicle left {flavour.control_mode} for "
                                  f"{flavour.mode_name(custom_mode)} (its failsafe or a "
                                  "pilot took over)")


def disarmed_in_control(seen_armed: bool, armed: bool) -> Abort | None:
    """What to raise when a vehicle seen armed under our control shows disarmed (None:
    nothing to say). A kill switch, a crash detector or a pilot's forced disarm leaves
    the mode as it was (PX4 stays in OFFBOARD, ArduPilot in GUIDED), so the mode watch
    would not see it, and the flight would go on commanding a vehicle on the ground.
    ``seen_armed``: before the heartbeat first shows the arming, disarmed means nothing."""
    if seen_armed and not armed:
        return Abort(Outcome.REFUSED, "the vehicle disarmed during the flight (its kill "
                                      "switch, a crash detector or a pilot)")
    return None


class Session:
    """The link to one vehicle and the handles to it, for one run of ``fly-mission``."""

    def __init__(self, vehicle: VehicleConfig, options: FlightOptions,
                 reporter: Reporter | None = None) -> None:
        self.vehicle = vehicle
        self.options = options
        self.reporter = reporter or SilentReporter()
        self.log = FlightLog(options.log_dir)
        self.link = wire.Wire(options.connection, self.log.tlog_path,
                              signing_key=options.signing_key)
        self.telemetry = Telemetry(self.link,
                                   estimate_hysteresis_s=vehicle.estimate_hysteresis_s)
        self.clock = self.telemetry.clock
        self.commander = Commander(self.link, self.clock, vehicle.command_timeout_s,
                                   vehicle.command_retries)
        self.stream = SetpointStream(self.link, self.clock, vehicle.setpoint_rate_hz,
                                     vehicle.setpoint_feed_forward,
                                     vehicle.hold_setpoint_rate_hz)
        self.camera: CameraClient | None = None  # once connected
        self.gimbal = None  # link.gimbal.GimbalClient, once pre-flight found the one needed
        self.flavour: Flavour | None = None
        self.camera_components: tuple[int, ...] = ()
        # the flight's state, as the actions and sequencers leave it
        self.airborne = False
        self.armed_by_us = False
        self.flight_start_s: float | None = None
        self.check_battery = False
        self.in_control = False  # we expect the vehicle in its control mode
        self._armed_in_control = False  # seen armed since in_control was last set
        self.vehicle_left = "on the ground"
        self.texts: list[str] = []
        self._next_progress_wall_s = 0.0
        self._stop_heartbeat = threading.Event()
        self._heartbeat = threading.Thread(target=self._heartbeat_loop, name="gcs-heartbeat",
                                           daemon=True)

    # ------------------------------------------------------------------ life cycle

    def start(self) -> None:
        """Start receiving and sending our GCS heartbeat."""
        self.link.start()
        self._heartbeat.start()

    def stop(self) -> None:
        """Stop the setpoints and our heartbeat (the link stays open for the last log)."""
        self.stream.stop()
        self._stop_heartbeat.set()
        self._heartbeat.join(timeout=2.0)

    def close(self) -> None:
        """Close the link and the flight log."""
        self.link.close()
        self.log.close()

    def _heartbeat_loop(self) -> None:
        while not self._stop_heartbeat.is_set():
            self.link.send_heartbeat()
            self._stop_heartbeat.wait(self.clock.wall_for(HEARTBEAT_PERIOD_S))

    # ------------------------------------------------------------------ connecting

    def connect(self) -> None:
        """Find the vehicle, bind to it, ask for its telemetry and find its camera."""
        v = self.vehicle
        self.reporter.update(phase="connecting")
        beat = self._find_vehicle()
        found_wall_s = time.monotonic()
        flavour = autopilots.flavour_for(beat.autopilot)
        if flavour is None:
            raise Abort(Outcome.REFUSED, f"system {beat.system_id} is neither PX4 nor "
                                         "ArduPilot; fly-mission flies only those")
        self.flavour = flavour
        self.telemetry.estimate.prefer(PREFERRED_SOURCE.get(flavour.name))
        self.link.bind(beat.system_id, frozenset({beat.component_id})
                       | wire.CAMERA_COMPONENT_IDS)
        self.telemetry.autopilot_component = beat.component_id
        self.log.event("connected", system_id=beat.system_id, component_id=beat.component_id,
                       autopilot=flavour.name, peer=self.link.peer)
        self.note(f"connected to system {beat.system_id} ({flavour.name})")
        self.reporter.update(phase="telemetry", autopilot=flavour.name)
        self._request_streams()
        got = self.wait(lambda s: s.time_boot_s is not None and self.clock.settled,
                        v.connect_timeout_s)
        if got is None:
            self.log.event("no_vehicle_clock", note="no time_boot_ms received; timing on the "
                                                    "wall clock")
        listened_s = (time.monotonic() - found_wall_s) * self.clock.rate
        self.pause(max(0.0, min(CAMERA_DISCOVERY_S, v.connect_timeout_s) - listened_s))
        self._find_camera(beat)

    def _find_vehicle(self) -> wire.Heartbeat:
        # Wall clock, not the vehicle's: the vehicle clock is unknown until it speaks, and
        # a first message that is not a heartbeat (the vehicle booted long ago) would
        # move a vehicle-clock deadline into the past at once.
        v = self.vehicle
        give_up_wall_s = time.monotonic() + v.connect_timeout_s
        wanted = self.options.system_id
        while True:
            vehicles = {hb.system_id: hb for hb in self.telemetry.heartbeats().values()
                        if hb.is_vehicle and (wanted is None or hb.system_id == wanted)}
            if len(vehicles) > 1:
                raise Abort(Outcome.REFUSED,
                            f"several vehicles on {self.options.connection} (systems "
                            f"{', '.join(str(n) for n in sorted(vehicles))}); say which "
                            "with --system-id")
            if vehicles:
                return next(iter(vehicles.values()))
            if time.monotonic() >= give_up_wall_s:
                raise Abort(Outcome.LINK_LOST,
                            f"no vehicle heartbeat on {self.options.connection} within "
                            f"{v.connect_timeout_s:g} s (is the vehicle on, and the "
                            "connection string right?)")
            self.telemetry.wait_change(0.02)  # the vehicle's first heartbeat wakes it

    def _find_camera(self, beat: wire.Heartbeat) -> None:
        v = self.vehicle
        cameras = sorted(c for (sysid, c), hb in self.telemetry.heartbeats().items()
                         if sysid == beat.system_id and hb.is_camera)
        self.camera_components = tuple(cameras)
        if cameras and not self.flavour.camera_on_autopilot:
            camera_component = cameras[0]
        else:
            camera_component = beat.component_id
        self.camera = CameraClient(self.link, self.commander, self.clock,
                                   component_id=camera_component,
                                   on_autopilot=camera_component == beat.component_id,
                                   timeout_s=v.capture_timeout_s, retries=v.capture_retries)
        image_count = self.camera.discover()
        self.log.event("camera", component_id=camera_component,
                       kind="camera component" if camera_component != beat.component_id
                       else "autopilot camera", image_count=image_count,
                       sequence_base=self.camera.sequence_base)

    def _request_streams(self) -> None:
        streams = dict(STREAM_RATES_HZ)
        if self.flavour is autopilots.PX4:
            streams[wire.Stream.ESTIMATOR_STATUS] = 2.0
        else:
            streams[wire.Stream.EKF_STATUS] = 2.0
        for stream, rate in streams.items():
            try:
                self.commander.send(wire.Command.SET_MESSAGE_INTERVAL,
                                    params(int(stream), 1e6 / rate))
            except CommandDenied as error:
                self.log.event("stream_refused", stream=stream.name, result=error.result.name)
            except LinkTimeout:
                self.log.event("stream_unanswered", stream=stream.name)
        if self.flavour is autopilots.PX4:
            for stream in UNUSED_STREAMS:
                try:
                    self.commander.send(wire.Command.SET_MESSAGE_INTERVAL,
                                        params(int(stream), -1), retries=0)
                except (CommandDenied, LinkTimeout):
                    self.log.event("stream_not_stopped", stream=stream.name)

    def read_params(self, names: tuple[str, ...]) -> dict[str, float | None]:
        """Read parameters of the autopilot by name, each retried like a command."""
        v = self.vehicle
        component = self.telemetry.autopilot_component
        bytewise = self.flavour is autopilots.PX4  # PX4 packs integers byte-wise
        out: dict[str, float | None] = {}
        for name in names:
            out[name] = None
            for _ in range(v.command_retries + 1):
                self.link.send_param_read(component, name)
                got = self.wait(lambda _s, n=name: self.telemetry.param(component, n)
                                is not None, v.command_timeout_s)
                if got is not None:
                    out[name] = self.telemetry.param(component, name).value(bytewise)
                    break
        return out

    # ------------------------------------------------------------------ watching

    def note(self, text: str, severity: int = 6) -> None:
        """Tell the human (the reporter)."""
        self.reporter.note(text, severity)

    def never_heard(self) -> bool:
        """No heartbeat from the vehicle yet in this session."""
        return self.telemetry.state().heartbeat_s is None

    def recent_texts(self) -> str:
        """The vehicle's last warnings, from the log records of this session."""
        return "; ".join(dict.fromkeys(self.texts[-3:]))

    def drain_changes(self) -> None:
        """Log what changed on the vehicle (mode, arming, estimate, its messages)."""
        flavour = self.flavour
        for change in self.telemetry.drain_changes():
            if change.kind == "mode":
                name = flavour.mode_name(change.value) if flavour else str(change.value)
                self.log.event("mode", mode=name, time_s=change.time_s)
                self.reporter.update(mode=name)
            elif change.kind == "armed":
                self.log.event("armed" if change.value else "disarmed", time_s=change.time_s)
            elif change.kind == "landed":
                self.log.event("landed_state", state=change.value, time_s=change.time_s)
            elif change.kind == "estimate":
                est = change.value
                self.log.event("position_estimate", valid=est.valid, source=est.source,
                               flips=est.flips, time_s=change.time_s)
                if not est.valid:
                    self.note("vehicle: position estimate invalid", 2)
            elif change.kind == "text":
                self.texts.append(str(change.value))
                self.log.event("statustext", text=change.value, severity=change.severity,
                               time_s=change.time_s)
                self.note(f"vehicle: {change.value}", change.severity or 6)

    def poll(self) -> None:
        """Runs inside every wait: log changes, watch the link, the battery and the mode."""
        self.drain_changes()
        state = self.telemetry.state()
        age = self.telemetry.silence_s()
        if (age is not None and age > self.vehicle.heartbeat_timeout_s
                and self.telemetry.silence_wall_s() > LINK_LOSS_WALL_FLOOR_S):
            raise LinkLost()
        if self.check_battery:
            flown_s = (None if self.flight_start_s is None
                       else self.clock.now_s() - self.flight_start_s)
            why = low_battery(state.battery_percent, flown_s, self.vehicle)
            if why is not None:
                raise LowBattery(why)
        if self.in_control and self.flavour is not None:
            error = control_lost(self.flavour, state.custom_mode,
                                 lambda: self.telemetry.recent_gap_s(LINK_HICCUP_WINDOW_S))
            if error is not None:
                raise error
            error = disarmed_in_control(self._armed_in_control, state.armed)
            if error is not None:
                raise error
        self._armed_in_control = self.in_control and (self._armed_in_control or state.armed)
        now = time.monotonic()
        if now >= self._next_progress_wall_s:
            self._next_progress_wall_s = now + PROGRESS_PERIOD_S
            self._report_progress(state)

    def _report_progress(self, state: VehicleState) -> None:
        target = self.stream.current()
        distance = None
        if target is not None and state.pose is not None:
            distance = ned_distance_m(target, state.pose)
        self.reporter.update(battery_percent=state.battery_percent, distance_m=distance,
                             mode=(self.flavour.mode_name(state.custom_mode)
                                   if self.flavour else None))

    def wait(self, predicate: Callable[[VehicleState], bool], timeout_s: float
             ) -> VehicleState | None:
        """The first state satisfying ``predicate`` within ``timeout_s``, watching all."""
        return self.telemetry.wait_for(predicate, timeout_s, poll=self.poll)

    def pause(self, duration_s: float) -> None:
        """Wait ``duration_s`` of the vehicle's clock, still watching everything."""
        self.telemetry.wait_for(lambda _s: False, duration_s, poll=self.poll,
                                wall_floor=False)

    def idle(self, duration_s: float) -> None:
        """Wait ``duration_s`` logging changes only (the link or the mode may be gone)."""
        self.telemetry.wait_for(lambda _s: False, duration_s, poll=self.drain_changes)
