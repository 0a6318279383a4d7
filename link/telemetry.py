"""The latest state of the vehicle, and the vehicle's clock.

Every timer of the flight client runs on the vehicle's clock: ``time_boot_ms`` of its
messages, extrapolated between messages at the rate the vehicle's clock is seen to
advance against ours. A simulator sped up 50 times therefore gets every timeout,
hold and setpoint period 50 times shorter in wall time, and a mission behaves the
same at any speed-up (PX4's test harness does the same: "autopilot time").

``Telemetry`` listens to the wire, keeps one frozen ``VehicleState`` snapshot and a
queue of notable changes (mode, arming, landed state, STATUSTEXT) for the flight log.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields

from link import wire
from link.estimate import EstimateFilter
from mission.frames import NedSetpoint

# How much of the recent past the clock-rate estimate looks at (wall seconds, and at
# most _CLOCK_MAX_SAMPLES samples: 0.3 s of wall time at 100x), and how much it needs
# before it trusts a rate other than 1.
_CLOCK_WINDOW_S = 3.0
_CLOCK_MAX_SAMPLES = 600
_CLOCK_MIN_SPAN_S = 0.3
# ... or this much of the vehicle's clock in at least _CLOCK_FAST_MIN_SPAN_S of wall time:
# at 100x, 0.3 s of wall time was 30 s of the vehicle's clock spent waiting before the
# flight, and 0.1 s still 10 s. The rate is the slope between the least delayed samples
# of the window's first and last thirds (``least_delay_rate``): over 0.04 s of wall time
# of a 100x dry run's tlog (load 6, 681 windows) it is within 0.17 % (median; 0.9 % p90),
# where the slope between the window's first and newest samples was within 1.1 % (7.5 %
# p90) and needed 0.1 s for 0.4 % (3.3 % p90). It is refined at every refresh.
_CLOCK_MIN_VEHICLE_SPAN_S = 2.0
_CLOCK_FAST_MIN_SPAN_S = 0.04
_CLOCK_AGREEMENT = 0.02
"""... and only if the rate of the window's first two thirds agrees within this share: a
stall that held back the newest samples (they then arrive together) tilts the rate of
a short window, and the early part shows it (synthetic 100x windows with stalls, 50
seeds: 17 % worst without this check, tests/unit/test_vehicle_clock.py)."""
_CLOCK_FIRST_SPAN_S = 0.02  # a rough first rate, refined as samples come
_MIN_RATE, _MAX_RATE = 0.01, 1000.0  # speed-ups beyond these are a broken clock
_CLOCK_REFRESH_S = 0.1  # wall s between full passes over the window for the offset
# ... and vehicle s: at 1x a pass every 0.1 s was 2,100 passes over ~70 samples in a demo
# flight (30 ms of CPU in a hot loop, 8 ms now; more in place) to follow a rate that does
# not change there (two crystals differ by parts per million); from 10x up the wall
# time decides.
_CLOCK_REFRESH_VEHICLE_S = 1.0
# A wait never ends sooner than this in wall time: no process answers faster than the
# operating system schedules it, whatever the simulator's speed-up.
MIN_WALL_WAIT_S = 0.05
# A wait with nothing heard looks at the time-only part of its condition (a motion's end),
# and runs its poll (link loss, battery), this often on the vehicle's clock, or every
# WAIT_POLL_WALL_S of wall time at high speed-ups. It was every 20 ms of wall time at any
# speed-up: 0.1 vehicle s from 5x up, but 50 idle wake-ups a second at 1x, the largest
# share of the client's CPU there.
WAIT_POLL_S = 0.1
WAIT_POLL_WALL_S = 0.02
# A local position older than this (vehicle s) no longer counts as a position fix.
_POSITION_FRESH_S = 1.0
# Telemetry the client asks for, per second of the vehicle's clock.
STREAM_RATES_HZ: dict[wire.Stream, float] = {
    wire.Stream.LOCAL_POSITION: 10.0,
    wire.Stream.ATTITUDE: 10.0,
    wire.Stream.EXTENDED_SYS_STATE: 2.0,
    wire.Stream.SYS_STATUS: 2.0,
    wire.Stream.BATTERY_STATUS: 1.0,
}
# What PX4's onboard link (14540 + N) streams unasked at 30-50 Hz and the client never
# reads: turned off for this link (interval -1), as 60 % of the messages parsed (PX4 SIH:
# 39 s of client CPU in a 707 s flight) were these.
UNUSED_STREAMS: tuple[wire.Stream, ...] = (
    wire.Stream.HIGHRES_IMU, wire.Stream.ATTITUDE_QUATERNION, wire.Stream.GLOBAL_POSITION,
    wire.Stream.ODOMETRY, wire.Stream.ALTITUDE, wire.Stream.DISTANCE_SENSOR,
    wire.Stream.ATTITUDE_TARGET, wire.Stream.POSITION_TARGET, wire.Stream.SERVO_OUTPUT,
    wire.Stream.VFR_HUD, wire.Stream.GPS_RAW)
# A burst of this many events wakes the waiters before its end (see Telemetry._on_event).
_NOTIFY_BURST = 4
# Events that often repeat the state unchanged (see Telemetry._on_event). A gimbal's
# attitude (10 Hz) never changes the state: the gimbal handle wakes its own waiters
# (link/gimbal.py), no session wait looks at it. (sim-vehicle sends it in the position's
# burst, so there it wakes nothing anyway; a real gimbal device streams out of step.)
_QUIET_EVENTS = (wire.Battery, wire.LandedState, wire.PositionEstimate, wire.Heartbeat,
                 wire.GimbalAttitude)
# Events applied without waking the waiters: the attitude (10 Hz, its own phase) updates
# only the yaw, which every wait reads with the next position (at most one position
# period later: no wait of the flight ends on the yaw alone); it woke the flight's thread
# 10 times a second for nothing, 2,100 wake-ups of a 1x demo dry run.
_SILENT_EVENTS = (wire.Attitude,)
# Silences longer than this (vehicle s) are remembered for recent_gap_s.
_GAP_RECORD_S = 0.2
# The plot's flown track keeps one pose per this many vehicle seconds.
_TRACK_PERIOD_S = 0.2


def least_delay_rate(samples: Sequence[tuple[float, float]], rough_rate: float) -> float:
    """Vehicle seconds per wall second from (wall s received, vehicle s sent) ``samples``.

    Every sample arrives late by a delay of its own (the sender's loop, the socket, our
    reader's turn on a core), never early; the least delayed ones lie on the line
    ``vehicle = rate * wall + offset``. So the rate is the slope between the least
    delayed sample of the first third and that of the last third of the window, found
    with ``rough_rate`` and once more with the slope found: a few late samples at
    either end (a stalled process) no longer tilt it, as they tilted the slope between
    the first and newest samples.

    >>> least_delay_rate([(0.0, 0.0), (1.0, 10.5), (2.0, 20.0), (3.0, 30.0)], 10.0)
    10.0
    """
    n = len(samples)
    if n < 2:
        return rough_rate
    k = max(1, n // 3)
    first, last = samples[:k], samples[n - k:]
    rate = rough_rate
    for _ in range(2):
        a = max(first, key=lambda s, r=rate: s[1] - r * s[0])
        b = max(last, key=lambda s, r=rate: s[1] - r * s[0])
        if b[0] <= a[0] or b[1] <= a[1]:
            break
        rate = (b[1] - a[1]) / (b[0] - a[0])
    return rate


def _agrees(window: list[tuple[float, float]], rate: float) -> bool:
    """Whether the rate of the first two thirds of ``window`` is within _CLOCK_AGREEMENT
    of ``rate`` (the whole window's)."""
    early = least_delay_rate(window[:2 * len(window) // 3], rate)
    return abs(early / rate - 1.0) <= _CLOCK_AGREEMENT


class VehicleClockEstimate:
    """``time_boot_ms`` extrapolated to now; the wall clock until the vehicle speaks."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._samples: collections.deque[tuple[float, float]] = collections.deque(
            maxlen=_CLOCK_MAX_SAMPLES)
        self._rate = 1.0
        self._offset_s: float | None = None  # vehicle time = rate * wall + offset
        self._wall_zero = time.monotonic()
        self._last_s = 0.0
        self._settled = False
        self._refreshed_s = -float("inf")  # wall s of the last full offset pass
        self._refreshed_boot_s = -float("inf")  # the vehicle's time said at that pass
        self._heard_s = -float("inf")  # the latest time the vehicle itself has said

    def sample(self, time_boot_s: float, wall_s: float | None = None) -> None:
        """Record that the vehicle said ``time_boot_s`` (received at ``wall_s``)."""
        wall_s = time.monotonic() if wall_s is None else wall_s
        with self._lock:
            if self._samples and time_boot_s < self._samples[-1][1] - 1.0:
                self._samples.clear()  # the vehicle rebooted
                self._last_s = 0.0
                self._refreshed_s = -float("inf")
                self._refreshed_boot_s = -float("inf")
                self._heard_s = -float("inf")
            self._samples.append((wall_s, time_boot_s))
            self._heard_s = max(self._heard_s, time_boot_s)
            while self._samples and wall_s - self._samples[0][0] > _CLOCK_WINDOW_S:
                self._samples.popleft()
            if self._offset_s is None:
                self._last_s = 0.0  # from the wall's stand-in to the vehicle's clock
            # Rate and offset from the whole window only every _CLOCK_REFRESH_S once the
            # rate has settled (a pass over hundreds of samples per message was the
            # client's costliest line); in between, with the rate held, the new sample
            # can only lower the delay: vehicle time = rate * wall + offset stays one line.
            if (self._offset_s is not None and self._settled
                    and (wall_s - self._refreshed_s < _CLOCK_REFRESH_S
                         or time_boot_s - self._refreshed_boot_s < _CLOCK_REFRESH_VEHICLE_S)):
                self._offset_s = max(self._offset_s, time_boot_s - self._rate * wall_s)
                return
            self._refreshed_s = wall_s
            self._refreshed_boot_s = time_boot_s
            first_wall, first_boot = self._samples[0]
            span = wall_s - first_wall
            if span >= _CLOCK_FIRST_SPAN_S and time_boot_s > first_boot:
                window = list(self._samples)
                rate = least_delay_rate(window, (time_boot_s - first_boot) / span)
                self._rate = min(_MAX_RATE, max(_MIN_RATE, rate))
                self._settled = (self._settled or span >= _CLOCK_MIN_SPAN_S
                                 or (span >= _CLOCK_FAST_MIN_SPAN_S
                                     and time_boot_s - first_boot >= _CLOCK_MIN_VEHICLE_SPAN_S
                                     and _agrees(window, rate)))
            # the least delayed sample of the window gives the offset
            self._offset_s = max(b - self._rate * w for w, b in self._samples)

    @property
    def known(self) -> bool:
        """Whether the vehicle has sent its clock yet."""
        return self._offset_s is not None

    @property
    def heard_s(self) -> float:
        """The latest time the vehicle has sent (-inf before): unlike ``now_s``, never
        ahead of what it did, however long this host or the vehicle's was starved."""
        return self._heard_s

    @property
    def settled(self) -> bool:
        """Whether the rate estimate has seen enough samples to be trusted."""
        return self._settled

    @property
    def rate(self) -> float:
        """Vehicle seconds per wall second (the simulator's speed-up)."""
        return self._rate

    def now_s(self) -> float:
        """The vehicle's clock now (s since its boot), never going backwards."""
        with self._lock:
            wall = time.monotonic()
            if self._offset_s is None:
                value = wall - self._wall_zero
            else:
                value = self._rate * wall + self._offset_s
            self._last_s = max(self._last_s, value)
            return self._last_s

    def wall_for(self, vehicle_s: float) -> float:
        """Wall seconds that ``vehicle_s`` of the vehicle's clock take now."""
        return vehicle_s / self._rate if self._rate > 0 else vehicle_s

    def deadline(self, timeout_s: float, wall_floor: bool = True) -> Deadline:
        """A deadline ``timeout_s`` vehicle seconds from now (``wall_floor``: and at least
        MIN_WALL_WAIT_S of wall time, for waits on an answer)."""
        return Deadline(self, timeout_s, wall_floor)

    def sleep(self, vehicle_s: float) -> None:
        """Sleep ``vehicle_s`` of the vehicle's clock."""
        deadline = self.deadline(vehicle_s)
        while not deadline.expired():
            time.sleep(min(0.05, max(0.0005, self.wall_for(deadline.remaining_s()))))


class Deadline:
    """A point on the vehicle's clock (and at least ``MIN_WALL_WAIT_S`` of wall time)."""

    def __init__(self, clock: VehicleClockEstimate, timeout_s: float,
                 wall_floor: bool = True) -> None:
        self.clock = clock
        self.timeout_s = timeout_s
        self.at_s = clock.now_s() + timeout_s
        floor = min(MIN_WALL_WAIT_S, timeout_s) if wall_floor else 0.0
        self._wall_floor = time.monotonic() + floor

    def remaining_s(self) -> float:
        """Vehicle seconds left (0 when expired)."""
        return max(0.0, self.at_s - self.clock.now_s())

    def expired(self) -> bool:
        """Whether the deadline has passed (vehicle clock and the wall floor)."""
        return self.clock.now_s() >= self.at_s and time.monotonic() >= self._wall_floor


@dataclass(frozen=True, slots=True)
class VehicleState:
    """What the vehicle last told us; ``None`` where it has not said yet."""

    time_boot_s: float | None = None
    pose: NedSetpoint | None = None  # position (LOCAL_POSITION_NED) and yaw (ATTITUDE)
    position_time_s: float | None = None
    velocity_m_s: tuple[float, float, float] | None = None  # north, east, down
    armed: bool = False
    custom_mode: int | None = None
    landed: wire.Landed = wire.Landed.UNDEFINED
    battery_percent: float | None = None
    battery_voltage_v: float | None = None
    estimate_ok: bool | None = None  # None: the vehicle sends no estimator status
    estimate_accuracy_m: float | None = None  # the estimator's own 1-sigma, if reported
    heartbeat_s: float | None = None  # vehicle clock at the last vehicle heartbeat

    @property
    def speed_m_s(self) -> float | None:
        """Speed over ground and vertical together, m/s (None: no velocity yet)."""
        if self.velocity_m_s is None:
            return None
        vn, ve, vd = self.velocity_m_s
        return (vn * vn + ve * ve + vd * vd) ** 0.5


_STATE_FIELDS = tuple(f.name for f in fields(VehicleState))
_STATE_NAMES = frozenset(_STATE_FIELDS)


def evolve(state: VehicleState, **changes: object) -> VehicleState:
    """``dataclasses.replace`` of a VehicleState, at half its cost (no per-field checks,
    no keyword ``__init__``): the reader thread makes one per message."""
    if not _STATE_NAMES.issuperset(changes):
        raise TypeError(f"VehicleState has no field {sorted(set(changes) - _STATE_NAMES)}")
    new = object.__new__(VehicleState)
    for name in _STATE_FIELDS:
        object.__setattr__(new, name, changes[name] if name in changes else getattr(state, name))
    return new


@dataclass(frozen=True, slots=True)
class Change:
    """A notable change, for the flight log: ``kind`` is mode, armed, landed or text."""

    kind: str
    time_s: float
    value: object
    severity: int | None = None


class Telemetry:
    """Keeps the bound vehicle's latest state; ``wait_for`` runs on its clock."""

    def __init__(self, link: wire.Wire, autopilot_component: int = wire.AUTOPILOT_COMPONENT_ID,
                 estimate_hysteresis_s: float = 0.0) -> None:
        self.clock = VehicleClockEstimate()
        self.estimate = EstimateFilter(estimate_hysteresis_s)
        self._params: dict[tuple[int, str], wire.ParamValue] = {}
        self._cond = threading.Condition()
        self._state = VehicleState()
        self._changes: collections.deque[Change] = collections.deque(maxlen=1000)
        self.autopilot_component = autopilot_component
        self._heartbeats: dict[tuple[int, int], wire.Heartbeat] = {}
        self._track: list[tuple[float, NedSetpoint]] = []
        self._yaw_rad: float | None = None
        self._heartbeat_wall_s: float | None = None
        self._heard_wall_s: float | None = None
        # silences longer than _GAP_RECORD_S: (wall s when it ended, wall s it lasted)
        self._gaps: collections.deque[tuple[float, float]] = collections.deque(maxlen=32)
        self._unnotified = 0  # events applied since the waiters were last woken
        link.listen(self._on_event)
        link.listen_idle(self._on_idle)

    # ------------------------------------------------------------ updates (reader thread)

    def _on_event(self, event: wire.Event) -> None:
        with self._cond:
            before, noted = self._state, len(self._changes)
            self._apply(event)
            after_gap = False
            if self._heartbeat_wall_s is not None:
                # any message of the bound vehicle proves the link (the wire drops other
                # systems): one lost 1 Hz heartbeat on a lossy link is not a lost link
                now = time.monotonic()
                if self._heard_wall_s is not None:
                    gap = now - self._heard_wall_s
                    if gap * self.clock.rate > _GAP_RECORD_S:
                        self._gaps.append((now, gap))
                        after_gap = True
                self._heard_wall_s = now
            # Waiters look at the state (and at what the other listeners keep): wake them
            # unless this was a repeat that changed nothing (a battery, landed state or
            # estimate report as before, a camera's heartbeat: a third of the messages)
            if after_gap or (not isinstance(event, _SILENT_EVENTS) and (
                    self._state is not before or len(self._changes) != noted
                    or not isinstance(event, _QUIET_EVENTS))):
                # once the burst has been read (the position and attitude of one tick
                # come together), or every _NOTIFY_BURST events of a longer one
                self._unnotified += 1
                if self._unnotified >= _NOTIFY_BURST:
                    self._unnotified = 0
                    self._cond.notify_all()

    def _on_idle(self) -> None:
        """The reader has read everything waiting: wake the waiters if anything changed."""
        with self._cond:
            if self._unnotified:
                self._unnotified = 0
                self._cond.notify_all()

    def _note(self, kind: str, value: object, severity: int | None = None) -> None:
        self._changes.append(Change(kind, self.clock.now_s(), value, severity))

    def _apply(self, event: wire.Event) -> None:
        s = self._state
        if isinstance(event, wire.Heartbeat):
            self._heartbeats[(event.system_id, event.component_id)] = event
            if not event.is_vehicle or event.component_id != self.autopilot_component:
                return
            if s.custom_mode != event.custom_mode:
                self._note("mode", event.custom_mode)
            if s.armed != event.armed:
                self._note("armed", event.armed)
            self._heartbeat_wall_s = time.monotonic()
            self._state = evolve(s, custom_mode=event.custom_mode, armed=event.armed,
                                  heartbeat_s=self.clock.now_s())
        elif isinstance(event, wire.LocalPosition):
            self.clock.sample(event.time_boot_s)
            yaw = self._yaw_rad if self._yaw_rad is not None else 0.0
            pose = NedSetpoint(event.north_m, event.east_m, event.down_m, yaw)
            self._state = evolve(s, time_boot_s=event.time_boot_s, pose=pose,
                                  position_time_s=event.time_boot_s,
                                  velocity_m_s=(event.v_north_m_s, event.v_east_m_s,
                                                event.v_down_m_s))
            if not self._track or event.time_boot_s - self._track[-1][0] >= _TRACK_PERIOD_S:
                self._track.append((event.time_boot_s, pose))
        elif isinstance(event, wire.Attitude):
            self.clock.sample(event.time_boot_s)
            self._yaw_rad = event.yaw_rad
            pose = s.pose
            if pose is not None:
                pose = NedSetpoint(pose.north_m, pose.east_m, pose.down_m, event.yaw_rad)
            self._state = evolve(s, time_boot_s=event.time_boot_s, pose=pose)
        elif isinstance(event, wire.ClockSample):
            self.clock.sample(event.time_boot_s)
            self._state = evolve(s, time_boot_s=event.time_boot_s)
        elif isinstance(event, wire.LandedState):
            if s.landed != event.landed:
                self._note("landed", event.landed.name.lower())
                self._state = evolve(s, landed=event.landed)
        elif isinstance(event, wire.Battery):
            percent = event.percent if event.percent is not None else s.battery_percent
            volts = event.voltage_v if event.voltage_v is not None else s.battery_voltage_v
            if percent != s.battery_percent or volts != s.battery_voltage_v:
                self._state = evolve(s, battery_percent=percent, battery_voltage_v=volts)
        elif isinstance(event, wire.PositionEstimate):
            if event.accuracy_m is not None and event.accuracy_m != s.estimate_accuracy_m:
                s = self._state = evolve(s, estimate_accuracy_m=event.accuracy_m)
            change = self.estimate.offer(event.valid, event.source, self.clock.now_s())
            if change is not None:
                if s.estimate_ok is not None:
                    self._note("estimate", change)
                self._state = evolve(s, estimate_ok=change.valid)
        elif isinstance(event, wire.ParamValue):
            self._params[(event.component_id, event.name)] = event
        elif isinstance(event, wire.StatusText):
            self._note("text", event.text, event.severity)

    # ------------------------------------------------------------ reading

    def state(self) -> VehicleState:
        """The latest snapshot."""
        with self._cond:
            return self._state

    def drain_changes(self) -> list[Change]:
        """Changes since the last call, oldest first."""
        if not self._changes:
            return []  # the usual case, without the lock (a deque's length is atomic)
        with self._cond:
            out = list(self._changes)
            self._changes.clear()
            return out

    def param(self, component_id: int, name: str) -> wire.ParamValue | None:
        """The last PARAM_VALUE of ``name`` from ``component_id`` (None: not heard)."""
        with self._cond:
            return self._params.get((component_id, name))

    def heartbeats(self) -> dict[tuple[int, int], wire.Heartbeat]:
        """The last heartbeat of every (system, component) heard."""
        with self._cond:
            return dict(self._heartbeats)

    def track(self) -> list[tuple[float, NedSetpoint]]:
        """The flown track: (vehicle s, pose), one per ``_TRACK_PERIOD_S``."""
        with self._cond:
            return list(self._track)

    def position_valid(self, state: VehicleState | None = None) -> bool:
        """A fresh local position, and no estimator saying it is bad."""
        s = state or self.state()
        if s.pose is None or s.position_time_s is None:
            return False
        fresh = self.clock.now_s() - s.position_time_s <= _POSITION_FRESH_S
        return fresh and s.estimate_ok is not False

    def heartbeat_age_s(self) -> float | None:
        """Vehicle seconds since the vehicle's last heartbeat (None: never heard)."""
        with self._cond:
            beat = self._heartbeat_wall_s
        # wall time scaled by the clock rate: correct even across the moment the
        # vehicle's clock first became known
        return None if beat is None else (time.monotonic() - beat) * self.clock.rate

    def silence_s(self) -> float | None:
        """Vehicle seconds since anything was heard from the vehicle (None: never heard).

        The link-loss criterion: at the requested stream rates (10 Hz position) a lossy
        link still delivers something every few tenths of a second, while a 1 Hz
        heartbeat alone would call a link lost on a single dropped packet.
        """
        with self._cond:
            heard = self._heard_wall_s
        return None if heard is None else (time.monotonic() - heard) * self.clock.rate

    def silence_wall_s(self) -> float:
        """Wall seconds since anything was heard from the vehicle (0 if never)."""
        with self._cond:
            heard = self._heard_wall_s
        return 0.0 if heard is None else time.monotonic() - heard

    def recent_gap_s(self, within_s: float) -> float:
        """The longest silence (vehicle s) that ended within the last ``within_s``."""
        with self._cond:
            gaps = list(self._gaps)
        rate = self.clock.rate
        now = time.monotonic()
        return max((lasted * rate for ended, lasted in gaps
                    if (now - ended) * rate <= within_s), default=0.0)

    def wait_change(self, timeout_wall_s: float) -> None:
        """Sleep until the state changes (or a message wakes the waiters), at most
        ``timeout_wall_s`` of wall time: for waits before the vehicle's clock is known."""
        with self._cond:
            self._cond.wait(timeout=timeout_wall_s)

    def wait_for(self, predicate: Callable[[VehicleState], bool], timeout_s: float,
                 poll: Callable[[], None] | None = None, wall_floor: bool = True
                 ) -> VehicleState | None:
        """The first state satisfying ``predicate`` within ``timeout_s`` vehicle seconds.

        Returns ``None`` on timeout. ``poll`` (if given) runs between checks, in the
        caller's thread; it may raise to end the wait early. ``wall_floor`` False: a
        pause, not a wait for an answer, so no MIN_WALL_WAIT_S floor (at 100x the floor
        made every 1 s hover last 5 s).
        """
        deadline = self.clock.deadline(timeout_s, wall_floor)
        while True:
            with self._cond:
                state = self._state
                if predicate(state):
                    return state
                if deadline.expired():
                    return None
                left_wall_s = self.clock.wall_for(deadline.remaining_s())
                self._cond.wait(timeout=min(self._poll_wall_s(), max(0.001, left_wall_s)))
            if poll is not None:
                poll()

    def _poll_wall_s(self) -> float:
        """Longest wall time a wait sleeps without a message: WAIT_POLL_S of the vehicle's
        clock, and never more than WAIT_POLL_WALL_S unless the vehicle's clock runs slower
        than the wall's (a message wakes a wait at once in any case)."""
        return max(WAIT_POLL_WALL_S, self.clock.wall_for(WAIT_POLL_S))
