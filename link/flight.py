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

``Flight`` runs this sequence and ends it; the parts are modules of their own, as
MAVSDK's plugins: ``link.session`` (1, 2: the link and its handles), ``link.preflight``
(3), ``link.actions`` (arm, modes, take-off, land, hold, safe stop),
``link.sequencer`` (4-6: rows, second chances, link-loss recovery, return) and
``link.capture_step`` (one capture). ``MissionModeFlight`` (``link.mission_flight``)
replaces pre-flight (on ``--resume``), take-off, rows and ending through the
``_preflight``, ``_take_off``, ``_fly_rows``, ``_finish`` and ``_final_outcome`` hooks.
"""

from __future__ import annotations

import os

from link import wire
from link.actions import Actions, in_air
from link.camera import CameraClient
from link.capture_step import CaptureStep
from link.commands import CommandDenied, Commander, LinkTimeout
from link.flight_log import FlightLog
from link.offboard import SetpointStream
from link.preflight import preflight
from link.results import (
    CaptureRecord,
    FlightOptions,
    FlightResult,
    MissingCapture,
    Outcome,
    path_digest,
)
from link.sequencer import Sequencer
from link.session import Abort, LinkLost, LowBattery, Reporter, Session, SilentReporter
from link.telemetry import Telemetry, VehicleClockEstimate
from mission.config import VehicleConfig
from mission.frames import Alignment, CloudPose
from mission.path import MissionPath


def _cpu_s() -> float:
    """CPU seconds (user + system) this process has used."""
    times = os.times()
    return times.user + times.system


class Flight:
    """One session of flying ``path`` with ``vehicle`` limits over ``options.connection``.

    ``session``, ``actions`` and the handles (``link``, ``telemetry``, ``clock``,
    ``commander``, ``camera``, ``stream``, ``log``) exist once ``run`` has started;
    ``_captures`` and ``_missing`` are the tally every sequencer adds to.
    """

    def __init__(self, path: MissionPath, vehicle: VehicleConfig, options: FlightOptions,
                 reporter: Reporter | None = None) -> None:
        self.path = path
        self.vehicle = vehicle
        self.options = options
        self.reporter = reporter or SilentReporter()
        first = path.rows[0]
        self.alignment = Alignment.for_path(first.position_m, vehicle.takeoff_height_m,
                                            vehicle.origin_m, vehicle.heading_rad)
        self._capture_rows = path.captures
        self._captures: list[CaptureRecord] = []
        self._missing: list[MissingCapture] = []

    # ================================================================== the handles

    @property
    def link(self) -> wire.Wire:
        """The wire (the session's)."""
        return self.session.link

    @property
    def telemetry(self) -> Telemetry:
        """The vehicle's telemetry (the session's)."""
        return self.session.telemetry

    @property
    def clock(self) -> VehicleClockEstimate:
        """The vehicle's clock (the session's)."""
        return self.session.clock

    @property
    def commander(self) -> Commander:
        """Commands with acks and retries (the session's)."""
        return self.session.commander

    @property
    def camera(self) -> CameraClient | None:
        """The camera client, once connected (the session's)."""
        return self.session.camera

    @property
    def stream(self) -> SetpointStream:
        """The offboard setpoint stream (the session's)."""
        return self.session.stream

    @property
    def log(self) -> FlightLog:
        """The flight log (the session's)."""
        return self.session.log

    # ================================================================== entry point

    def run(self) -> FlightResult:
        """Fly the mission; always returns (Ctrl-C included), never raises for the vehicle."""
        session = Session(self.vehicle, self.options, self.reporter)
        self.session = session
        self.actions = Actions(session)
        self.step = CaptureStep(session, self.path, self.alignment, self._captures,
                                self._missing)
        self.sequencer = Sequencer(session, self.actions, self.path, self.alignment,
                                   self.step)
        log, link, stream = session.log, session.link, session.stream
        skipped = len([r for r in self._capture_rows if r in self.options.done_rows])
        log.event("session_start", path=self.path.source, path_sha256=path_digest(self.path),
                  rows=len(self.path.rows), captures=len(self._capture_rows),
                  already_done=sorted(self.options.done_rows), link=self.options.connection,
                  **self.options.session_info)
        outcome, message = Outcome.COMPLETED, "mission complete"
        cpu_start = _cpu_s()
        session.start()
        try:
            try:
                session.connect()
                self._preflight()
                self._take_off()
                self._fly_rows()
                self._finish()
                outcome, message = self._final_outcome()
            except KeyboardInterrupt:
                outcome, message = Outcome.INTERRUPTED, "interrupted (Ctrl-C)"
                session.note("interrupted: holding, then landing (Ctrl-C again to land now)")
                log.event("interrupted", time_s=session.clock.now_s())
                self.actions.safe_stop(hold_first=True)
            except LowBattery as why:
                outcome, message = Outcome.INCOMPLETE, f"battery low: {why}; returned and landed"
                self.sequencer.return_and_land()
            except LinkLost:
                outcome, message = self._recover_and_finish()
            except (CommandDenied, LinkTimeout, Abort) as error:
                outcome = getattr(error, "outcome", Outcome.REFUSED)
                if isinstance(error, LinkTimeout):
                    outcome = Outcome.LINK_LOST if session.never_heard() else Outcome.REFUSED
                message = str(error)
                if outcome is not Outcome.LINK_LOST and not self.sequencer.hands_off:
                    self.actions.safe_stop(hold_first=True)
        except KeyboardInterrupt:
            outcome, message = Outcome.INTERRUPTED, "interrupted (Ctrl-C) twice"
        finally:
            session.drain_changes()
            self.step.log_unsettled()
            session.stop()
            flight_time = (0.0 if session.flight_start_s is None
                           else session.clock.now_s() - session.flight_start_s)
            segments = self.sequencer.segments
            holds = self.sequencer.track_holds
            result = FlightResult(
                outcome=outcome, message=message, captures=tuple(self._captures),
                missing=tuple(self._missing), planned_captures=len(self._capture_rows),
                skipped_captures=skipped, track=self._flown_track(),
                vehicle_left=session.vehicle_left,
                autopilot=session.flavour.name if session.flavour else "unknown",
                flight_time_s=flight_time,
                max_cross_track_m=max((t.max_m for t in segments), default=None),
                track_holds=holds)
            log.event("session_end", outcome=outcome.value, message=message,
                      captures=len(self._captures), missing=[m.row for m in self._missing],
                      vehicle_left=session.vehicle_left,
                      wire={"received": link.stats.received, "sent": link.stats.sent,
                            "bad_data": link.stats.bad_data, "foreign": link.stats.foreign},
                      setpoints_sent=stream.sent,
                      client_cpu_s=round(_cpu_s() - cpu_start, 3),
                      max_cross_track_m=(None if result.max_cross_track_m is None
                                         else round(result.max_cross_track_m, 4)),
                      track_holds=holds)
            session.close()
        return result

    # ================================================================== the hooks

    def _preflight(self) -> None:
        """The pre-flight checks (``MissionModeFlight`` on ``--resume``: pick up first)."""
        preflight(self.session, self.actions, self.path)

    def _take_off(self) -> None:
        """Leave the ground and reach the first row (``MissionModeFlight``: upload, start);
        with ``--resume`` and the vehicle flying, take it over in the air instead."""
        state = self.telemetry.state()
        if self.options.resume and state.armed and in_air(state):
            self.sequencer.take_over()
            return
        self.sequencer.take_off()

    def _fly_rows(self) -> None:
        """Fly the rows and take the captures."""
        self.sequencer.fly_rows()

    def _finish(self) -> None:
        """Come back and land (or hover)."""
        self.sequencer.finish()

    def _final_outcome(self) -> tuple[Outcome, str]:
        todo = len(self._capture_rows) - len(self.options.done_rows & set(self._capture_rows))
        if self._missing:
            return (Outcome.INCOMPLETE, f"{len(self._captures)} of {todo} captures confirmed; "
                    f"missing at rows {', '.join(str(m.row) for m in self._missing)}")
        return Outcome.COMPLETED, f"all {todo} captures confirmed"

    # ================================================================== ending

    def _flown_track(self) -> tuple[CloudPose, ...]:
        """The track from take-off on: before it, the estimate of a vehicle on the ground
        wanders while GPS converges (PX4 SIH drew a 50 m scribble)."""
        start = self.session.flight_start_s
        if start is None:
            return ()
        return tuple(self.alignment.to_cloud(p) for t, p in self.telemetry.track() if t >= start)

    def _recover_and_finish(self) -> tuple[Outcome, str]:
        """A link lost outside the rows (take-off, return, landing): take control back
        and end the flight safely; the captures taken stand."""
        session = self.session
        if not session.airborne:
            session.vehicle_left = "unknown"
            return Outcome.LINK_LOST, (f"link lost: nothing from the vehicle for "
                                       f"{self.vehicle.heartbeat_timeout_s:g} s")
        try:
            self.sequencer.recover_link(self.sequencer.reached_row)
            self._finish()
        except Abort as error:  # lost for good, or its failsafe has taken over
            return error.outcome, str(error)
        except (CommandDenied, LinkTimeout) as error:
            self.actions.safe_stop(hold_first=True)
            return Outcome.REFUSED, str(error)
        except (LinkLost, LowBattery):
            self.actions.safe_stop(hold_first=True)
        outcome, message = self._final_outcome()
        todo = len(self._capture_rows) - len(self.options.done_rows & set(self._capture_rows))
        if outcome is Outcome.COMPLETED and len(self._captures) < todo:
            outcome = Outcome.INCOMPLETE
            message = f"{len(self._captures)} of {todo} captures confirmed (link lost)"
        return outcome, message
