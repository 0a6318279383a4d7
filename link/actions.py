"""Vehicle actions: arm, set a mode and see it, take off, land, hold, stop safely.

As MAVSDK's action plugin, each is one verb on the session's commander and telemetry,
retried where the vehicle may refuse for a while (arming before its estimate is
ready, landing refused or unanswered), with a deadline on the vehicle's clock.

Take-off leaves the ground under our control and stops there; the climb to the first
row is the sequencer's:
- PX4: stream setpoints at the take-off point, switch to OFFBOARD, arm (then the climb
  moves the setpoint: one mode for the whole flight, our speed limits, no AUTO.TAKEOFF
  to OFFBOARD hand-over; PX4's own offboard examples stream, switch, arm).
- ArduPilot: GUIDED, arm, NAV_TAKEOFF to the first row's height (a position target
  would replace the takeoff), then stream setpoints from the reached pose.
"""

from __future__ import annotations

from collections.abc import Callable

from link import autopilots, wire
from link.autopilots import Flavour
from link.commands import CommandDenied, LinkTimeout
from link.results import Outcome
from link.session import Abort, LinkLost, Session, ned_distance_m
from link.telemetry import VehicleState
from mission.frames import NedSetpoint

PRESTREAM_S = 1.0
"""Setpoints stream this long (>= 20 samples at 20 Hz) before OFFBOARD is requested."""
MODE_CONFIRM_S = 3.0
"""The heartbeat must show a commanded mode within this (MAVSDK's offboard rule)..."""
MODE_TRIES = 3
"""...else the mode is commanded again, this many times in all."""
HOLD_SETTLE_S = 5.0
"""After Ctrl-C or a failure, hover at most this long before landing."""
SAFE_STOP_PERSIST_S = 30.0
"""A refused or unanswered LAND (or hold) is retried with backoff this long (vehicle s)."""
RETRY_PAUSE_MAX_S = 4.0
"""The backoff between those retries doubles from command_timeout_s up to this."""
LAND_SPEED_M_S = 0.3
"""Slowest descent we expect from the autopilot's land mode (for the landing deadline)."""
LAND_MARGIN_S = 20.0
"""Landing deadline on top of height / LAND_SPEED_M_S (touchdown detection, disarm)."""
TAKEOFF_MARGIN_S = 15.0
"""Take-off deadline on top of height / max_speed_v_m_s."""
ARM_RETRY_S = 1.0
"""Pause between arming attempts while the vehicle refuses (position not ready...)."""
ARM_HEARTBEAT_WAIT_S = 3.0
"""Safe stop after an ARM was sent: wait this long for a heartbeat sent after it (1 Hz)."""
IN_AIR_BELOW_M = 0.2
"""Higher than this above the home point counts as in the air, whatever landed says."""


def shows_mode(flavour: Flavour, name: str) -> Callable[[VehicleState], bool]:
    """The test ``set_mode`` waits for: the heartbeat shows our mode ``name``."""
    return lambda state: flavour.in_mode(state.custom_mode, name)


def landing_shown(flavour: Flavour) -> Callable[[VehicleState], bool]:
    """The test ``land`` waits for first: the land mode shown, or already disarmed."""
    return lambda state: flavour.in_mode(state.custom_mode, flavour.land_mode) or not state.armed


def in_air(state: VehicleState) -> bool:
    """Whether a safe stop must land (in the air) rather than disarm (on the ground)."""
    return state.landed in (wire.Landed.IN_AIR, wire.Landed.TAKEOFF, wire.Landed.LANDING) or (
        state.pose is not None and state.pose.down_m < -IN_AIR_BELOW_M)


def down_and_disarmed(state: VehicleState) -> bool:
    """The end of a landing: disarmed, and not reported in the air."""
    return not state.armed and state.landed in (wire.Landed.ON_GROUND, wire.Landed.UNDEFINED)


def land_deadline_s(state: VehicleState) -> float:
    """How long a landing from the state's height may take (vehicle s)."""
    height = 0.0 if state.pose is None else max(0.0, -state.pose.down_m)
    return height / LAND_SPEED_M_S + LAND_MARGIN_S


def next_pause_s(pause_s: float) -> float:
    """The backoff after one more refusal: doubled, at most RETRY_PAUSE_MAX_S."""
    return min(pause_s * 2, RETRY_PAUSE_MAX_S)


