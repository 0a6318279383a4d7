"""One capture of the offboard sequencer: hover, pick the moment, trigger, confirm, log.

At a capture row the setpoint holds the planned pose for ``hold_s``, then the capture
window (``link.capture_policy``) picks the best moment: the smallest measured error and
speed within the row's tolerance (or its per-axis margins: the error's components in the
planned camera's axes, ``mission.frames.view_offset``, each against its own). The camera
is triggered there and its confirmation awaited (``link.camera``). The capture is logged
with the pose the vehicle reported at the chosen moment, carried on to the shot's time
(``pose_at_shot``), or recorded missing with a ``Miss``: a ``MissReason`` and the numbers
its one line for people is made from (no failure reason is a free string here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from link.camera import Confirmation
from link.capture_policy import CapturePolicy, Chooser, Sample, Verdict, capture_tolerance_m
from link.gimbal import Pointing
from link.results import CaptureRecord, MissingCapture, MissReason, Outcome
from link.session import Abort, Session, ned_distance_m
from link.telemetry import VehicleState
from mission.frames import Alignment, CloudPose, NedSetpoint, ViewOffset, view_offset, wrap_pi
from mission.path import MissionPath, PathRow

CAPTURE_WAIT_MARGIN_S = 2.0
"""The capture window's wait ends this long after the window (no position at all)."""


def pose_dict(pose: CloudPose | None) -> dict | None:
    """A pose for the flight log, rounded (0.1 mm, 10 microradians)."""
    if pose is None:
        return None
    return {"x_m": round(pose.x_m, 4), "y_m": round(pose.y_m, 4), "z_m": round(pose.z_m, 4),
            "yaw_rad": round(pose.yaw_rad, 5)}


SHOT_EXTRAPOLATION_MAX_S = 1.0
"""Longest span (vehicle s) a reported pose is carried on to the shot's time; further
from every report, the confirmation is not of this moment's shot and the pose is kept."""


def pose_at_shot(chosen: VehicleState, latest: VehicleState,
                 shot_time_s: float | None) -> NedSetpoint:
    """The vehicle's pose when the camera took the photograph.

    Of the two reports at hand, the one at the chosen moment and the latest when the
    confirmation came, the one nearer the shot's time, carried on to it at its own
    velocity. The trigger's round trip lies between the moment chosen and the shot:
    0.04 vehicle s at 20x on a quiet host, 0.1-0.5 s on a loaded one, and at the 3-6 cm/s
    of a vehicle still settling into its hover the chosen moment's pose was then up to
    12 mm (3 px at 3.8 mm/px) from the photograph's; the mosaic, placed by these poses,
    moved with it. The chosen moment's pose as it is without a shot time (CAMERA_FEEDBACK,
    an image known by the camera's count).
    """
    assert chosen.pose is not None
    if shot_time_s is None or not math.isfinite(shot_time_s):
        return chosen.pose
    reports = [r for r in (chosen, latest) if r.pose is not None and r.position_time_s
               is not None and r.velocity_m_s is not None
               and abs(shot_time_s - r.position_time_s) <= SHOT_EXTRAPOLATION_MAX_S]
    if not reports:
        return chosen.pose
    near = min(reports, key=lambda r: abs(shot_time_s - r.position_time_s))  # type: ignore[operator]
    assert near.pose is not None and near.position_time_s is not None
    assert near.velocity_m_s is not None
    dt_s = shot_time_s - near.position_time_s
    vn, ve, vd = near.velocity_m_s
    p = near.pose
    return NedSetpoint(p.north_m + vn * dt_s, p.east_m + ve * dt_s, p.down_m + vd * dt_s,
                       p.yaw_rad)


def row_pose(row: PathRow) -> CloudPose:
    """The planned pose of a path row, in the cloud frame."""
    return CloudPose(row.x_m, row.y_m, row.z_m, row.yaw_rad)


