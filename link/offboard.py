"""The setpoint stream: position + yaw targets at a steady rate, in its own thread.

PX4 leaves OFFBOARD when the newest setpoint is older than ``COM_OF_LOSS_T`` (1 s), and
refuses to enter it until setpoints flow; ArduPilot's GUIDED holds the last position
target. So the stream runs on its own timer (periods on the vehicle's clock) and never
waits on the mission: the mission hands it either a fixed target (``hold``) or a
motion (``follow``: a function of vehicle time since the motion began), and every tick
sends what that gives *now*. The mission never has to be on time for the vehicle to be
safe.

A motion may give a ``Setpoint`` with the velocity (and acceleration) of the planned
motion as feed-forward (``motion_setpoints``): a position-only target makes the
vehicle's position controller chase a moving point with lag, and on a climbing segment
the horizontal and vertical lags differ, so the vehicle leaves the line (ArduPilot SITL:
0.28 m on the demo mission, 1.6 m behind the setpoint); with velocity and acceleration
of a jerk-limited motion the controller moves with the setpoint (0.06 m; docs/flying.md).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from link import wire
from link.telemetry import VehicleClockEstimate
from mission.frames import Alignment, NedSetpoint
from mission.trajectory import SegmentMotion

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Setpoint:
    """A target pose with optional feed-forward, local NED (m/s, m/s2)."""

    pose: NedSetpoint
    velocity_m_s: Vec3 | None = None
    accel_m_s2: Vec3 | None = None


Motion = Callable[[float], NedSetpoint | Setpoint]


def motion_setpoints(motion: SegmentMotion, alignment: Alignment,
                     feed_forward: str) -> Callable[[float], Setpoint]:
    """The setpoints of ``motion`` in local NED: pose, plus its velocity (``velocity``) and
    acceleration (``acceleration``) as feed-forward, the exact derivatives of the position
    sent at the same instant (``mission.frames`` converts all three), never a stale or
    differenced value. ``none``: pose only."""
    if feed_forward == "none":
        return lambda t: Setpoint(alignment.to_ned(motion.at(t)[0]))

    def at(t: float) -> Setpoint:
        pose, velocity = motion.at(t)
        accel = (alignment.vector_to_ned(motion.acceleration(t))
                 if feed_forward == "acceleration" else None)
        return Setpoint(alignment.to_ned(pose), alignment.vector_to_ned(velocity), accel)
    return at


def _as_setpoint(target: NedSetpoint | Setpoint) -> Setpoint:
    return target if isinstance(target, Setpoint) else Setpoint(target)


class SetpointStream:
    """Sends SET_POSITION_TARGET_LOCAL_NED at ``rate_hz`` (vehicle clock) while started."""

    def __init__(self, link: wire.Wire, clock: VehicleClockEstimate, rate_hz: float,
                 feed_forward: str = "none", hold_rate_hz: float | None = None) -> None:
        hold_rate_hz = rate_hz if hold_rate_hz is None else hold_rate_hz
        for rate in (rate_hz, hold_rate_hz):
            if not 0 < rate <= 1000:
                raise ValueError(f"setpoint rate must be in (0, 1000] Hz, got {rate}")
        self._link = link
        self._clock = clock
        self.period_s = 1.0 / rate_hz
        # A fixed target needs no fine steps, only to keep the vehicle's watch fed (PX4:
        # COM_OF_LOSS_T, 1 s): half the demo flight is holds, and its setpoints were a
        # third of the client's CPU (docs/benchmarks.md, "2026-12-22, later").
        self.hold_period_s = 1.0 / hold_rate_hz
        self._holding = False
        self._lock = threading.Lock()
        self._motion: Motion | None = None
        self._motion_start_s = 0.0
        self._last: NedSetpoint | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.sent = 0
        self.set_feed_forward(feed_forward)

    def set_feed_forward(self, feed_forward: str) -> None:
        """What a fixed target carries from now on (``none``, ``velocity``,
        ``acceleration``): zero feed-forward with the setpoint kind of the moves.

        ArduPilot switches GUIDED's controller (position-only: its position shaper) by what
        a target carries, and the switch between a move and a hold upset it (0.08 m hover
        errors, not 0.03)."""
        zero = (0.0, 0.0, 0.0)
        self._hold_velocity = None if feed_forward == "none" else zero
        self._hold_accel = zero if feed_forward == "acceleration" else None

    # ------------------------------------------------------------ what to send

    def hold(self, target: NedSetpoint) -> None:
        """Send ``target`` on every tick from now on."""
        setpoint = Setpoint(target, self._hold_velocity, self._hold_accel)
        with self._lock:
            self._motion = lambda _t, setpoint=setpoint: setpoint
            self._motion_start_s = self._clock.now_s()
            self._last = target
            self._holding = True

    def follow(self, motion: Motion, start_s: float | None = None) -> float:
        """Send ``motion(t)``, ``t`` = vehicle seconds since ``start_s`` (default now).

        Returns the start time used.
        """
        start = self._clock.now_s() if start_s is None else start_s
        with self._lock:
            self._motion = motion
            self._motion_start_s = start
            self._last = _as_setpoint(motion(0.0)).pose
            self._holding = False
        return start

    def current(self) -> NedSetpoint | None:
        """The target sent last (or about to be sent first)."""
        with self._lock:
            return self._last

    def _target_at(self, now_s: float) -> Setpoint | None:
        with self._lock:
            if self._motion is None:
                return None
            target = _as_setpoint(self._motion(now_s - self._motion_start_s))
            self._last = target.pose
            return target

    # ------------------------------------------------------------ the loop

    @property
    def running(self) -> bool:
        """Whether the stream thread is sending."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start streaming (a target must be set first, as MAVSDK insists)."""
        if self.current() is None:
            raise RuntimeError("set a target with hold() or follow() before start()")
        if self.running:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="setpoints", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop streaming (the vehicle then falls back to its own failsafe or mode)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None

    def _loop(self) -> None:
        next_wall = time.monotonic()
        while not self._stop.is_set():
            now_s = self._clock.now_s()
            target = self._target_at(now_s)
            if target is not None:
                pose = target.pose
                self._link.send_position_target(now_s, pose.north_m, pose.east_m,
                                                pose.down_m, pose.yaw_rad,
                                                target.velocity_m_s, target.accel_m_s2)
                self.sent += 1
            period_s = self.hold_period_s if self._holding else self.period_s
            next_wall += self._clock.wall_for(period_s)
            now = time.monotonic()
            if next_wall < now - self._clock.wall_for(period_s):
                next_wall = now  # fell behind (a stall): no burst to catch up
            # never sleep longer than a period at speed-up 1 (a bad rate estimate must
            # not silence the stream)
            delay = min(next_wall - now, period_s)
            if delay > 0:
                # a plain sleep wakes for half the CPU of Event.wait (30 against 60 us
                # here, 20 times a second); stop() waits for it, at most one period
                time.sleep(delay)
