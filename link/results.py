"""What a flight is asked and what it did: the flight client's public types.

``FlightOptions`` in, ``FlightResult`` out (with its ``CaptureRecord``s and
``MissingCapture``s), ``Outcome`` and ``MissReason`` as enums, as MAVSDK's plugins
give each call a typed result. ``path_digest`` ties a flight log to its path for
``--resume``.
"""

from __future__ import annotations

import enum
import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from mission.frames import CloudPose
from mission.path import MissionPath


class Outcome(enum.Enum):
    """How a flight ended."""

    COMPLETED = "completed"  # every capture confirmed, vehicle landed (or hovering)
    INCOMPLETE = "incomplete"  # flew, but some captures are missing
    REFUSED = "refused"  # the vehicle refused or failed a command or check
    LINK_LOST = "link_lost"  # the vehicle went silent
    INTERRUPTED = "interrupted"  # Ctrl-C


@dataclass(frozen=True, slots=True)
class CaptureRecord:
    """One confirmed image: where it was planned and where the vehicle was."""

    index: int  # position among the path's captures (tour order), from 0
    row: int
    planned: CloudPose
    actual: CloudPose | None
    position_error_m: float | None
    yaw_error_rad: float | None
    time_s: float
    image_index: int
    attempts: int
    speed_m_s: float | None = None  # at the trigger
    accuracy_m: float | None = None  # the estimator's own, at the trigger
    tolerance_m: float | None = None  # the error this capture was allowed
    pitch_commanded_rad: float | None = None  # the gimbal pitch asked for (None: not pointed)
    pitch_measured_rad: float | None = None  # the gimbal's own report at the trigger


class MissReason(enum.Enum):
    """Why a capture is missing (``MissingCapture.detail`` has the numbers)."""

    OUT_OF_TOLERANCE = "out_of_tolerance"  # no moment of the window within its tolerance
    NO_POSITION = "no_position"  # no position from the vehicle during the window
    NOT_CONFIRMED = "not_confirmed"  # the camera failed or never confirmed the image
    GIMBAL_NOT_SETTLED = "gimbal_not_settled"  # the gimbal never reported the planned pitch


@dataclass(frozen=True, slots=True)
class MissingCapture:
    """A capture that could not be taken."""

    index: int
    row: int
    reason: str  # one line for people: the kind and its numbers
    unconfirmed: bool = False  # triggered and acked: the camera may hold the image
    kind: MissReason = MissReason.NOT_CONFIRMED


@dataclass(frozen=True, slots=True)
class FlightResult:
    """What the flight did; the CLI turns it into a summary and an exit code."""

    outcome: Outcome
    message: str
    captures: tuple[CaptureRecord, ...]
    missing: tuple[MissingCapture, ...]
    planned_captures: int
    skipped_captures: int  # already done in an earlier session (--resume)
    track: tuple[CloudPose, ...]
    vehicle_left: str  # "landed", "hovering", "holding", "unknown" or "on the ground"
    autopilot: str
    flight_time_s: float
    max_cross_track_m: float | None = None  # worst distance off a planned segment
    track_holds: int = 0  # holds for being off the track beyond max_cross_track_m


@dataclass(frozen=True, slots=True)
class FlightOptions:
    """How to fly: the link, where to log, which captures are already done."""

    connection: str
    log_dir: Path
    done_rows: frozenset[int] = frozenset()
    signing_key: bytes | None = None
    system_id: int | None = None  # fly only this system (None: the only vehicle heard)
    camera_check: bool = True  # refuse before arming when the vehicle has no camera
    resume: bool = False  # --resume: a vehicle flying on connect is taken over in the air
    session_info: dict = field(default_factory=dict)


def path_digest(path: MissionPath) -> str:
    """sha256 of the path's rows (to match a resumed log to its path)."""
    text = "\n".join(f"{r.x_m:.4f},{r.y_m:.4f},{r.z_m:.4f},{r.yaw_rad:.6f},{r.hold_s:.3f},"
                     f"{int(r.capture)}" for r in path.rows)
    return hashlib.sha256(text.encode()).hexdigest()