@dataclass(frozen=True, slots=True)
class Miss:
    """Why one capture is missing: the reason and the numbers its text is made from."""

    kind: MissReason
    window_s: float = 0.0  # the capture window, s
    tolerance_m: float = 0.0  # the position error it allowed
    max_yaw_rad: float = 0.0  # the yaw error it allowed
    best_m: float = math.inf  # the best score seen in the window
    best_use: float | None = None  # the least share of the margins seen (per-axis rows)
    camera: str = ""  # NOT_CONFIRMED: what the camera's attempts ended with
    unconfirmed: bool = False  # NOT_CONFIRMED: triggered and acked, the image may exist
    sequence: int | None = None  # unconfirmed: the trigger's number the image would carry
    pitch_rad: float = 0.0  # GIMBAL_NOT_SETTLED: the planned pitch
    measured_rad: float | None = None  # GIMBAL_NOT_SETTLED: the gimbal's last report
    pitch_tolerance_rad: float = 0.0  # GIMBAL_NOT_SETTLED: the pitch error it allowed

    def text(self) -> str:
        """One line for people, derived from ``kind`` and the numbers."""
        if self.kind is MissReason.NO_POSITION:
            return f"no position from the vehicle during the {self.window_s:g} s window"
        if self.kind is MissReason.OUT_OF_TOLERANCE:
            use = ("" if self.best_use is None else
                   f", {100 * self.best_use:.0f} % of its per-axis margins")
            return (f"never within the tolerance of {self.tolerance_m:.2f} m (yaw within "
                    f"{math.degrees(self.max_yaw_rad):.1f} deg) during the "
                    f"{self.window_s:g} s window; best {self.best_m:.2f} m{use}")
        if self.kind is MissReason.GIMBAL_NOT_SETTLED:
            where = ("no gimbal attitude report" if self.measured_rad is None else
                     f"gimbal at {math.degrees(self.measured_rad):.1f} deg")
            return (f"{where}, not within {math.degrees(self.pitch_tolerance_rad):.1f} deg of the "
                    f"planned pitch {math.degrees(self.pitch_rad):.1f} deg within "
                    f"{self.window_s:g} s")
        return self.camera


def window_miss(chooser: Chooser) -> Miss:
    """The miss of a window that offered no moment to take: no position, or none in
    tolerance (with the best score seen)."""
    policy = chooser.policy
    if chooser.samples == 0:
        return Miss(MissReason.NO_POSITION, window_s=policy.window_s)
    return Miss(MissReason.OUT_OF_TOLERANCE, window_s=policy.window_s,
                tolerance_m=policy.tolerance_m, max_yaw_rad=policy.max_yaw_rad,
                best_m=chooser.lowest_m,
                best_use=None if policy.margins is None else chooser.lowest_use)


@dataclass(frozen=True, slots=True)
class View:
    """The planned camera a capture's offsets are measured in: its pose, its pitch
    and the alignment that brings the vehicle's estimate into the cloud frame."""

    planned: CloudPose
    pitch_rad: float
    alignment: Alignment

    def offset(self, pose: NedSetpoint) -> ViewOffset:
        """Where the vehicle's ``pose`` is, seen from the planned camera."""
        return view_offset(self.planned, self.alignment.to_cloud(pose), self.pitch_rad)


def sample_of(target: NedSetpoint, s: VehicleState, view: View | None = None
              ) -> Sample | None:
    """What the capture policy judges from one state (None: no position or speed yet);
    with ``view`` also the offset in the planned camera's axes."""
    if s.pose is None or s.position_time_s is None or s.speed_m_s is None:
        return None
    return Sample(time_s=s.position_time_s, error_m=ned_distance_m(s.pose, target),
                  speed_m_s=s.speed_m_s,
                  yaw_error_rad=abs(wrap_pi(s.pose.yaw_rad - target.yaw_rad)),
                  accuracy_m=s.estimate_accuracy_m,
                  offset=None if view is None else view.offset(s.pose))


def offset_fields(sample: Sample, policy: CapturePolicy) -> dict:
    """The per-axis part of a capture record: the offset in the planned camera's axes
    and the share of the margins it spent (nothing when the row has no margins)."""
    if policy.margins is None or sample.offset is None:
        return {}
    o = sample.offset
    return {"offset_right_m": round(o.right_m, 4), "offset_up_m": round(o.up_m, 4),
            "offset_forward_m": round(o.forward_m, 4),
            "margin_use": round(policy.use(sample), 4),
            "margins_m": [round(v, 4) for v in policy.margins.values()]}


