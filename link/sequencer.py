"""The offboard mission sequencer: climb, fly the rows, capture, second chances, recover,
come back.

The setpoint moves along each segment (``mission.trajectory``, with feed-forward as
configured), the cross-track error is tracked (``link.tracking``) and the next segment
waits for the arrival; at a capture row ``link.capture_step`` takes the photograph.
Then the captures still missing get second chances, back along the path's own rows. A
lost link is waited out and control taken back where the vehicle is (``recover_link``).
At the end: back to the start, then land (or hover there: ``end_action``).
"""

from __future__ import annotations

import enum
import math

from link import wire
from link.actions import PRESTREAM_S, Actions
from link.capture_step import CaptureStep, row_pose
from link.commands import CommandDenied, LinkTimeout
from link.offboard import motion_setpoints
from link.results import MissingCapture, Outcome
from link.session import Abort, LinkLost, LowBattery, Session, ned_distance_m
from link.telemetry import VehicleState
from link.tracking import SegmentTrack, SegmentWatch, cross_track_m
from mission.frames import Alignment, CloudPose, NedSetpoint, wrap_pi
from mission.path import MissionPath, PathRow
from mission.trajectory import segment_motion

RECOVER_FRESH_S = 2.5
"""After an outage, wait up to this for a fresh heartbeat (1 Hz) and position."""
TRACK_RECOVER_S = 10.0
"""Off the track beyond max_cross_track_m: hold at most this long for it to come back."""
ARRIVE_TIMEOUT_S = 5.0
"""After a motion ends, wait at most this for the vehicle to arrive before going on."""
TRACK_BACK_SHARE = 2.0 / 3.0
"""...and back within this share of max_cross_track_m (below it: no hold-resume chatter)."""
AT_START_M = 1e-3
"""Closer than this (m, and rad of yaw) to the first row: no return leg is flown."""


def via(pose: CloudPose) -> PathRow:
    """A pose as a path row to move through (no hold, no capture)."""
    return PathRow(pose.x_m, pose.y_m, pose.z_m, pose.yaw_rad, 0.0, False)


def first_pass(capture_rows: tuple[int, ...], done_rows: frozenset[int]
               ) -> tuple[list[int], list[int]]:
    """The rows of the first pass (from row 0 to the last capture still to take; all of
    them, and just row 0 when none is left) and the captures it takes."""
    todo = [r for r in capture_rows if r not in done_rows]
    last_needed = todo[-1] if todo else 0
    return list(range(last_needed + 1)), todo


def revisit(missing: list[MissingCapture], here: int) -> list[int]:
    """The rows of one second-chance pass from row ``here``: along the path's own rows to
    the farthest retakeable miss (the first one if it lies behind, else the last);
    empty when none is left. An unconfirmed capture is not retaken (the camera may
    hold that image: a retake could double it)."""
    rows = sorted({m.row for m in missing if not m.unconfirmed})
    if not rows:
        return []
    far = rows[0] if rows[0] <= here else rows[-1]
    step = -1 if far <= here else 1
    return list(range(here, far + step, step))


def nearest_segment(points: list[tuple[float, float, float]],
                    here: tuple[float, float, float]) -> tuple[int, float]:
    """(a, distance): the path segment ``a``-``a+1`` nearest ``here`` and how far it is;
    a one-row path is its own segment (0, distance to the row)."""
    if len(points) == 1:
        return 0, math.dist(points[0], here)
    return min(((a, cross_track_m(here, points[a], points[a + 1]))
                for a in range(len(points) - 1)), key=lambda item: (item[1], item[0]))


def join_order(segment: int, todo: list[int], rows: int) -> list[int]:
    """The rows to fly after taking a vehicle over near segment ``segment``-``segment+1``:
    from the segment's end on to the last capture to do ahead, then back along the rows
    to the first one behind; from its start backwards when none is ahead. Consecutive
    rows only, so every leg after the join is one the planner proved clear; with nothing
    to do, just the nearer end (the flight then returns and lands)."""
    ahead = [r for r in todo if r > segment]
    behind = [r for r in todo if r <= segment]
    if not ahead:
        stop = min(behind) if behind else segment
        return list(range(segment, stop - 1, -1))
    far = max(ahead)
    order = list(range(min(segment + 1, rows - 1), far + 1))
    if behind:
        order += list(range(far - 1, min(behind) - 1, -1))
    return order


class AfterOutage(enum.Enum):
    """What the vehicle did while the link was down, judged from fresh telemetry."""

    LANDED = "landed"  # disarmed, on the ground, or no position: its failsafe landed it
    LANDING = "landing"  # its failsafe is landing it: not interfering
    FLYING = "flying"  # still in the air: take control again