class Actions:
    """The verbs of a flight on one ``Session``; they keep its flags up to date."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self.arm_sent_s: float | None = None  # vehicle s of the first ARM sent, if any

    # ------------------------------------------------------------------ arming and modes

    def arm(self) -> None:
        """Arm, retrying refusals until ``arm_timeout_s``; the reasons are reported."""
        s = self.session
        v = s.vehicle
        deadline = s.clock.deadline(v.arm_timeout_s)
        if self.arm_sent_s is None:
            self.arm_sent_s = s.clock.now_s()
        while True:
            try:
                s.commander.send(wire.Command.ARM_DISARM, autopilots.arm_params(True),
                                 retry_rejected=False)
                break
            except CommandDenied as error:
                s.poll()
                if error.result is wire.Result.UNSUPPORTED or deadline.expired():
                    texts = s.recent_texts()
                    reasons = f"; vehicle says: {texts}" if texts else ""
                    raise CommandDenied(wire.Command.ARM_DISARM, error.result,
                                        f"still refused after {v.arm_timeout_s:g} s"
                                        f"{reasons}") from None
                s.pause(ARM_RETRY_S)
        s.armed_by_us = True
        s.wait(lambda st: st.armed, MODE_CONFIRM_S)
        s.log.event("armed_by_client", time_s=s.clock.now_s())

    def probe_arming(self) -> None:
        """No position estimate in time: ask the vehicle once, to report *its* reasons."""
        s = self.session
        v = s.vehicle
        why = f"no valid position estimate within arm_timeout_s = {v.arm_timeout_s:g} s"
        try:
            s.commander.send(wire.Command.ARM_DISARM, autopilots.arm_params(True),
                             retry_rejected=False)
        except CommandDenied as error:
            s.pause(min(ARM_RETRY_S, v.command_timeout_s))  # let its STATUSTEXT arrive
            texts = s.recent_texts()
            raise CommandDenied(wire.Command.ARM_DISARM, error.result,
                                why + (f"; vehicle says: {texts}" if texts else "")) from None
        # it would arm without a position: we will not fly like that
        s.commander.send(wire.Command.ARM_DISARM, autopilots.arm_params(False))
        raise Abort(Outcome.REFUSED, why)

    def set_mode(self, name: str) -> None:
        """Command mode ``name`` and see it in the heartbeat; an accepted change the
        heartbeat does not show is commanded again (MODE_TRIES in all): after an outage
        on a lossy, loaded link the vehicle's 1 Hz heartbeat or its switch can lag, and
        that ended flights `refused` (docs/reliability.md, the open problem)."""
        s = self.session
        flavour = s.flavour
        for attempt in range(MODE_TRIES):
            flavour.set_mode(s.commander, name, s.telemetry.state().armed)
            got = s.wait(shows_mode(flavour, name), MODE_CONFIRM_S)
            if got is not None:
                return
            s.log.event("mode_not_shown", mode=name, attempt=attempt + 1,
                        time_s=s.clock.now_s())
        raise Abort(Outcome.REFUSED, f"the vehicle accepted {name} but its heartbeat "
                                     f"does not show it after {MODE_TRIES} tries of "
                                     f"{MODE_CONFIRM_S:g} s")

    def set_mode_quietly(self, name: str) -> bool:
        """``set_mode``, logging a refusal instead of raising it; True if it took."""
        try:
            self.set_mode(name)
            return True
        except (CommandDenied, LinkTimeout, Abort) as error:
            self.session.log.event("mode_refused", mode=name, reason=str(error))
            return False

    # ------------------------------------------------------------------ take-off

    def ground_pose(self) -> NedSetpoint:
        """Where the vehicle stands (it must have a local position to take off)."""
        state = self.session.telemetry.state()
        if state.pose is None:
            raise Abort(Outcome.REFUSED, "no local position")
        return state.pose

    def take_off(self, ground: NedSetpoint, first_down_m: float) -> NedSetpoint:
        """Arm and leave the ground in the control mode, setpoints streaming (see the
        module docstring); returns the setpoint the climb to the first row starts from:
        the ground (PX4) or the pose NAV_TAKEOFF reached at ``first_down_m`` (ArduPilot)."""
        s = self.session
        v, flavour = s.vehicle, s.flavour
        if flavour.stream_before_control:
            s.stream.hold(ground)
            s.stream.start()
            s.pause(PRESTREAM_S)
            self.set_mode(flavour.control_mode)
            self.arm()
            s.airborne = True
            s.in_control = True
            s.flight_start_s = s.clock.now_s()
            return ground
        self.set_mode(flavour.control_mode)
        self.arm()
        height = ground.down_m - first_down_m
        s.commander.send(wire.Command.NAV_TAKEOFF, autopilots.takeoff_params(height))
        s.airborne = True
        s.flight_start_s = s.clock.now_s()
        s.log.event("takeoff", height_m=round(height, 3), time_s=s.clock.now_s())
        climb = s.wait(lambda st: st.pose is not None
                       and abs(st.pose.down_m - first_down_m) < v.settle_position_m,
                       height / v.max_speed_v_m_s + TAKEOFF_MARGIN_S)
        if climb is None:
            raise Abort(Outcome.REFUSED, f"take-off did not reach {height:.2f} m")
        reached = s.telemetry.state().pose
        s.stream.hold(NedSetpoint(reached.north_m, reached.east_m, first_down_m,
                                  reached.yaw_rad))
        s.stream.start()
        s.in_control = True
        return s.stream.current()

    # ------------------------------------------------------------------ landing and holding

    def land(self) -> None:
        """Switch to the land mode, stop the setpoints, wait for touchdown and disarm."""
        s = self.session
        flavour = s.flavour
        s.reporter.update(phase="landing")
        s.in_control = False
        s.check_battery = False
        state = s.telemetry.state()
        flavour.set_mode(s.commander, flavour.land_mode, state.armed)
        s.log.event("land", time_s=s.clock.now_s())
        s.wait(landing_shown(flavour), MODE_CONFIRM_S)
        s.stream.stop()
        if s.wait(down_and_disarmed, land_deadline_s(state)) is None:
            raise Abort(Outcome.REFUSED, "the vehicle did not land and disarm in time")
        s.airborne = False
        s.vehicle_left = "landed"
        s.log.event("landed", time_s=s.clock.now_s())

    def land_persistently(self) -> None:
        """Land, retrying a refused or unanswered LAND with backoff for SAFE_STOP_PERSIST_S.

        A refusal is final for a mission command, not for getting the vehicle down: the
        setpoint stream keeps it holding meanwhile, so it is never in the air without
        setpoints. Raises the last error when the vehicle still will not land.
        """
        s = self.session
        deadline = s.clock.deadline(SAFE_STOP_PERSIST_S)
        pause_s = s.vehicle.command_timeout_s
        while True:
            try:
                self.land()
                return
            except (CommandDenied, LinkTimeout) as error:
                if deadline.expired() or (isinstance(error, CommandDenied)
                                          and error.result is wire.Result.UNSUPPORTED):
                    raise
                s.log.event("land_retry", reason=str(error), time_s=s.clock.now_s())
                s.note(f"landing: {error}; retrying in {pause_s:g} s", 4)
                s.idle(pause_s)
                pause_s = next_pause_s(pause_s)
                if not s.telemetry.state().armed:
                    s.airborne = False
                    s.vehicle_left = "landed"
                    return

    def hold_here(self) -> None:
        """Hover where the vehicle is (setpoints, else its hold mode) for it to settle."""
        s = self.session
        state = s.telemetry.state()
        if s.stream.running and state.pose is not None:
            s.stream.hold(state.pose)
            s.vehicle_left = "holding"
            s.log.event("hold", time_s=s.clock.now_s())
            target = state.pose
            s.telemetry.wait_for(
                lambda st: st.speed_m_s is not None
                and st.speed_m_s < s.vehicle.settle_speed_m_s
                and st.pose is not None and ned_distance_m(st.pose, target) < 1.0,
                HOLD_SETTLE_S, poll=s.drain_changes)
        else:
            self.hold_by_mode()

    def hold_by_mode(self) -> None:
        """The vehicle's own hold mode (no setpoints needed), retried like landing."""
        s = self.session
        deadline = s.clock.deadline(SAFE_STOP_PERSIST_S / 2)
        pause_s = s.vehicle.command_timeout_s
        while True:
            try:
                s.flavour.set_mode(s.commander, s.flavour.hold_mode, s.telemetry.state().armed)
                s.vehicle_left = "holding"
                return
            except (CommandDenied, LinkTimeout) as error:
                s.log.event("hold_refused", reason=str(error))
                if deadline.expired():
                    s.vehicle_left = ("in its control mode with setpoints stopping "
                                      "(hold and land refused): its failsafe decides")
                    return
                s.idle(pause_s)
                pause_s = next_pause_s(pause_s)

    def safe_stop(self, hold_first: bool) -> None:
        """Leave the vehicle safe: hold then land in the air, disarm on the ground."""
        s = self.session
        s.in_control = False
        s.check_battery = False
        state = s.telemetry.state()
        if s.flavour is None or state.heartbeat_s is None:
            return
        if not state.armed and self.arm_sent_s is not None:
            # an ARM whose acks were all lost may have armed it (seen under a starved
            # host: left armed on the ground): judge from a heartbeat sent after it
            sent = self.arm_sent_s
            state = s.telemetry.wait_for(
                lambda st: st.heartbeat_s is not None and st.heartbeat_s > sent + 1.0,
                ARM_HEARTBEAT_WAIT_S, poll=s.drain_changes) or s.telemetry.state()
        if not state.armed:
            s.vehicle_left = "on the ground"
            return
        try:
            if not in_air(state):
                try:
                    s.commander.send(wire.Command.ARM_DISARM, autopilots.arm_params(False))
                    s.vehicle_left = "on the ground"
                except (CommandDenied, LinkTimeout) as error:
                    s.log.event("disarm_refused", reason=str(error))
                    s.vehicle_left = "on the ground (armed; it disarms itself)"
                return
            if hold_first:
                try:
                    self.hold_here()
                except KeyboardInterrupt:
                    s.note("second Ctrl-C: landing now")
            self.land_persistently()
        except (CommandDenied, LinkTimeout, Abort, LinkLost) as error:
            s.log.event("safe_stop_failed", reason=str(error))
            s.vehicle_left = "holding (landing refused)"
            self.hold_by_mode()
        except KeyboardInterrupt:
            s.vehicle_left = "landing"
            raise
