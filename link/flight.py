"""The mission: connect, take off, fly the rows, photograph, come back, land.

Sequence (issue 5; notes sections 1, 2, 8, 9):

1. Open the link and send a GCS heartbeat at 1 Hz from the start (ArduPilot sends
   STATUSTEXT only to a GCS it has heard). Wait for the vehicle's heartbeat
   (``connect_timeout_s``, wall clock: the vehicle's clock is unknown until it speaks),
   bind to its system and components, tell PX4 from ArduPilot by ``autopilot``.
2. Ask for telemetry with SET_MESSAGE_INTERVAL; wait for the local position.
3. Pre-flight: the mission's duration against ``battery_budget_s``, the battery above
   ``battery_min_percent``, a valid position estimate (STATUSTEXT reasons reported),
   a camera that can take and confirm a photograph (``link.camera_check``).
4. Take off to the first row.
   - PX4: stream setpoints at the take-off point, switch to OFFBOARD, arm, then climb
     by moving the setpoint. This keeps one mode for the whole flight, the climb obeys
     our speed limits and ends exactly at the first row, and there is no AUTO.TAKEOFF to
     OFFBOARD hand-over (MIS_TAKEOFF_ALT would rarely match the first row's height).
     It is also what PX4's own offboard examples do (stream, switch, arm).
   - ArduPilot: GUIDED, arm, NAV_TAKEOFF to the first row's height (a position target
     would replace the takeoff), then stream setpoints from the reached pose.
5. Fly the rows: the setpoint moves along each segment (``mission.trajectory``, with
   feed-forward as configured), the cross-track error is tracked (``link.tracking``)
   and the next segment waits for the arrival; at a capture row hover ``hold_s``,
   trigger at the best moment of the capture window (``link.capture_policy``),
   confirm, log, continue. Then the captures still missing get second chances, back
   along the path's rows.
6. Return to the start and land (or hover there: ``end_action``).

On a failure the vehicle is left in a safe state: holding and then landing when in
the air, disarmed when on the ground. Ctrl-C holds and then lands; a second Ctrl-C
lands at once. Library code: it never prints (the ``Reporter`` does) and never exits.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable
from typing import Protocol

from link import autopilots, camera_check, wire
from link.autopilots import Flavour
from link.camera import CameraClient, Confirmation
from link.capture_policy import CapturePolicy, Chooser, Sample, Verdict, capture_tolerance_m
from link.commands import CommandDenied, Commander, LinkTimeout, params
from link.estimate import PREFERRED_SOURCE
from link.flight_log import FlightLog
from link.offboard import Setpoint, SetpointStream
from link.results import (
    CaptureRecord,
    FlightOptions,
    FlightResult,
    MissingCapture,
    MissReason,
    Outcome,
    path_digest,
)
from link.telemetry import STREAM_RATES_HZ, UNUSED_STREAMS, Telemetry, VehicleState
from link.tracking import SegmentTrack, SegmentWatch, cross_track_m
from mission.config import VehicleConfig
from mission.frames import Alignment, CloudPose, NedSetpoint, wrap_pi
from mission.path import MissionPath, PathRow
from mission.trajectory import SegmentMotion, plan_timing, segment_motion

PRESTREAM_S = 1.0
"""Setpoints stream this long (>= 20 samples at 20 Hz) before OFFBOARD is requested."""
MODE_CONFIRM_S = 3.0
"""The heartbeat must show a commanded mode within this (MAVSDK's offboard rule)..."""
MODE_TRIES = 3
"""...else the mode is commanded again, this many times in all."""
CAMERA_DISCOVERY_S = 2.0
"""Listen this long after connecting for a camera component's heartbeat."""
HOLD_SETTLE_S = 5.0
"""After Ctrl-C or a failure, hover at most this long before landing."""
LINK_LOSS_WALL_FLOOR_S = 0.3
"""A link is never called lost after less wall time than this, whatever the speed-up: a
loaded machine stalls a process for tens of milliseconds (at 20x, heartbeat_timeout_s of
1.5 s is only 75 ms of wall time)."""
RECOVER_FRESH_S = 2.5
"""After an outage, wait up to this for a fresh heartbeat (1 Hz) and position."""
LINK_HICCUP_S = 0.5
"""A silence this long (vehicle s) may have tripped the vehicle's setpoint-loss failsafe."""
LINK_HICCUP_WINDOW_S = 5.0
"""...if it ended within this long before the vehicle was seen in its hold mode."""
SAFE_STOP_PERSIST_S = 30.0
"""A refused or unanswered LAND (or hold) is retried with backoff this long (vehicle s)."""
LAND_SPEED_M_S = 0.3
"""Slowest descent we expect from the autopilot's land mode (for the landing deadline)."""
LAND_MARGIN_S = 20.0
"""Landing deadline on top of height / LAND_SPEED_M_S (touchdown detection, disarm)."""
TAKEOFF_MARGIN_S = 15.0
"""Take-off deadline on top of height / max_speed_v_m_s."""
ARM_RETRY_S = 1.0
"""Pause between arming attempts while the vehicle refuses (position not ready...)."""
HEARTBEAT_PERIOD_S = 1.0
"""Our GCS heartbeat period."""
TRACK_RECOVER_S = 10.0
"""Off the track beyond max_cross_track_m: hold at most this long for it to come back."""
ARRIVE_TIMEOUT_S = 5.0
"""After a motion ends, wait at most this for the vehicle to arrive before going on."""
TRACK_BACK_SHARE = 2.0 / 3.0
"""...and back within this share of max_cross_track_m (below it: no hold-resume chatter)."""
CAPTURE_WAIT_MARGIN_S = 2.0
"""The capture window's wait ends this long after the window (no position at all)."""


class Reporter(Protocol):
    """Where the flight tells a human what is happening (the CLI's progress display)."""

    def update(self, **fields: object) -> None:
        """Show the latest value of some fields (phase, battery, captures...)."""

    def note(self, text: str, severity: int = 6) -> None:
        """Print one message (``severity`` as STATUSTEXT: 0 emergency .. 7 debug)."""


class _SilentReporter:
    def update(self, **fields: object) -> None:
        pass

    def note(self, text: str, severity: int = 6) -> None:
        pass


class _Abort(Exception):
    """End the mission: ``outcome`` and a one-line message."""

    def __init__(self, outcome: Outcome, message: str) -> None:
        self.outcome = outcome
        super().__init__(message)


class _LinkLost(Exception):
    """Nothing from the vehicle (heartbeat or telemetry) for longer than heartbeat_timeout_s."""


class _LowBattery(Exception):
    """Battery below battery_min_percent, or battery_budget_s of flight used."""


def _pose_dict(pose: CloudPose | None) -> dict | None:
    if pose is None:
        return None
    return {"x_m": round(pose.x_m, 4), "y_m": round(pose.y_m, 4), "z_m": round(pose.z_m, 4),
            "yaw_rad": round(pose.yaw_rad, 5)}


def _row_pose(row: PathRow) -> CloudPose:
    return CloudPose(row.x_m, row.y_m, row.z_m, row.yaw_rad)


def _via(pose: CloudPose) -> PathRow:
    return PathRow(pose.x_m, pose.y_m, pose.z_m, pose.yaw_rad, 0.0, False)


def _distance_m(a: NedSetpoint, b: NedSetpoint) -> float:
    return math.sqrt((a.north_m - b.north_m) ** 2 + (a.east_m - b.east_m) ** 2
                     + (a.down_m - b.down_m) ** 2)


def _cpu_s() -> float:
    """CPU seconds (user + system) this process has used."""
    times = os.times()
    return times.user + times.system


class Flight:
    """One session of flying ``path`` with ``vehicle`` limits over ``options.connection``."""

    def __init__(self, path: MissionPath, vehicle: VehicleConfig, options: FlightOptions,
                 reporter: Reporter | None = None) -> None:
        self.path = path
        self.vehicle = vehicle
        self.options = options
        self.reporter = reporter or _SilentReporter()
        first = path.rows[0]
        self.alignment = Alignment.for_path(first.position_m, vehicle.takeoff_height_m,
                                            vehicle.origin_m, vehicle.heading_rad)
        self._capture_rows = path.captures
        self._captures: list[CaptureRecord] = []
        self._missing: list[MissingCapture] = []
        self._flavour: Flavour | None = None
        self._airborne = False
        self._armed_by_us = False
        self._flight_start_s: float | None = None
        self._check_battery = False
        self._in_control = False  # we expect the vehicle in its control mode
        self._reached_row = 0
        self._stop_heartbeat = threading.Event()
        self._vehicle_left = "on the ground"
        self._texts: list[str] = []
        self._segments: list[SegmentTrack] = []
        self._track_holds = 0

    # ================================================================== entry point

    def run(self) -> FlightResult:
        """Fly the mission; always returns (Ctrl-C included), never raises for the vehicle."""
        log = FlightLog(self.options.log_dir)
        self.log = log
        link = wire.Wire(self.options.connection, log.tlog_path,
                         signing_key=self.options.signing_key)
        self.link = link
        self.telemetry = Telemetry(link,
                                   estimate_hysteresis_s=self.vehicle.estimate_hysteresis_s)
        self.clock = self.telemetry.clock
        self.commander = Commander(link, self.clock, self.vehicle.command_timeout_s,
                                   self.vehicle.command_retries)
        self.stream = SetpointStream(link, self.clock, self.vehicle.setpoint_rate_hz,
                                     self.vehicle.setpoint_feed_forward)
        skipped = len([r for r in self._capture_rows if r in self.options.done_rows])
        log.event("session_start", path=self.path.source, path_sha256=path_digest(self.path),
                  rows=len(self.path.rows), captures=len(self._capture_rows),
                  already_done=sorted(self.options.done_rows), link=self.options.connection,
                  **self.options.session_info)
        heartbeat = threading.Thread(target=self._heartbeat_loop, name="gcs-heartbeat",
                                     daemon=True)
        outcome, message = Outcome.COMPLETED, "mission complete"
        cpu_start = _cpu_s()
        link.start()
        heartbeat.start()
        try:
            try:
                self._connect()
                self._preflight()
                self._take_off()
                self._fly_rows()
                self._finish()
                outcome, message = self._final_outcome()
            except KeyboardInterrupt:
                outcome, message = Outcome.INTERRUPTED, "interrupted (Ctrl-C)"
                self._note("interrupted: holding, then landing (Ctrl-C again to land now)")
                log.event("interrupted", time_s=self.clock.now_s())
                self._safe_stop(hold_first=True)
            except _LowBattery as why:
                outcome, message = Outcome.INCOMPLETE, f"battery low: {why}; returned and landed"
                self._return_and_land()
            except _LinkLost:
                outcome, message = self._recover_and_finish()
            except (CommandDenied, LinkTimeout, _Abort) as error:
                outcome = getattr(error, "outcome", Outcome.REFUSED)
                if isinstance(error, LinkTimeout):
                    outcome = Outcome.LINK_LOST if self._never_heard() else Outcome.REFUSED
                message = str(error)
                if outcome is not Outcome.LINK_LOST:
                    self._safe_stop(hold_first=True)
        except KeyboardInterrupt:
            outcome, message = Outcome.INTERRUPTED, "interrupted (Ctrl-C) twice"
        finally:
            self._drain_changes()
            self._log_unsettled_capture()
            self.stream.stop()
            self._stop_heartbeat.set()
            heartbeat.join(timeout=2.0)
            flight_time = (0.0 if self._flight_start_s is None
                           else self.clock.now_s() - self._flight_start_s)
            result = FlightResult(
                outcome=outcome, message=message, captures=tuple(self._captures),
                missing=tuple(self._missing), planned_captures=len(self._capture_rows),
                skipped_captures=skipped, track=self._flown_track(),
                vehicle_left=self._vehicle_left,
                autopilot=self._flavour.name if self._flavour else "unknown",
                flight_time_s=flight_time,
                max_cross_track_m=max((t.max_m for t in self._segments), default=None),
                track_holds=self._track_holds)
            log.event("session_end", outcome=outcome.value, message=message,
                      captures=len(self._captures), missing=[m.row for m in self._missing],
                      vehicle_left=self._vehicle_left,
                      wire={"received": link.stats.received, "sent": link.stats.sent,
                            "bad_data": link.stats.bad_data, "foreign": link.stats.foreign},
                      setpoints_sent=self.stream.sent,
                      client_cpu_s=round(_cpu_s() - cpu_start, 3),
                      max_cross_track_m=(None if result.max_cross_track_m is None
                                         else round(result.max_cross_track_m, 4)),
                      track_holds=self._track_holds)
            link.close()
            log.close()
        return result

    def _flown_track(self) -> tuple[CloudPose, ...]:
        """The track from take-off on: before it, the estimate of a vehicle on the ground
        wanders while GPS converges (PX4 SIH drew a 50 m scribble)."""
        start = self._flight_start_s
        if start is None:
            return ()
        return tuple(self.alignment.to_cloud(p) for t, p in self.telemetry.track() if t >= start)

    def _log_unsettled_capture(self) -> None:
        """A capture cut short (abort, Ctrl-C, low battery) after its trigger went out."""
        camera = getattr(self, "camera", None)
        unsettled = camera.unsettled() if camera is not None else None
        if unsettled is None:
            return
        k, sequence = unsettled
        row = self._capture_rows[k]
        self.log.event("capture_unconfirmed", index=k, row=row, sequence=sequence,
                       reason="triggered, but the flight ended before a confirmation; "
                              "the camera may hold this image")

    def _recover_and_finish(self) -> tuple[Outcome, str]:
        """A link lost outside the rows (take-off, return, landing): take control back
        and end the flight safely; the captures taken stand."""
        if not self._airborne:
            self._vehicle_left = "unknown"
            return Outcome.LINK_LOST, (f"link lost: nothing from the vehicle for "
                                       f"{self.vehicle.heartbeat_timeout_s:g} s")
        try:
            self._recover_link(self._reached_row)
            self._finish()
        except _Abort as error:  # lost for good, or its failsafe has taken over
            return error.outcome, str(error)
        except (CommandDenied, LinkTimeout) as error:
            self._safe_stop(hold_first=True)
            return Outcome.REFUSED, str(error)
        except (_LinkLost, _LowBattery):
            self._safe_stop(hold_first=True)
        outcome, message = self._final_outcome()
        todo = len(self._capture_rows) - len(self.options.done_rows & set(self._capture_rows))
        if outcome is Outcome.COMPLETED and len(self._captures) < todo:
            outcome = Outcome.INCOMPLETE
            message = f"{len(self._captures)} of {todo} captures confirmed (link lost)"
        return outcome, message

    def _final_outcome(self) -> tuple[Outcome, str]:
        todo = len(self._capture_rows) - len(self.options.done_rows & set(self._capture_rows))
        if self._missing:
            return (Outcome.INCOMPLETE, f"{len(self._captures)} of {todo} captures confirmed; "
                    f"missing at rows {', '.join(str(m.row) for m in self._missing)}")
        return Outcome.COMPLETED, f"all {todo} captures confirmed"

    def _never_heard(self) -> bool:
        return self.telemetry.state().heartbeat_s is None

    # ================================================================== housekeeping

    def _heartbeat_loop(self) -> None:
        while not self._stop_heartbeat.is_set():
            self.link.send_heartbeat()
            self._stop_heartbeat.wait(self.clock.wall_for(HEARTBEAT_PERIOD_S))

    def _note(self, text: str, severity: int = 6) -> None:
        self.reporter.note(text, severity)

    def _drain_changes(self) -> None:
        flavour = self._flavour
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
                    self._note("vehicle: position estimate invalid", 2)
            elif change.kind == "text":
                self._texts.append(str(change.value))
                self.log.event("statustext", text=change.value, severity=change.severity,
                               time_s=change.time_s)
                self._note(f"vehicle: {change.value}", change.severity or 6)

    def _poll(self) -> None:
        """Runs inside every wait: log changes, watch the link, the battery and the mode."""
        self._drain_changes()
        state = self.telemetry.state()
        age = self.telemetry.silence_s()
        if (age is not None and age > self.vehicle.heartbeat_timeout_s
                and self.telemetry.silence_wall_s() > LINK_LOSS_WALL_FLOOR_S):
            raise _LinkLost()
        if self._check_battery:
            pct = state.battery_percent
            if pct is not None and pct < self.vehicle.battery_min_percent:
                raise _LowBattery(f"{pct:.0f} % < {self.vehicle.battery_min_percent:g} %")
            if (self._flight_start_s is not None and self.clock.now_s() - self._flight_start_s
                    > self.vehicle.battery_budget_s):
                raise _LowBattery(f"flight time budget of {self.vehicle.battery_budget_s:g} s "
                                  "used")
        if self._in_control and self._flavour is not None and not self._flavour.in_mode(
                state.custom_mode, self._flavour.control_mode):
            name = self._flavour.mode_name(state.custom_mode)
            if (self._flavour.in_mode(state.custom_mode, self._flavour.hold_mode)
                    and self.telemetry.recent_gap_s(LINK_HICCUP_WINDOW_S) > LINK_HICCUP_S):
                # a link gap shorter than heartbeat_timeout_s, long enough for the
                # vehicle's offboard-loss failsafe (PX4 COM_OF_LOSS_T): its Hold is about
                # the link, not a pilot; take control back as after an outage
                raise _LinkLost()
            raise _Abort(Outcome.REFUSED, f"the vehicle left {self._flavour.control_mode} "
                                          f"for {name} (its failsafe or a pilot took over)")
        self._report_progress(state)

    def _report_progress(self, state: VehicleState) -> None:
        target = self.stream.current()
        distance = None
        if target is not None and state.pose is not None:
            distance = _distance_m(target, state.pose)
        self.reporter.update(battery_percent=state.battery_percent, distance_m=distance,
                             mode=(self._flavour.mode_name(state.custom_mode)
                                   if self._flavour else None))

    def _wait(self, predicate: Callable[[VehicleState], bool], timeout_s: float
              ) -> VehicleState | None:
        return self.telemetry.wait_for(predicate, timeout_s, poll=self._poll)

    def _pause(self, duration_s: float) -> None:
        """Wait ``duration_s`` of the vehicle's clock, still watching everything."""
        self.telemetry.wait_for(lambda _s: False, duration_s, poll=self._poll,
                                wall_floor=False)

    # ================================================================== connecting

    def _connect(self) -> None:
        v = self.vehicle
        self.reporter.update(phase="connecting")
        # Wall clock, not the vehicle's: the vehicle clock is unknown until it speaks, and
        # a first message that is not a heartbeat (the vehicle booted long ago) would
        # move a vehicle-clock deadline into the past at once.
        give_up_wall_s = time.monotonic() + v.connect_timeout_s
        beat: wire.Heartbeat | None = None
        wanted = self.options.system_id
        while beat is None:
            vehicles = {hb.system_id: hb for hb in self.telemetry.heartbeats().values()
                        if hb.is_vehicle and (wanted is None or hb.system_id == wanted)}
            if len(vehicles) > 1:
                raise _Abort(Outcome.REFUSED,
                             f"several vehicles on {self.options.connection} (systems "
                             f"{', '.join(str(n) for n in sorted(vehicles))}); say which "
                             "with --system-id")
            if vehicles:
                beat = next(iter(vehicles.values()))
            if beat is None:
                if time.monotonic() >= give_up_wall_s:
                    raise _Abort(Outcome.LINK_LOST,
                                 f"no vehicle heartbeat on {self.options.connection} within "
                                 f"{v.connect_timeout_s:g} s (is the vehicle on, and the "
                                 "connection string right?)")
                time.sleep(0.02)
        flavour = autopilots.flavour_for(beat.autopilot)
        if flavour is None:
            raise _Abort(Outcome.REFUSED, f"system {beat.system_id} is neither PX4 nor "
                                          "ArduPilot; fly-mission flies only those")
        self._flavour = flavour
        self.telemetry.estimate.prefer(PREFERRED_SOURCE.get(flavour.name))
        self.link.bind(beat.system_id, frozenset({beat.component_id})
                       | wire.CAMERA_COMPONENT_IDS)
        self.telemetry.autopilot_component = beat.component_id
        self.log.event("connected", system_id=beat.system_id, component_id=beat.component_id,
                       autopilot=flavour.name, peer=self.link.peer)
        self._note(f"connected to system {beat.system_id} ({flavour.name})")
        self.reporter.update(phase="telemetry", autopilot=flavour.name)
        self._request_streams()
        got = self._wait(lambda s: s.time_boot_s is not None and self.clock.settled,
                         v.connect_timeout_s)
        if got is None:
            self.log.event("no_vehicle_clock", note="no time_boot_ms received; timing on the "
                                                    "wall clock")
        self._pause(min(CAMERA_DISCOVERY_S, v.connect_timeout_s))
        cameras = sorted(c for (sysid, c), hb in self.telemetry.heartbeats().items()
                         if sysid == beat.system_id and hb.is_camera)
        self._camera_components = tuple(cameras)
        if cameras and not flavour.camera_on_autopilot:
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
        if self._flavour is autopilots.PX4:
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
        if self._flavour is autopilots.PX4:
            for stream in UNUSED_STREAMS:
                try:
                    self.commander.send(wire.Command.SET_MESSAGE_INTERVAL,
                                        params(int(stream), -1), retries=0)
                except (CommandDenied, LinkTimeout):
                    self.log.event("stream_not_stopped", stream=stream.name)

    # ================================================================== pre-flight

    def _preflight(self) -> None:
        v = self.vehicle
        self.reporter.update(phase="pre-flight")
        timing = plan_timing(self.path, v)
        climb_s = v.takeoff_height_m / v.max_speed_v_m_s
        needed_s = timing.duration_s + 2 * climb_s
        self.log.event("preflight", mission_s=round(timing.duration_s, 2),
                       budget_s=v.battery_budget_s)
        if needed_s > v.battery_budget_s:
            raise _Abort(Outcome.REFUSED, f"the mission needs about {needed_s:.0f} s of flight, "
                                          f"more than battery_budget_s = "
                                          f"{v.battery_budget_s:g} s")
        state = self.telemetry.state()
        if state.battery_percent is not None and state.battery_percent < v.battery_min_percent:
            raise _Abort(Outcome.REFUSED, f"battery at {state.battery_percent:.0f} %, below "
                                          f"battery_min_percent = {v.battery_min_percent:g} %")
        if state.armed:
            raise _Abort(Outcome.REFUSED, "the vehicle is already armed; land and disarm it "
                                          "before starting a mission")
        if self.options.camera_check:
            self._check_camera()  # before the estimate's wait: it can take a minute
        if not self.telemetry.position_valid():
            self._note("waiting for the vehicle's position estimate")
            got = self._wait(lambda s: self.telemetry.position_valid(s), v.arm_timeout_s)
            if got is None:
                self._probe_arming()
        self.log.event("preflight_ok", battery_percent=state.battery_percent)

    def _read_params(self, names: tuple[str, ...]) -> dict[str, float | None]:
        """Read parameters of the autopilot by name, each retried like a command."""
        v = self.vehicle
        component = self.telemetry.autopilot_component
        bytewise = self._flavour is autopilots.PX4  # PX4 packs integers byte-wise
        out: dict[str, float | None] = {}
        for name in names:
            out[name] = None
            for _ in range(v.command_retries + 1):
                self.link.send_param_read(component, name)
                got = self._wait(lambda _s, n=name: self.telemetry.param(component, n)
                                 is not None, v.command_timeout_s)
                if got is not None:
                    out[name] = self.telemetry.param(component, name).value(bytewise)
                    break
        return out

    def _check_camera(self) -> None:
        """Refuse before arming when the vehicle cannot take and confirm a photograph."""
        # ArduPilot triggers through its own camera library even with a camera component
        components = () if self._flavour.camera_on_autopilot else self._camera_components
        names = () if components else camera_check.PARAMS[self._flavour.name]
        values = self._read_params(names)
        verdict = camera_check.judge(self._flavour.name, components, values)
        self.log.event("camera_check", ok=verdict.ok, how=verdict.how, params=values)
        if not verdict.ok:
            raise _Abort(Outcome.REFUSED, verdict.fix)
        self._note(f"camera: {verdict.how}")

    # ================================================================== take-off

    def _ground_pose(self) -> NedSetpoint:
        state = self.telemetry.state()
        if state.pose is None:
            raise _Abort(Outcome.REFUSED, "no local position")
        return state.pose

    def _arm(self) -> None:
        """Arm, retrying refusals until ``arm_timeout_s``; the reasons are reported."""
        v = self.vehicle
        deadline = self.clock.deadline(v.arm_timeout_s)
        while True:
            try:
                self.commander.send(wire.Command.ARM_DISARM, autopilots.arm_params(True),
                                    retry_rejected=False)
                break
            except CommandDenied as error:
                self._poll()
                if error.result is wire.Result.UNSUPPORTED or deadline.expired():
                    texts = self._recent_texts()
                    reasons = f"; vehicle says: {texts}" if texts else ""
                    raise CommandDenied(wire.Command.ARM_DISARM, error.result,
                                        f"still refused after {v.arm_timeout_s:g} s"
                                        f"{reasons}") from None
                self._pause(ARM_RETRY_S)
        self._armed_by_us = True
        self._wait(lambda s: s.armed, MODE_CONFIRM_S)
        self.log.event("armed_by_client", time_s=self.clock.now_s())

    def _probe_arming(self) -> None:
        """No position estimate in time: ask the vehicle once, to report *its* reasons."""
        v = self.vehicle
        why = f"no valid position estimate within arm_timeout_s = {v.arm_timeout_s:g} s"
        try:
            self.commander.send(wire.Command.ARM_DISARM, autopilots.arm_params(True),
                                retry_rejected=False)
        except CommandDenied as error:
            self._pause(min(ARM_RETRY_S, v.command_timeout_s))  # let its STATUSTEXT arrive
            texts = self._recent_texts()
            raise CommandDenied(wire.Command.ARM_DISARM, error.result,
                                why + (f"; vehicle says: {texts}" if texts else "")) from None
        # it would arm without a position: we will not fly like that
        self.commander.send(wire.Command.ARM_DISARM, autopilots.arm_params(False))
        raise _Abort(Outcome.REFUSED, why)

    def _recent_texts(self) -> str:
        """The vehicle's last warnings, from the log records of this session."""
        return "; ".join(dict.fromkeys(self._texts[-3:]))

    def _set_mode(self, name: str) -> None:
        """Command mode ``name`` and see it in the heartbeat; an accepted change the
        heartbeat does not show is commanded again (MODE_TRIES in all): after an outage
        on a lossy, loaded link the vehicle's 1 Hz heartbeat or its switch can lag, and
        that ended flights `refused` (docs/reliability.md, the open problem)."""
        flavour = self._flavour
        for attempt in range(MODE_TRIES):
            flavour.set_mode(self.commander, name, self.telemetry.state().armed)
            got = self._wait(lambda s: flavour.in_mode(s.custom_mode, name), MODE_CONFIRM_S)
            if got is not None:
                return
            self.log.event("mode_not_shown", mode=name, attempt=attempt + 1,
                           time_s=self.clock.now_s())
        raise _Abort(Outcome.REFUSED, f"the vehicle accepted {name} but its heartbeat "
                                      f"does not show it after {MODE_TRIES} tries of "
                                      f"{MODE_CONFIRM_S:g} s")

    def _take_off(self) -> None:
        v = self.vehicle
        flavour = self._flavour
        ground = self._ground_pose()
        first = self.path.rows[0]
        first_ned = self.alignment.to_ned(_row_pose(first))
        self.reporter.update(phase="take-off")
        if flavour.stream_before_control:
            self.stream.hold(ground)
            self.stream.start()
            self._pause(PRESTREAM_S)
            self._set_mode(flavour.control_mode)
            self._arm()
            self._airborne = True
            self._in_control = True
            self._flight_start_s = self.clock.now_s()
            ground_cloud = self.alignment.to_cloud(ground)
            above = CloudPose(ground_cloud.x_m, ground_cloud.y_m, first.z_m,
                              ground_cloud.yaw_rad)
            self._move(_via(ground_cloud), _via(above))
            self._move(_via(above), first)
        else:
            self._set_mode(flavour.control_mode)
            self._arm()
            height = ground.down_m - first_ned.down_m
            self.commander.send(wire.Command.NAV_TAKEOFF, autopilots.takeoff_params(height))
            self._airborne = True
            self._flight_start_s = self.clock.now_s()
            self.log.event("takeoff", height_m=round(height, 3), time_s=self.clock.now_s())
            target_down = first_ned.down_m
            climb = self._wait(
                lambda s: s.pose is not None
                and abs(s.pose.down_m - target_down) < v.settle_position_m,
                height / v.max_speed_v_m_s + TAKEOFF_MARGIN_S)
            if climb is None:
                raise _Abort(Outcome.REFUSED, f"take-off did not reach {height:.2f} m")
            reached = self.telemetry.state().pose
            self.stream.hold(NedSetpoint(reached.north_m, reached.east_m, target_down,
                                         reached.yaw_rad))
            self.stream.start()
            self._in_control = True
            self._move(_via(self.alignment.to_cloud(self.stream.current())), first)
        self._check_battery = True
        self.log.event("takeoff_done", time_s=self.clock.now_s())

    # ================================================================== the rows

    def _move(self, a: PathRow, b: PathRow, row: int | None = None) -> None:
        """Move the setpoint from ``a`` to ``b`` within the limits; return on arrival.

        The setpoints carry the motion's velocity (and acceleration) as configured by
        ``setpoint_feed_forward``. The vehicle's distance from the segment is tracked
        (``row``: the row the segment ends at, for the log); past ``max_cross_track_m``
        the setpoint stops where it is until the vehicle is back near the line, then
        the rest of the segment is flown. The next segment starts once the vehicle has
        arrived (within the larger of settle_position_m and expected_hover_error_m), or
        ARRIVE_TIMEOUT_S after the motion: starting it while the vehicle lags behind
        cut the corners (ArduPilot SITL: 0.29 m, position-only setpoints).
        """
        v = self.vehicle
        align = self.alignment
        a_ned, b_ned = align.to_ned(_row_pose(a)), align.to_ned(_row_pose(b))
        track = SegmentTrack(-1 if row is None else row,
                             (a_ned.north_m, a_ned.east_m, a_ned.down_m),
                             (b_ned.north_m, b_ned.east_m, b_ned.down_m))
        arrive_m = max(v.settle_position_m, v.expected_hover_error_m)
        start_row = a
        while True:
            motion = segment_motion(start_row, b, v)
            start = self.stream.follow(self._setpoints(motion))
            watch = SegmentWatch(track, start + motion.duration_s,
                                 None if row is None else v.max_cross_track_m, arrive_m)
            seen: list[float | None] = [None]

            def done(s: VehicleState, watch: SegmentWatch = watch, seen: list = seen) -> bool:
                fresh = s.pose is not None and s.position_time_s != seen[0]
                seen[0] = s.position_time_s
                p = s.pose
                return watch.offer((p.north_m, p.east_m, p.down_m) if fresh else None,
                                   self.clock.now_s())

            self._wait(done, motion.duration_s + ARRIVE_TIMEOUT_S)
            if not watch.off_track:
                break
            start_row = self._hold_for_track(track)
        if not watch.arrived:
            self.log.event("arrival_late", row=track.row, arrive_m=arrive_m,
                           time_s=self.clock.now_s())
        if row is None:
            return
        self._segments.append(track)
        self.log.event("segment", row=track.row, samples=track.samples,
                       max_cross_track_m=round(track.max_m, 4),
                       mean_cross_track_m=round(track.mean_m, 4), time_s=self.clock.now_s())

    def _setpoints(self, motion: SegmentMotion) -> Callable[[float], Setpoint]:
        """The stream's motion: pose, plus velocity / acceleration feed-forward."""
        align = self.alignment
        mode = self.vehicle.setpoint_feed_forward
        if mode == "none":
            return lambda t: Setpoint(align.to_ned(motion.at(t)[0]))

        def at(t: float) -> Setpoint:
            pose, velocity = motion.at(t)
            accel = (align.vector_to_ned(motion.acceleration(t))
                     if mode == "acceleration" else None)
            return Setpoint(align.to_ned(pose), align.vector_to_ned(velocity), accel)
        return at

    def _hold_for_track(self, track: SegmentTrack) -> PathRow:
        """Off the track by more than max_cross_track_m: stop the setpoint, wait for the
        vehicle to come back within TRACK_BACK_SHARE of it, report; returns where to go
        on from."""
        v = self.vehicle
        here = self.stream.current()
        self.stream.hold(here)
        off = track.max_m
        self.log.event("track_hold", row=track.row, cross_track_m=round(off, 4),
                       limit_m=v.max_cross_track_m, time_s=self.clock.now_s())
        self._note(f"{off:.2f} m off the planned segment to row {track.row} (limit "
                   f"{v.max_cross_track_m:g} m): holding until back on the line", 4)

        def back(s: VehicleState) -> bool:
            return s.pose is not None and cross_track_m(
                (s.pose.north_m, s.pose.east_m, s.pose.down_m), track.a, track.b
            ) <= v.max_cross_track_m * TRACK_BACK_SHARE
        self._track_holds += 1
        if self._wait(back, TRACK_RECOVER_S) is None:
            # holding on the line is all a hold can do: a vehicle whose hover wanders
            # this much (PX4 SIH: 0.46 m peaks) is no safer standing than going on
            self.log.event("track_hold_timeout", row=track.row, waited_s=TRACK_RECOVER_S,
                           time_s=self.clock.now_s())
            self._note(f"still off the segment to row {track.row} after "
                       f"{TRACK_RECOVER_S:g} s of holding: going on along the line", 4)
        return _via(self.alignment.to_cloud(here))

    def _fly_rows(self) -> None:
        rows = self.path.rows
        todo = [r for r in self._capture_rows if r not in self.options.done_rows]
        last_needed = todo[-1] if todo else 0
        self.reporter.update(phase="mission", waypoints=len(rows), captures_total=len(todo),
                             captures_done=0)
        self._fly(list(range(last_needed + 1)), set(todo))
        self._second_chances()

    def _fly(self, order: list[int], captures: set[int]) -> None:
        """Fly the rows ``order`` (consecutive indices, either way: every segment is one
        the planner proved clear), capturing at the rows in ``captures``; a lost link
        is recovered and the flight goes on where it was."""
        rows = self.path.rows
        resume_from: PathRow | None = None
        n = 0
        while n < len(order):
            i = order[n]
            try:
                previous = rows[order[n - 1]] if n > 0 else None
                if previous is not None or resume_from is not None:
                    self.reporter.update(waypoint=i + 1)
                    self._move(resume_from or previous, rows[i], row=i)
                    resume_from = None
                self._reached_row = i
                self.log.event("waypoint", row=i, time_s=self.clock.now_s())
                if i in captures:
                    self._capture_at(i)
                    self.reporter.update(captures_done=len(self._captures))
                n += 1
            except _LinkLost:
                resume_from = self._recover_link(i)

    def _second_chances(self) -> None:
        """Before going home, revisit the captures still missing, ``capture_passes``
        times: back along the path's own rows (no unplanned segment) to the farthest
        one, photographing each on the way. The flight is the expensive part. A capture
        whose trigger was acked but never confirmed is not retaken (the camera may hold
        that image; one image per capture, docs/reliability.md)."""
        here = self._reached_row
        for attempt in range(self.vehicle.capture_passes):
            # an unconfirmed one may be on the camera already: a retake could double it
            missing = sorted({m.row for m in self._missing if not m.unconfirmed})
            if not missing:
                return
            far = missing[0] if missing[0] <= here else missing[-1]
            step = -1 if far <= here else 1
            self._note(f"second chance {attempt + 1}: revisiting {len(missing)} missing "
                       f"capture{'s' if len(missing) > 1 else ''}", 5)
            self.log.event("revisit", attempt=attempt + 1, rows=missing,
                           time_s=self.clock.now_s())
            self._fly(list(range(here, far + step, step)), set(missing))
            here = far

    def _recover_link(self, row_index: int) -> PathRow:
        """Wait for the vehicle to come back, take control again, return where it is.

        The vehicle meanwhile follows its own failsafe (PX4: Hold after COM_OF_LOSS_T,
        ArduPilot: holds the GUIDED target, then its GCS failsafe). After
        ``link_loss_abort_s`` without a heartbeat we stop trying: by then the vehicle's
        failsafe has landed it.
        """
        v = self.vehicle
        self._in_control = False
        lost_at = self.clock.now_s()
        self.log.event("link_lost", row=row_index, time_s=lost_at)
        self._note(f"link lost near row {row_index}: nothing from the vehicle for "
                   f"{v.heartbeat_timeout_s:g} s; still trying", 3)
        self.reporter.update(phase="link lost")
        back = self.telemetry.wait_for(
            lambda _s: (self.telemetry.silence_s() or 0.0) < v.heartbeat_timeout_s / 2,
            v.link_loss_abort_s, poll=self._drain_changes)
        if back is None:
            self._vehicle_left = "unknown (its failsafe lands it)"
            raise _Abort(Outcome.LINK_LOST,
                         f"link lost for more than link_loss_abort_s = {v.link_loss_abort_s:g} s"
                         "; the vehicle's own failsafe has landed it (or is landing it)")
        self.log.event("link_restored", time_s=self.clock.now_s(),
                       outage_s=round(self.clock.now_s() - lost_at, 3))
        # fresh telemetry after the outage before judging the vehicle's state
        since = self.clock.now_s()
        state = self.telemetry.wait_for(
            lambda s: (s.position_time_s is not None and s.position_time_s >= since
                       and s.heartbeat_s is not None and s.heartbeat_s >= since),
            max(v.heartbeat_timeout_s, RECOVER_FRESH_S), poll=self._drain_changes
        ) or self.telemetry.state()
        if not state.armed or state.landed is wire.Landed.ON_GROUND or state.pose is None:
            self._airborne = state.armed
            self._vehicle_left = "landed (its failsafe)" if not state.armed else "on the ground"
            raise _Abort(Outcome.LINK_LOST, "link restored, but the vehicle's failsafe has "
                                            "already landed it")
        if state.landed is wire.Landed.LANDING:
            raise _Abort(Outcome.LINK_LOST, "link restored while the vehicle's failsafe is "
                                            "landing it; not interfering")
        self._note("link restored: taking control again", 5)
        self.stream.hold(state.pose)
        if not self.stream.running:
            self.stream.start()
        if not self._flavour.in_mode(state.custom_mode, self._flavour.control_mode):
            self._pause(PRESTREAM_S)
            self._set_mode(self._flavour.control_mode)
        self._in_control = True
        self.log.event("control_regained", row=row_index, time_s=self.clock.now_s())
        self.reporter.update(phase="mission")
        return _via(self.alignment.to_cloud(state.pose))

    def _policy(self, row: PathRow) -> CapturePolicy:
        v = self.vehicle
        return CapturePolicy(ideal_error_m=v.settle_position_m,
                             tolerance_m=capture_tolerance_m(row.tolerance_m,
                                                             v.capture_tolerance_m),
                             latency_s=v.capture_latency_s, max_yaw_rad=v.settle_yaw_rad,
                             window_s=v.capture_window_s)

    def _sample(self, target: NedSetpoint, s: VehicleState) -> Sample | None:
        if s.pose is None or s.position_time_s is None or s.speed_m_s is None:
            return None
        return Sample(time_s=s.position_time_s, error_m=_distance_m(s.pose, target),
                      speed_m_s=s.speed_m_s,
                      yaw_error_rad=abs(wrap_pi(s.pose.yaw_rad - target.yaw_rad)),
                      accuracy_m=s.estimate_accuracy_m)

    def _choose_moment(self, target: NedSetpoint, policy: CapturePolicy
                       ) -> tuple[VehicleState | None, Chooser]:
        """Hover, then wait for the best moment of the window (link/capture_policy.py);
        returns the state to trigger at (None: none came within the tolerance)."""
        chooser = Chooser(policy, self.clock.now_s())
        seen: list[float | None] = [None]
        chosen: list[VehicleState | None] = [None]

        def decide(s: VehicleState) -> bool:
            sample = self._sample(target, s)
            if sample is None or sample.time_s == seen[0]:
                return False
            seen[0] = sample.time_s
            verdict = chooser.offer(sample)
            if verdict is Verdict.TAKE:
                chosen[0] = s
            return verdict is not Verdict.WAIT

        self._wait(decide, policy.window_s + CAPTURE_WAIT_MARGIN_S)
        return chosen[0], chooser

    def _capture_at(self, row_index: int) -> None:
        v = self.vehicle
        row = self.path.rows[row_index]
        self._missing = [m for m in self._missing if m.row != row_index]  # a second chance
        k = self._capture_rows.index(row_index)
        target = self.alignment.to_ned(_row_pose(row))
        self.stream.hold(target)
        self._pause(row.hold_s if row.hold_s > 0 else v.hold_s)
        policy = self._policy(row)
        state, chooser = self._choose_moment(target, policy)
        if state is None:
            kind = MissReason.OUT_OF_TOLERANCE
            if chooser.samples == 0:
                kind = MissReason.NO_POSITION
                reason = f"no position from the vehicle during the {policy.window_s:g} s window"
            else:
                reason = (f"never within the tolerance of {policy.tolerance_m:.2f} m (yaw within "
                          f"{math.degrees(policy.max_yaw_rad):.1f} deg) during the "
                          f"{policy.window_s:g} s window; best {chooser.lowest_m:.2f} m")
            self._record_missing(k, row_index, reason, kind=kind)
            return
        sample = self._sample(target, state)
        # a link loss inside raises _LinkLost; the retry at this row continues the same
        # capture (same sequence number, the image asked for by index first)
        result = self.camera.capture(k, poll=self._poll)
        if not isinstance(result, Confirmation):
            self._poll()  # a link lost meanwhile: retried at this row once it is back
            self.camera.abandon()
            self._record_missing(k, row_index, result.reason, unconfirmed=result.unconfirmed)
            return
        planned = _row_pose(row)
        actual = self.alignment.to_cloud(state.pose)
        pos_err = math.dist((planned.x_m, planned.y_m, planned.z_m),
                            (actual.x_m, actual.y_m, actual.z_m))
        yaw_err = abs(wrap_pi(actual.yaw_rad - planned.yaw_rad))
        record = CaptureRecord(index=k, row=row_index, planned=planned, actual=actual,
                               position_error_m=pos_err, yaw_error_rad=yaw_err,
                               time_s=state.position_time_s or self.clock.now_s(),
                               image_index=result.image_index, attempts=result.attempts,
                               speed_m_s=sample.speed_m_s, accuracy_m=sample.accuracy_m,
                               tolerance_m=policy.tolerance_m)
        self._captures.append(record)
        self.log.event("capture", index=k, row=row_index, image_index=result.image_index,
                       planned=_pose_dict(planned), actual=_pose_dict(actual),
                       position_error_m=round(pos_err, 4), yaw_error_rad=round(yaw_err, 5),
                       speed_m_s=round(sample.speed_m_s, 4),
                       score_m=round(policy.score_m(sample), 4),
                       accuracy_m=None if sample.accuracy_m is None else round(
                           sample.accuracy_m, 4),
                       tolerance_m=round(policy.tolerance_m, 4),
                       waited_s=round(sample.time_s - chooser.start_s, 3),
                       time_s=round(record.time_s, 3), confirmed_s=round(result.time_s, 3),
                       attempts=result.attempts, confirmation=result.source,
                       sequence=result.sequence)

    def _record_missing(self, k: int, row_index: int, reason: str,
                        unconfirmed: bool = False,
                        kind: MissReason = MissReason.NOT_CONFIRMED) -> None:
        self._missing.append(MissingCapture(k, row_index, reason, unconfirmed, kind))
        self.log.event("capture_missing", index=k, row=row_index, kind=kind.value,
                       reason=reason, unconfirmed=unconfirmed, time_s=self.clock.now_s())
        self._note(f"capture {k + 1} (row {row_index}) missing: {reason}", 4)
        if self.vehicle.on_missing_capture == "abort":
            raise _Abort(Outcome.INCOMPLETE, f"capture {k + 1} (row {row_index}) missing "
                                             f"({reason}); on_missing_capture is abort")

    # ================================================================== ending

    def _return_to_start(self) -> None:
        here = self.stream.current()
        first = self.path.rows[0]
        if here is None:
            return
        here_cloud = self.alignment.to_cloud(here)
        if _distance_m(here, self.alignment.to_ned(_row_pose(first))) > 1e-3 or \
                abs(wrap_pi(here_cloud.yaw_rad - first.yaw_rad)) > 1e-3:
            self.reporter.update(phase="return")
            self._move(_via(here_cloud), first)

    def _finish(self) -> None:
        self._return_to_start()
        if self.vehicle.end_action == "hover":
            self._set_mode_quietly(self._flavour.hold_mode)
            self._vehicle_left = "hovering"
            self.log.event("hovering", time_s=self.clock.now_s())
            return
        self._land_persistently()

    def _land(self) -> None:
        flavour = self._flavour
        self.reporter.update(phase="landing")
        self._in_control = False
        self._check_battery = False
        state = self.telemetry.state()
        height = 0.0 if state.pose is None else max(0.0, -state.pose.down_m)
        flavour.set_mode(self.commander, flavour.land_mode, state.armed)
        self.log.event("land", time_s=self.clock.now_s())
        self._wait(lambda s: flavour.in_mode(s.custom_mode, flavour.land_mode) or not s.armed,
                   MODE_CONFIRM_S)
        self.stream.stop()
        done = self._wait(lambda s: not s.armed and s.landed in (wire.Landed.ON_GROUND,
                                                                  wire.Landed.UNDEFINED),
                          height / LAND_SPEED_M_S + LAND_MARGIN_S)
        if done is None:
            raise _Abort(Outcome.REFUSED, "the vehicle did not land and disarm in time")
        self._airborne = False
        self._vehicle_left = "landed"
        self.log.event("landed", time_s=self.clock.now_s())

    def _set_mode_quietly(self, name: str) -> bool:
        try:
            self._set_mode(name)
            return True
        except (CommandDenied, LinkTimeout, _Abort) as error:
            self.log.event("mode_refused", mode=name, reason=str(error))
            return False

    def _return_and_land(self) -> None:
        """Low battery: stop capturing, come back to the start, land."""
        self._check_battery = False
        self._note("battery low: returning to the start and landing", 3)
        self.log.event("low_battery", time_s=self.clock.now_s())
        try:
            self._return_to_start()
            self._land_persistently()
        except (CommandDenied, LinkTimeout, _Abort, _LinkLost, _LowBattery) as error:
            self.log.event("return_failed", reason=str(error))
            self._safe_stop(hold_first=False)

    def _safe_stop(self, hold_first: bool) -> None:
        """Leave the vehicle safe: hold then land in the air, disarm on the ground."""
        self._in_control = False
        self._check_battery = False
        state = self.telemetry.state()
        if self._flavour is None or state.heartbeat_s is None:
            return
        if not state.armed:
            self._vehicle_left = "on the ground"
            return
        in_air = state.landed in (wire.Landed.IN_AIR, wire.Landed.TAKEOFF,
                                  wire.Landed.LANDING) or (
            state.pose is not None and state.pose.down_m < -0.2)
        try:
            if not in_air:
                try:
                    self.commander.send(wire.Command.ARM_DISARM, autopilots.arm_params(False))
                    self._vehicle_left = "on the ground"
                except (CommandDenied, LinkTimeout) as error:
                    self.log.event("disarm_refused", reason=str(error))
                    self._vehicle_left = "on the ground (armed; it disarms itself)"
                return
            if hold_first:
                try:
                    self._hold_here()
                except KeyboardInterrupt:
                    self._note("second Ctrl-C: landing now")
            self._land_persistently()
        except (CommandDenied, LinkTimeout, _Abort, _LinkLost) as error:
            self.log.event("safe_stop_failed", reason=str(error))
            self._vehicle_left = "holding (landing refused)"
            self._hold_by_mode()
        except KeyboardInterrupt:
            self._vehicle_left = "landing"
            raise

    def _land_persistently(self) -> None:
        """Land, retrying a refused or unanswered LAND with backoff for SAFE_STOP_PERSIST_S.

        A refusal is final for a mission command, not for getting the vehicle down: the
        setpoint stream keeps it holding meanwhile, so it is never in the air without
        setpoints. Raises the last error when the vehicle still will not land.
        """
        deadline = self.clock.deadline(SAFE_STOP_PERSIST_S)
        pause_s = self.vehicle.command_timeout_s
        while True:
            try:
                self._land()
                return
            except (CommandDenied, LinkTimeout) as error:
                if deadline.expired() or (isinstance(error, CommandDenied)
                                          and error.result is wire.Result.UNSUPPORTED):
                    raise
                self.log.event("land_retry", reason=str(error), time_s=self.clock.now_s())
                self._note(f"landing: {error}; retrying in {pause_s:g} s", 4)
                self.telemetry.wait_for(lambda _s: False, pause_s, poll=self._drain_changes)
                pause_s = min(pause_s * 2, 4.0)
                if not self.telemetry.state().armed:
                    self._airborne = False
                    self._vehicle_left = "landed"
                    return

    def _hold_here(self) -> None:
        state = self.telemetry.state()
        if self.stream.running and state.pose is not None:
            self.stream.hold(state.pose)
            self._vehicle_left = "holding"
            self.log.event("hold", time_s=self.clock.now_s())
            target = state.pose
            self.telemetry.wait_for(
                lambda s: s.speed_m_s is not None and s.speed_m_s < self.vehicle.settle_speed_m_s
                and s.pose is not None and _distance_m(s.pose, target) < 1.0, HOLD_SETTLE_S,
                poll=self._drain_changes)
        else:
            self._hold_by_mode()

    def _hold_by_mode(self) -> None:
        """The vehicle's own hold mode (no setpoints needed), retried like landing."""
        deadline = self.clock.deadline(SAFE_STOP_PERSIST_S / 2)
        pause_s = self.vehicle.command_timeout_s
        while True:
            try:
                self._flavour.set_mode(self.commander, self._flavour.hold_mode,
                                       self.telemetry.state().armed)
                self._vehicle_left = "holding"
                return
            except (CommandDenied, LinkTimeout) as error:
                self.log.event("hold_refused", reason=str(error))
                if deadline.expired():
                    self._vehicle_left = ("in its control mode with setpoints stopping "
                                          "(hold and land refused): its failsafe decides")
                    return
                self.telemetry.wait_for(lambda _s: False, pause_s, poll=self._drain_changes)
                pause_s = min(pause_s * 2, 4.0)