def after_outage(state: VehicleState) -> AfterOutage:
    """Judge the vehicle's state once the link is back (see ``AfterOutage``)."""
    if not state.armed or state.landed is wire.Landed.ON_GROUND or state.pose is None:
        return AfterOutage.LANDED
    if state.landed is wire.Landed.LANDING:
        return AfterOutage.LANDING
    return AfterOutage.FLYING


class Sequencer:
    """Flies ``path`` in the control mode with setpoints, on one session."""

    def __init__(self, session: Session, actions: Actions, path: MissionPath,
                 alignment: Alignment, step: CaptureStep) -> None:
        self.session = session
        self.actions = actions
        self.path = path
        self.alignment = alignment
        self.step = step
        self.reached_row = 0
        # what the setpoints carry (position-only when ArduPilot's GUID_TIMEOUT was not set)
        self.feed_forward = session.vehicle.setpoint_feed_forward
        self.segments: list[SegmentTrack] = []
        self.track_holds = 0
        self.joined: tuple[int, NedSetpoint] | None = None  # (segment, pose) of a take-over
        self.hands_off = False  # refused to take the vehicle over: leave it to its own mode

    # ------------------------------------------------------------------ take-off

    def take_off(self) -> None:
        """Arm and leave the ground (``Actions.take_off``), climb to the first row."""
        s = self.session
        self._guard_feed_forward()
        ground = self.actions.ground_pose()
        first = self.path.rows[0]
        first_ned = self.alignment.to_ned(row_pose(first))
        s.reporter.update(phase="take-off")
        start = self.actions.take_off(ground, first_ned.down_m)
        if s.flavour.stream_before_control:
            ground_cloud = self.alignment.to_cloud(ground)
            above = CloudPose(ground_cloud.x_m, ground_cloud.y_m, first.z_m,
                              ground_cloud.yaw_rad)
            legs = [(via(ground_cloud), via(above)), (via(above), first)]
        else:
            legs = [(via(self.alignment.to_cloud(start)), first)]
        for a, b in legs:
            while True:
                try:
                    self.move(a, b)
                    break
                except LinkLost:  # as on the rows: control back where it is, on up the leg
                    a = self.recover_link(0)
        s.check_battery = True
        s.log.event("takeoff_done", time_s=s.clock.now_s())

    def _guard_feed_forward(self) -> None:
        """ArduPilot: feed-forward setpoints only with GUID_TIMEOUT set and read back (see
        ``_set_guided_timeout``); else position-only setpoints for the whole flight, which
        a stall cannot carry away. Before the first setpoint: at take-off, and at a
        take-over in the air (the earlier session may have fallen back, or left the
        parameter alone)."""
        s = self.session
        v = s.vehicle
        if (s.flavour.name == "ardupilot" and self.feed_forward != "none"
                and v.guided_timeout_s is not None
                and not self._set_guided_timeout(v.guided_timeout_s)):
            self.feed_forward = "none"  # a held position target is safe without it
            s.stream.set_feed_forward("none")
            s.log.event("feed_forward_off", reason="GUID_TIMEOUT not set")
            s.note(f"could not set GUID_TIMEOUT to {v.guided_timeout_s:g} s: flying with "
                   "position-only setpoints (a stalled link would let feed-forward fly "
                   "on for the vehicle's timeout)", 4)

    def _set_guided_timeout(self, timeout_s: float) -> bool:
        """ArduPilot extrapolates a position + velocity + acceleration target with its own
        velocity and acceleration until GUID_TIMEOUT (3 s by default) passes without a new
        one: a client stalled for 3 s took ArduPilot SITL 3.6 m off the path (0.07 m with
        0.25 s; position-only targets are held, 0.19 m). Set it before arming, read back;
        False when the vehicle did not take it."""
        s = self.session
        component = s.telemetry.autopilot_component
        for _ in range(s.vehicle.command_retries + 1):
            s.link.send_param_set(component, "GUID_TIMEOUT", timeout_s, False)
            s.pause(s.vehicle.command_timeout_s)
            got = s.telemetry.param(component, "GUID_TIMEOUT")
            if got is not None and math.isclose(got.value(False), timeout_s, abs_tol=1e-3):
                s.log.event("param_set", name="GUID_TIMEOUT", value=timeout_s)
                return True
        return False

    def take_over(self) -> None:
        """``--resume`` with the vehicle armed and flying (the client died in the air): no
        arming, no take-off. Both autopilots hold at factory settings (PX4: Hold after
        COM_OF_LOSS_T; ArduPilot: GUIDED keeps its last target), usually on the planned
        path. The vehicle is taken over only within ``max_cross_track_m`` of a segment of
        the path (waiting up to TRACK_RECOVER_S for a hover that wanders): the straight
        join to that segment's end then stays inside the same tube around a proven-clear
        segment that the client accepts in normal flight (distance to a segment is
        convex). Farther off, it is left holding in its own mode with one line."""
        s = self.session
        v = s.vehicle
        rows = [self.alignment.to_ned(row_pose(r)) for r in self.path.rows]
        points = [(p.north_m, p.east_m, p.down_m) for p in rows]

        def near(st: VehicleState) -> bool:
            return st.pose is not None and nearest_segment(
                points, (st.pose.north_m, st.pose.east_m, st.pose.down_m)
            )[1] <= v.max_cross_track_m
        s.reporter.update(phase="take-over")
        if after_outage(s.telemetry.state()) is AfterOutage.LANDING:
            self.hands_off = True  # its failsafe is bringing it down: not interfering
            s.vehicle_left = "landing (its failsafe)"
            raise Abort(Outcome.REFUSED, "the vehicle's failsafe is landing it: not taking it "
                                         "over; --resume again once it has landed")
        state = s.wait(near, TRACK_RECOVER_S)
        if state is None:
            state = s.telemetry.state()
            self.hands_off = True
            s.vehicle_left = "in the air, in its own hold mode (not taken over)"
            if state.pose is None:
                raise Abort(Outcome.REFUSED, "the vehicle is flying but reports no position: "
                                             "not taking it over; land it by its own means")
            off = nearest_segment(points, (state.pose.north_m, state.pose.east_m,
                                           state.pose.down_m))[1]
            raise Abort(Outcome.REFUSED,
                        f"the vehicle is flying {off:.2f} m from the planned path (more than "
                        f"max_cross_track_m = {v.max_cross_track_m:g} m): not taking it over;"
                        " bring it back near the path or land it, then --resume")
        pose = state.pose
        segment, off = nearest_segment(points, (pose.north_m, pose.east_m, pose.down_m))
        s.note(f"the vehicle is flying, {off:.2f} m from the path near row {segment}: "
               "taking it over in the air", 5)
        self._guard_feed_forward()  # it holds in its own mode meanwhile
        s.stream.hold(pose)
        s.stream.start()
        if not s.flavour.in_mode(state.custom_mode, s.flavour.control_mode):
            s.pause(PRESTREAM_S)
            self.actions.set_mode(s.flavour.control_mode)
        s.airborne = True
        s.in_control = True
        s.check_battery = True
        s.flight_start_s = s.clock.now_s()
        self.joined = (segment, pose)
        s.log.event("taken_over", segment=segment, off_path_m=round(off, 4),
                    mode=s.flavour.mode_name(state.custom_mode), time_s=s.clock.now_s())

    # ------------------------------------------------------------------ moving

    def move(self, a: PathRow, b: PathRow, row: int | None = None) -> None:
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
        s = self.session
        v = s.vehicle
        a_ned, b_ned = self.alignment.to_ned(row_pose(a)), self.alignment.to_ned(row_pose(b))
        track = SegmentTrack(-1 if row is None else row,
                             (a_ned.north_m, a_ned.east_m, a_ned.down_m),
                             (b_ned.north_m, b_ned.east_m, b_ned.down_m))
        arrive_m = max(v.settle_position_m, v.expected_hover_error_m)
        start_row = a
        while True:
            motion = segment_motion(start_row, b, v)
            start = s.stream.follow(motion_setpoints(motion, self.alignment,
                                                      self.feed_forward))
            watch = SegmentWatch(track, start + motion.duration_s,
                                 None if row is None else v.max_cross_track_m, arrive_m)
            seen: list[float | None] = [None]

            def done(st: VehicleState, watch: SegmentWatch = watch, seen: list = seen
                     ) -> bool:
                fresh = st.pose is not None and st.position_time_s != seen[0]
                seen[0] = st.position_time_s
                p = st.pose
                return watch.offer((p.north_m, p.east_m, p.down_m) if fresh else None,
                                   s.clock.now_s())

            s.wait(done, motion.duration_s + ARRIVE_TIMEOUT_S)
            if not watch.off_track:
                break
            start_row = self._hold_for_track(track)
        if not watch.arrived:
            s.log.event("arrival_late", row=track.row, arrive_m=arrive_m,
                        time_s=s.clock.now_s())
        if row is None:
            return
        self.segments.append(track)
        s.log.event("segment", row=track.row, samples=track.samples,
                    max_cross_track_m=round(track.max_m, 4),
                    mean_cross_track_m=round(track.mean_m, 4), time_s=s.clock.now_s())

    def _hold_for_track(self, track: SegmentTrack) -> PathRow:
        """Off the track by more than max_cross_track_m: stop the setpoint, wait for the
        vehicle to come back within TRACK_BACK_SHARE of it, report; returns where to go
        on from."""
        s = self.session
        v = s.vehicle
        here = s.stream.current()
        s.stream.hold(here)
        off = track.max_m
        s.log.event("track_hold", row=track.row, cross_track_m=round(off, 4),
                    limit_m=v.max_cross_track_m, time_s=s.clock.now_s())
        s.note(f"{off:.2f} m off the planned segment to row {track.row} (limit "
               f"{v.max_cross_track_m:g} m): holding until back on the line", 4)

        def back(st: VehicleState) -> bool:
            return st.pose is not None and cross_track_m(
                (st.pose.north_m, st.pose.east_m, st.pose.down_m), track.a, track.b
            ) <= v.max_cross_track_m * TRACK_BACK_SHARE
        self.track_holds += 1
        if s.wait(back, TRACK_RECOVER_S) is None:
            # holding on the line is all a hold can do: a vehicle whose hover wanders
            # this much (PX4 SIH: 0.46 m peaks) is no safer standing than going on
            s.log.event("track_hold_timeout", row=track.row, waited_s=TRACK_RECOVER_S,
                        time_s=s.clock.now_s())
            s.note(f"still off the segment to row {track.row} after "
                   f"{TRACK_RECOVER_S:g} s of holding: going on along the line", 4)
        return via(self.alignment.to_cloud(here))

    # ------------------------------------------------------------------ the rows

    def fly_rows(self) -> None:
        """The first pass over the rows, then the second chances."""
        order, todo = first_pass(self.step.capture_rows, self.session.options.done_rows)
        start = None
        if self.joined is not None:  # taken over in the air: on from where it is
            segment, pose = self.joined
            order = join_order(segment, todo, len(self.path.rows))
            start = via(self.alignment.to_cloud(pose))
        self.session.reporter.update(phase="mission", waypoints=len(self.path.rows),
                                     captures_total=len(todo), captures_done=0)
        self._fly(order, set(todo), start)
        self._second_chances()

    def _fly(self, order: list[int], captures: set[int], start: PathRow | None = None
             ) -> None:
        """Fly the rows ``order`` (consecutive indices, either way: every segment is one
        the planner proved clear), capturing at the rows in ``captures``; a lost link
        is recovered and the flight goes on where it was. ``start``: where the vehicle
        is when that is not the first row (a take-over in the air)."""
        s = self.session
        rows = self.path.rows
        resume_from: PathRow | None = start
        n = 0
        while n < len(order):
            i = order[n]
            try:
                previous = rows[order[n - 1]] if n > 0 else None
                if previous is not None or resume_from is not None:
                    s.reporter.update(waypoint=i + 1)
                    if i in captures:
                        self.step.point_ahead(i)  # the gimbal turns while the vehicle flies
                    self.move(resume_from or previous, rows[i], row=i)
                    resume_from = None
                self.reached_row = i
                s.log.event("waypoint", row=i, time_s=s.clock.now_s())
                if i in captures:
                    self.step.capture_at(i)
                    s.reporter.update(captures_done=len(self.step.captures))
                n += 1
            except LinkLost:
                resume_from = self.recover_link(i)

    def _second_chances(self) -> None:
        """Before going home, revisit the captures still missing, ``capture_passes``
        times: back along the path's own rows (no unplanned segment) to the farthest
        one, photographing each on the way. The flight is the expensive part. A capture
        whose trigger was acked but never confirmed is not retaken (the camera may hold
        that image; one image per capture, docs/reliability.md)."""
        s = self.session
        here = self.reached_row
        for attempt in range(s.vehicle.capture_passes):
            order = revisit(self.step.missing, here)
            if not order:
                return
            missing = sorted({m.row for m in self.step.missing if not m.unconfirmed})
            s.note(f"second chance {attempt + 1}: revisiting {len(missing)} missing "
                   f"capture{'s' if len(missing) > 1 else ''}", 5)
            s.log.event("revisit", attempt=attempt + 1, rows=missing, time_s=s.clock.now_s())
            self._fly(order, set(missing))
            here = order[-1]

    def recover_link(self, row_index: int) -> PathRow:
        """Wait for the vehicle to come back, take control again, return where it is.

        The vehicle meanwhile follows its own failsafe (PX4: Hold after COM_OF_LOSS_T,
        ArduPilot: holds the GUIDED target, then its GCS failsafe). After
        ``link_loss_abort_s`` without a heartbeat we stop trying: by then the vehicle's
        failsafe has landed it.
        """
        s = self.session
        v = s.vehicle
        s.in_control = False
        lost_at = s.clock.now_s()
        s.log.event("link_lost", row=row_index, time_s=lost_at)
        s.note(f"link lost near row {row_index}: nothing from the vehicle for "
               f"{v.heartbeat_timeout_s:g} s; still trying", 3)
        s.reporter.update(phase="link lost")
        back = s.telemetry.wait_for(
            lambda _s: (s.telemetry.silence_s() or 0.0) < v.heartbeat_timeout_s / 2,
            v.link_loss_abort_s, poll=s.drain_changes)
        if back is None:
            s.vehicle_left = "unknown (its failsafe lands it)"
            raise Abort(Outcome.LINK_LOST,
                        f"link lost for more than link_loss_abort_s = {v.link_loss_abort_s:g} s"
                        "; the vehicle's own failsafe has landed it (or is landing it)")
        s.log.event("link_restored", time_s=s.clock.now_s(),
                    outage_s=round(s.clock.now_s() - lost_at, 3))
        # fresh telemetry after the outage before judging the vehicle's state
        since = s.clock.now_s()
        state = s.telemetry.wait_for(
            lambda st: (st.position_time_s is not None and st.position_time_s >= since
                        and st.heartbeat_s is not None and st.heartbeat_s >= since),
            max(v.heartbeat_timeout_s, RECOVER_FRESH_S), poll=s.drain_changes
        ) or s.telemetry.state()
        verdict = after_outage(state)
        if verdict is AfterOutage.LANDED:
            s.airborne = state.armed
            s.vehicle_left = "landed (its failsafe)" if not state.armed else "on the ground"
            raise Abort(Outcome.LINK_LOST, "link restored, but the vehicle's failsafe has "
                                           "already landed it")
        if verdict is AfterOutage.LANDING:
            raise Abort(Outcome.LINK_LOST, "link restored while the vehicle's failsafe is "
                                           "landing it; not interfering")
        s.note("link restored: taking control again", 5)
        s.stream.hold(state.pose)
        if not s.stream.running:
            s.stream.start()
        if not s.flavour.in_mode(state.custom_mode, s.flavour.control_mode):
            s.pause(PRESTREAM_S)
            self.actions.set_mode(s.flavour.control_mode)
            # its failsafe may have landed it meanwhile (a refused mode is retried with
            # backoff for seconds): a landed, disarmed vehicle is not flown on
            state = s.telemetry.state()
            if after_outage(state) is not AfterOutage.FLYING:
                s.airborne = state.armed
                s.vehicle_left = "landed (its failsafe)" if not state.armed else "landing"
                raise Abort(Outcome.LINK_LOST, "link restored, but the vehicle's failsafe "
                                               "landed it while control was taken back")
        s.in_control = True
        s.log.event("control_regained", row=row_index, time_s=s.clock.now_s())
        s.reporter.update(phase="mission")
        return via(self.alignment.to_cloud(state.pose))

    # ------------------------------------------------------------------ ending

    def _return_to_start(self) -> None:
        s = self.session
        here = s.stream.current()
        first = self.path.rows[0]
        if here is None:
            return
        here_cloud = self.alignment.to_cloud(here)
        if ned_distance_m(here, self.alignment.to_ned(row_pose(first))) > AT_START_M or \
                abs(wrap_pi(here_cloud.yaw_rad - first.yaw_rad)) > AT_START_M:
            s.reporter.update(phase="return")
            self.move(via(here_cloud), first)

    def finish(self) -> None:
        """Back to the start, then land there (or hover: ``end_action``)."""
        s = self.session
        self._return_to_start()
        if s.vehicle.end_action == "hover":
            self.actions.set_mode_quietly(s.flavour.hold_mode)
            s.vehicle_left = "hovering"
            s.log.event("hovering", time_s=s.clock.now_s())
            return
        self.actions.land_persistently()

    def return_and_land(self) -> None:
        """Low battery: stop capturing, come back to the start, land."""
        s = self.session
        s.check_battery = False
        s.note("battery low: returning to the start and landing", 3)
        s.log.event("low_battery", time_s=s.clock.now_s())
        try:
            self._return_to_start()
            self.actions.land_persistently()
        except (CommandDenied, LinkTimeout, Abort, LinkLost, LowBattery) as error:
            s.log.event("return_failed", reason=str(error))
            self.actions.safe_stop(hold_first=False)
