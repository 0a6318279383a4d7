"""Pointing the camera: find the gimbal, command a pitch, and know it got there.

Gimbal Protocol v2, as the two autopilots implement it (their sources, and what their
SITLs answered: docs/flying.md, "Pointing the gimbal"):

- **Discovery**: ``REQUEST_MESSAGE(GIMBAL_MANAGER_INFORMATION)`` to the autopilot. PX4's
  gimbal manager (``src/modules/gimbal``, started when ``MNT_MODE_IN`` >= 0) answers
  from the autopilot's component with its pitch range (MNT_MAX_PITCH / the device's);
  ArduPilot's mount library (``AP_Mount``, a backend per ``MNT1_TYPE``) answers with
  MNT1_PITCH_MIN/MAX. A vehicle without a gimbal refuses the request or never answers.
  A MAVLink gimbal device behind the manager (MAV_COMP_ID_GIMBAL..GIMBAL6) is heard
  from then on: it may send the attitude reports itself.
- **Control**: PX4 accepts DO_GIMBAL_MANAGER_PITCHYAW only from the sender in primary
  control (DENIED otherwise; seen on PX4 1.15 SIH), so DO_GIMBAL_MANAGER_CONFIGURE with
  our own system and component ids comes first, and again after a DENIED. ArduPilot
  acks it and does not check.
- **Pointing**: DO_GIMBAL_MANAGER_PITCHYAW, pitch in degrees from the horizon
  (GIMBAL_MANAGER_FLAGS_PITCH_LOCK), yaw 0 in the vehicle frame (the vehicle's own yaw
  aims the camera). A vehicle that answers UNSUPPORTED gets DO_MOUNT_CONTROL (mode
  MAVLINK_TARGETING) instead.
- **Confirmation**: GIMBAL_DEVICE_ATTITUDE_STATUS, asked for at ``ATTITUDE_RATE_HZ``;
  its quaternion gives the pitch (``wire.quaternion_pitch_rad``). Only a report that
  arrived after the wait began counts. Both autopilots report the *commanded* angle of
  a servo gimbal (no feedback), and ArduPilot's servo backend reports nothing new
  unless a servo output is assigned to the mount's tilt: an accepted command is not a
  pointed camera, so the report is waited for, within ``gimbal_pitch_tolerance_deg``
  and ``gimbal_settle_timeout_s``.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

from link import wire
from link.commands import CommandDenied, Commander, LinkTimeout, params
from link.telemetry import VehicleClockEstimate

ATTITUDE_RATE_HZ = 10.0
"""GIMBAL_DEVICE_ATTITUDE_STATUS rate asked for (a settled gimbal is seen within 0.1 s)."""
DISCOVERY_WAIT_S = 1.0
"""Vehicle seconds to wait for GIMBAL_MANAGER_INFORMATION after each request."""
DISCOVERY_TRIES = 3


@dataclass(frozen=True, slots=True)
class Pointing:
    """The outcome of pointing at one capture: the pitch asked for and what was measured."""

    commanded_rad: float
    measured_rad: float | None  # the last report since the wait began (None: no report)
    settled: bool  # within the tolerance before the deadline
    waited_s: float  # vehicle seconds from the start of the wait
    commands: int  # pointing commands sent for this pitch


class GimbalClient:
    """Points the bound vehicle's gimbal and reads back where it points."""

    def __init__(self, link: wire.Wire, commander: Commander, clock: VehicleClockEstimate,
                 *, autopilot: str) -> None:
        self._link = link
        self._commander = commander
        self._clock = clock
        self.autopilot = autopilot
        self.info: wire.GimbalInfo | None = None
        self._cond = threading.Condition()
        self._reading: tuple[float, float] | None = None  # (vehicle s received, pitch rad)
        self._in_control = False
        self._use_mount_control = False
        self._commanded: float | None = None  # the pitch last acked (None: resend it)
        self._counted: float | None = None  # the pitch ``_commands`` counts sends of
        self._commands = 0
        self.commands_sent = 0
        link.listen(self._on_event, (wire.GimbalInfo, wire.GimbalAttitude))

    # ------------------------------------------------------------ reader thread

    def _on_event(self, event: wire.Event) -> None:
        if isinstance(event, wire.GimbalInfo):
            with self._cond:
                if self.info is None:
                    self.info = event
                self._cond.notify_all()
        elif isinstance(event, wire.GimbalAttitude):
            with self._cond:
                self._reading = (self._clock.now_s(), event.pitch_rad)
                self._cond.notify_all()

    # ------------------------------------------------------------ discovery

    def discover(self, poll: Callable[[], None] | None = None) -> wire.GimbalInfo | None:
        """The gimbal manager's information (None: the vehicle reports no gimbal); on a
        gimbal found, its attitude reports are asked for.

        Both autopilots run the gimbal manager themselves (a MAVLink gimbal device, compid
        154, sits behind it): the request goes to the autopilot. Without a gimbal PX4
        answers DENIED, ArduPilot ACCEPTED and then nothing (GIMBAL_FACTS, both SITLs).
        """
        for component in wire.GIMBAL_COMPONENT_IDS:
            self._link.allow_component(component)
        for _ in range(DISCOVERY_TRIES):
            try:
                self._commander.send(wire.Command.REQUEST_MESSAGE,
                                     params(float(wire.Stream.GIMBAL_MANAGER_INFORMATION)),
                                     retries=0, poll=poll)
            except CommandDenied:
                break  # no gimbal manager
            except LinkTimeout:
                continue
            if self._wait(lambda: self.info is not None, DISCOVERY_WAIT_S, poll):
                break
        if self.info is not None:
            try:
                self._commander.send(wire.Command.SET_MESSAGE_INTERVAL,
                                     params(float(wire.Stream.GIMBAL_DEVICE_ATTITUDE_STATUS),
                                            1e6 / ATTITUDE_RATE_HZ), poll=poll)
            except (CommandDenied, LinkTimeout):
                pass  # it may stream them anyway; the settle wait says if not
        return self.info

    def _wait(self, predicate: Callable[[], bool], timeout_s: float,
              poll: Callable[[], None] | None) -> bool:
        deadline = self._clock.deadline(timeout_s)
        while True:
            with self._cond:
                if predicate():
                    return True
                if deadline.expired():
                    return False
                self._cond.wait(timeout=min(0.02, max(0.001, self._clock.wall_for(
                    deadline.remaining_s()))))
            if poll is not None:
                poll()

    # ------------------------------------------------------------ pointing

    def _take_control(self, poll: Callable[[], None] | None) -> None:
        self._commander.send(wire.Command.DO_GIMBAL_MANAGER_CONFIGURE,
                             wire.gimbal_configure_params(), poll=poll)
        self._in_control = True

    def point(self, pitch_rad: float, poll: Callable[[], None] | None = None) -> None:
        """Command ``pitch_rad`` (positive up, from the horizon); returns once acked.

        Raises ``CommandDenied`` or ``LinkTimeout`` when the vehicle will not take it.
        """
        if self._counted != pitch_rad:
            self._counted, self._commands = pitch_rad, 0
        if self._use_mount_control:
            self._send_mount_control(pitch_rad, poll)
            return
        if not self._in_control:
            try:
                self._take_control(poll)
            except CommandDenied as error:
                if error.result is not wire.Result.UNSUPPORTED:
                    raise
                self._in_control = True  # a manager without control arbitration
        values = wire.gimbal_pitchyaw_params(pitch_rad, nan_unused=self.autopilot == "px4")
        try:
            self._send(wire.Command.DO_GIMBAL_MANAGER_PITCHYAW, values, pitch_rad, poll)
        except CommandDenied as error:
            if error.result is wire.Result.UNSUPPORTED:
                self._use_mount_control = True
                self._send_mount_control(pitch_rad, poll)
            elif error.result is wire.Result.DENIED:
                self._take_control(poll)  # someone else took primary control
                self._send(wire.Command.DO_GIMBAL_MANAGER_PITCHYAW, values, pitch_rad, poll)
            else:
                raise

    def _send_mount_control(self, pitch_rad: float, poll: Callable[[], None] | None) -> None:
        self._send(wire.Command.DO_MOUNT_CONTROL, wire.mount_control_params(pitch_rad),
                   pitch_rad, poll)

    def _send(self, command: wire.Command, values: tuple, pitch_rad: float,
              poll: Callable[[], None] | None) -> None:
        self._commands += 1
        self.commands_sent += 1
        self._commander.send(command, values, poll=poll)
        self._commanded = pitch_rad

    def point_nowait(self, pitch_rad: float) -> None:
        """Send the pitch command without waiting for its ack (pointing ahead, while the
        sequencer starts the next segment: a blocking send held the setpoint for a
        resend's timeout whenever an ack was late). ``settle`` confirms it by the
        reports and resends with an ack wait when they do not come."""
        if self._commanded == pitch_rad:
            return  # already on its way there (pre-flight points at the first capture)
        if self._counted != pitch_rad:
            self._counted, self._commands = pitch_rad, 0
        if self._use_mount_control:
            command, values = wire.Command.DO_MOUNT_CONTROL, wire.mount_control_params(pitch_rad)
        else:
            command = wire.Command.DO_GIMBAL_MANAGER_PITCHYAW
            values = wire.gimbal_pitchyaw_params(pitch_rad,
                                                 nan_unused=self.autopilot == "px4")
        self._commands += 1
        self.commands_sent += 1
        self._link.send_command(wire.AUTOPILOT_COMPONENT_ID, command, values)
        self._commanded = pitch_rad

    @property
    def command(self) -> str:
        """The pointing command in use, by name (for the log)."""
        return ("DO_MOUNT_CONTROL" if self._use_mount_control
                else "DO_GIMBAL_MANAGER_PITCHYAW")

    def measured_rad(self, max_age_s: float = 1.0) -> float | None:
        """The last reported pitch, if it arrived within ``max_age_s`` (vehicle s)."""
        with self._cond:
            reading = self._reading
        if reading is None or self._clock.now_s() - reading[0] > max_age_s:
            return None
        return reading[1]

    def settle(self, pitch_rad: float, tolerance_rad: float, timeout_s: float,
               poll: Callable[[], None] | None = None) -> Pointing:
        """Point at ``pitch_rad`` (unless already commanded) and wait for a report within
        ``tolerance_rad`` that arrived after this call; the command is resent once,
        halfway through ``timeout_s`` (a command or its effect may be lost)."""
        start = self._clock.now_s()
        if self._commanded != pitch_rad:
            self._try_point(pitch_rad, poll)
        deadline = self._clock.deadline(timeout_s)
        resent = False

        def fresh() -> tuple[float, float] | None:
            reading = self._reading
            return reading if reading is not None and reading[0] >= start else None

        while True:
            with self._cond:
                reading = fresh()
                if reading is not None and abs(reading[1] - pitch_rad) <= tolerance_rad:
                    return Pointing(pitch_rad, reading[1], True,
                                    self._clock.now_s() - start, self._commands)
                if deadline.expired():
                    return Pointing(pitch_rad, None if reading is None else reading[1],
                                    False, self._clock.now_s() - start, self._commands)
                self._cond.wait(timeout=min(0.02, max(0.001, self._clock.wall_for(
                    deadline.remaining_s()))))
            if poll is not None:
                poll()
            if not resent and self._clock.now_s() - start > timeout_s / 2:
                resent = True
                self._try_point(pitch_rad, poll, resend=True)

    def _try_point(self, pitch_rad: float, poll: Callable[[], None] | None,
                   resend: bool = False) -> None:
        """``point``, a refusal left to the settle wait to report (it cannot settle)."""
        if resend:
            self._commanded = None
        try:
            self.point(pitch_rad, poll)
        except (CommandDenied, LinkTimeout):
            pass