def pitch_fields(pointing: Pointing | None, measured_rad: float | None) -> dict:
    """The gimbal's part of a capture record: commanded and measured pitch (at the
    trigger), their difference, the settle wait (nothing when no gimbal was pointed)."""
    if pointing is None:
        return {}
    error = None if measured_rad is None else abs(measured_rad - pointing.commanded_rad)
    return {"pitch_commanded_rad": round(pointing.commanded_rad, 5),
            "pitch_measured_rad": None if measured_rad is None else round(measured_rad, 5),
            "pitch_error_rad": None if error is None else round(error, 5),
            "gimbal_waited_s": round(pointing.waited_s, 3),
            "gimbal_commands": pointing.commands}


def pose_errors(planned: CloudPose, actual: CloudPose) -> tuple[float, float]:
    """Position (m) and absolute yaw (rad, wrapped) error of a capture."""
    pos_err = math.dist((planned.x_m, planned.y_m, planned.z_m),
                        (actual.x_m, actual.y_m, actual.z_m))
    return pos_err, abs(wrap_pi(actual.yaw_rad - planned.yaw_rad))


class CaptureStep:
    """Takes the captures of one path; its ``captures`` and ``missing`` are the tally."""

    def __init__(self, session: Session, path: MissionPath, alignment: Alignment,
                 captures: list[CaptureRecord], missing: list[MissingCapture]) -> None:
        self.session = session
        self.path = path
        self.alignment = alignment
        self.capture_rows = path.captures
        self.captures = captures
        self.missing = missing

    def policy(self, row: PathRow, revisit: bool = False) -> CapturePolicy:
        """The capture policy of a row: its own tolerance (and margins), else the
        vehicle's; a revisit (second chance) gets the longer ``revisit_window_s``."""
        v = self.session.vehicle
        return CapturePolicy(ideal_error_m=v.settle_position_m,
                             tolerance_m=capture_tolerance_m(row.tolerance_m,
                                                             v.capture_tolerance_m),
                             latency_s=v.capture_latency_s, max_yaw_rad=v.settle_yaw_rad,
                             window_s=v.revisit_window_s if revisit else v.capture_window_s,
                             margins=row.margins)

    def _choose_moment(self, target: NedSetpoint, policy: CapturePolicy, view: View | None
                       ) -> tuple[VehicleState | None, Chooser]:
        """Wait for the best moment of the window (link/capture_policy.py); returns the
        state to trigger at (None: none came within the tolerance)."""
        chooser = Chooser(policy, self.session.clock.now_s())
        seen: list[float | None] = [None]
        chosen: list[VehicleState | None] = [None]

        def decide(s: VehicleState) -> bool:
            sample = sample_of(target, s, view)
            if sample is None or sample.time_s == seen[0]:
                return False
            seen[0] = sample.time_s
            verdict = chooser.offer(sample)
            if verdict is Verdict.TAKE:
                chosen[0] = s
            return verdict is not Verdict.WAIT

        self.session.wait(decide, policy.window_s + CAPTURE_WAIT_MARGIN_S)
        return chosen[0], chooser

    def capture_at(self, row_index: int) -> None:
        """Hover at the row, photograph it at the best moment, log it (or its miss)."""
        s = self.session
        row = self.path.rows[row_index]
        revisit = any(m.row == row_index for m in self.missing)  # a second chance
        self.missing[:] = [m for m in self.missing if m.row != row_index]
        k = self.capture_rows.index(row_index)
        target = self.alignment.to_ned(row_pose(row))
        s.stream.hold(target)
        s.camera.prefetch_count(k)  # answered while the vehicle holds
        s.pause(row.hold_s if row.hold_s > 0 else s.vehicle.hold_s)
        pointing = self.settle_gimbal(row)
        if pointing is not None and not pointing.settled:
            self.record_missing(k, row_index, Miss(
                MissReason.GIMBAL_NOT_SETTLED, window_s=s.vehicle.gimbal_settle_timeout_s,
                pitch_tolerance_rad=s.vehicle.gimbal_pitch_tolerance_rad,
                pitch_rad=row.pitch_rad,
                measured_rad=pointing.measured_rad))
            return
        policy = self.policy(row, revisit)
        # offsets in the camera's axes only where there are margins to judge them by
        view = (None if row.margins is None
                else View(row_pose(row), row.pitch_rad, self.alignment))
        state, chooser = self._choose_moment(target, policy, view)
        if state is None:
            self.record_missing(k, row_index, window_miss(chooser))
            return
        sample = sample_of(target, state, view)
        # a link loss inside raises LinkLost; the retry at this row continues the same
        # capture (same sequence number, the image asked for by index first)
        measured = None if s.gimbal is None else s.gimbal.measured_rad()
        result = s.camera.capture(k, poll=s.poll)
        if not isinstance(result, Confirmation):
            s.poll()  # a link lost meanwhile: retried at this row once it is back
            s.camera.abandon()
            self.record_missing(k, row_index, Miss(MissReason.NOT_CONFIRMED,
                                                   camera=result.reason,
                                                   unconfirmed=result.unconfirmed,
                                                   sequence=result.sequence))
            return
        planned = row_pose(row)
        actual = self.alignment.to_cloud(pose_at_shot(state, s.telemetry.state(),
                                                      result.shot_time_s))
        pos_err, yaw_err = pose_errors(planned, actual)
        record = CaptureRecord(index=k, row=row_index, planned=planned, actual=actual,
                               position_error_m=pos_err, yaw_error_rad=yaw_err,
                               time_s=state.position_time_s or s.clock.now_s(),
                               image_index=result.image_index, attempts=result.attempts,
                               speed_m_s=sample.speed_m_s, accuracy_m=sample.accuracy_m,
                               tolerance_m=policy.tolerance_m,
                               pitch_commanded_rad=None if pointing is None else row.pitch_rad,
                               pitch_measured_rad=measured)
        self.captures.append(record)
        s.log.event("capture", index=k, row=row_index, image_index=result.image_index,
                    planned=pose_dict(planned), actual=pose_dict(actual),
                    position_error_m=round(pos_err, 4), yaw_error_rad=round(yaw_err, 5),
                    speed_m_s=round(sample.speed_m_s, 4),
                    score_m=round(policy.score_m(sample), 4),
                    accuracy_m=None if sample.accuracy_m is None else round(
                        sample.accuracy_m, 4),
                    tolerance_m=round(policy.tolerance_m, 4), window_s=policy.window_s,
                    waited_s=round(sample.time_s - chooser.start_s, 3),
                    time_s=round(record.time_s, 3), confirmed_s=round(result.time_s, 3),
                    attempts=result.attempts, confirmation=result.source,
                    sequence=result.sequence, **offset_fields(sample, policy),
                    **pitch_fields(pointing, measured))

    def point_ahead(self, row_index: int) -> None:
        """Command the gimbal to the capture row's pitch now, while the vehicle flies
        there (no wait: ``settle_gimbal`` confirms it at the row)."""
        gimbal = self.session.gimbal
        if gimbal is not None:
            gimbal.point_nowait(self.path.rows[row_index].pitch_rad)

    def settle_gimbal(self, row: PathRow) -> Pointing | None:
        """Wait for the gimbal to report the row's pitch (None: no gimbal in use)."""
        s = self.session
        if s.gimbal is None:
            return None
        return s.gimbal.settle(row.pitch_rad, s.vehicle.gimbal_pitch_tolerance_rad,
                               s.vehicle.gimbal_settle_timeout_s, poll=s.poll)

    def record_missing(self, k: int, row_index: int, miss: Miss) -> None:
        """Log a missing capture; on_missing_capture abort ends the mission here."""
        s = self.session
        reason = miss.text()
        self.missing.append(MissingCapture(k, row_index, reason, miss.unconfirmed, miss.kind))
        s.log.event("capture_missing", index=k, row=row_index, kind=miss.kind.value,
                    reason=reason, unconfirmed=miss.unconfirmed, time_s=s.clock.now_s(),
                    **({} if miss.sequence is None else {"sequence": miss.sequence}))
        s.note(f"capture {k + 1} (row {row_index}) missing: {reason}", 4)
        if s.vehicle.on_missing_capture == "abort":
            raise Abort(Outcome.INCOMPLETE, f"capture {k + 1} (row {row_index}) missing "
                                            f"({reason}); on_missing_capture is abort")

    def log_unsettled(self) -> None:
        """A capture cut short (abort, Ctrl-C, low battery) after its trigger went out."""
        camera = self.session.camera
        unsettled = camera.unsettled() if camera is not None else None
        if unsettled is None:
            return
        k, sequence = unsettled
        row = self.capture_rows[k]
        self.session.log.event("capture_unconfirmed", index=k, row=row, sequence=sequence,
                               reason="triggered, but the flight ended before a "
                                      "confirmation; the camera may hold this image")
