"""Pre-flight validation of a mission path: every problem is a ``Finding`` value.

``check_mission`` never raises on a bad mission and never prints: it returns findings
of severity ``error`` (not fit to fly), ``warning`` (flyable, look at it) or ``info``
(numbers worth knowing: duration, captures). Each finding names the row (0-based index
into ``MissionPath.rows``; the CSV line is the index + 2) where one applies, and gives
the numbers with their units.

Checked: the row count and the start row, finite numbers, yaw range, the camera pitch
against the gimbal's range, segment lengths,
altitude above the take-off point and below ``max_altitude_m``, the geofence (the
planner's flight volume, or the cloud's bounds less the clearance, plus
``geofence_margin_m``), the flight time with take-off, captures, return and landing
against ``battery_budget_s``, the number of captures, hold times, and with a cloud the
clearance at every row and along every segment.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any, Literal

import numpy as np

from mission.clearance import clearance_index, clearance_m, segment_clearance_m
from mission.config import Camera, PlannerParams, VehicleConfig
from mission.frames import Alignment, wrap_pi
from mission.path import MissionPath, PathRow
from mission.trajectory import plan_timing, segment_motion

Severity = Literal["error", "warning", "info"]
SEVERITIES: tuple[Severity, ...] = ("error", "warning", "info")
Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Finding:
    """One result of a check: what, where (row index or None) and the numbers."""

    severity: Severity
    code: str
    row: int | None
    message: str

    def __post_init__(self) -> None:
        if self.severity not in SEVERITIES:
            raise ValueError(f"severity must be one of {SEVERITIES}, got {self.severity!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class CheckLimits:
    """Thresholds of the checks that are judgement, not vehicle limits."""

    duplicate_m: float = 1e-3
    """A segment shorter than this without a turn repeats its row (warning)."""
    long_segment_m: float = 30.0
    """A segment longer than this is worth a second look (warning)."""
    start_tolerance_m: float = 0.05
    """The first row this close to the planner's ``start_m`` is the start."""
    battery_warn_share: float = 0.8
    """Warn when the flight-time estimate uses more than this share of the budget."""
    segment_step_m: float = 0.05
    """Sample spacing along a segment for clearance (the bound is this / 2 pessimistic)."""
    clearance_reach_m: float = 5.0
    """Cloud points farther than this from the path's bounding box are not indexed;
    reported clearances are capped here (it must exceed any clearance_m)."""


@dataclass(frozen=True, slots=True)
class FlightVolume:
    """An axis-aligned box (cloud frame) the vehicle must stay in, and where it came from."""

    min_m: Vec3
    max_m: Vec3
    origin: str


def is_fit_to_fly(findings: Sequence[Finding]) -> bool:
    """True when no finding is an error (warnings and infos allowed)."""
    return not any(f.severity == "error" for f in findings)


def flight_volume(planner: PlannerParams | None,
                  cloud_points: np.ndarray | None) -> FlightVolume | None:
    """The planner's configured flight volume, else the cloud's bounds less the clearance.

    ``cloud_points``: (n, 3) float. None when neither is known.
    """
    if planner is not None and planner.flight_volume_min_m is not None:
        return FlightVolume(planner.flight_volume_min_m, planner.flight_volume_max_m,
                            "planner flight_volume_min_m/max_m")
    if cloud_points is None or len(cloud_points) == 0:
        return None
    shrink = planner.clearance_m if planner is not None else 0.0
    lo = np.min(cloud_points, axis=0) + shrink
    hi = np.max(cloud_points, axis=0) - shrink
    return FlightVolume(tuple(float(v) for v in lo), tuple(float(v) for v in hi),
                        f"cloud bounds less {shrink:.2f} m clearance")


def _finite(row: PathRow) -> bool:
    return all(math.isfinite(v) for v in (row.x_m, row.y_m, row.z_m, row.yaw_rad, row.hold_s))


def _check_rows(path: MissionPath, planner: PlannerParams | None,
                limits: CheckLimits) -> list[Finding]:
    rows = path.rows
    out: list[Finding] = []
    if len(rows) < 2:
        out.append(Finding("error", "rows", None, f"the path has {len(rows)} row(s); it "
                           "needs the start row and at least one more"))
    if rows and rows[0].capture:
        out.append(Finding("error", "start", 0, "the first row is the start (take-off) row "
                           "and must have capture 0"))
    if rows and planner is not None:
        gap = math.dist(rows[0].position_m, planner.start_m)
        if gap > limits.start_tolerance_m:
            out.append(Finding("warning", "start", 0, f"the first row is {gap:.2f} m from "
                               f"the planner's start_m {_fmt(planner.start_m)}"))
    for i, row in enumerate(rows):
        if not _finite(row):
            out.append(Finding("error", "not-finite", i, "a value is NaN or infinite"))
            continue
        if abs(row.yaw_rad) > 2 * math.pi:
            out.append(Finding("error", "yaw", i, f"yaw {row.yaw_rad:.3f} rad is outside "
                               "[-2 pi, 2 pi]: not radians?"))
        elif not -math.pi <= row.yaw_rad < math.pi:
            out.append(Finding("warning", "yaw", i, f"yaw {row.yaw_rad:.3f} rad is outside "
                               f"[-pi, pi) (same as {wrap_pi(row.yaw_rad):.3f} rad)"))
        if row.hold_s < 0:
            out.append(Finding("error", "hold", i, f"hold_s {row.hold_s:g} s is negative"))
    return out


def _fmt(v: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:.2f}" for x in v) + ") m"


def _check_segments(path: MissionPath, limits: CheckLimits) -> list[Finding]:
    out: list[Finding] = []
    rows = path.rows
    for i, (a, b) in enumerate(pairwise(rows)):
        if not (_finite(a) and _finite(b)):
            continue
        length = math.dist(a.position_m, b.position_m)
        turn = abs(wrap_pi(b.yaw_rad - a.yaw_rad))
        if length < limits.duplicate_m and turn < 1e-6:
            out.append(Finding("warning", "segment-zero", i + 1, f"row {i + 1} repeats row "
                               f"{i} ({length * 1000:.2f} mm apart, no turn)"))
        elif length > limits.long_segment_m:
            out.append(Finding("warning", "segment-long", i + 1, f"segment {i} -> {i + 1} "
                               f"is {length:.1f} m long (> {limits.long_segment_m:g} m)"))
    return out


def _alignment(path: MissionPath, vehicle: VehicleConfig) -> Alignment:
    return Alignment.for_path(path.rows[0].position_m, vehicle.takeoff_height_m,
                              vehicle.origin_m, vehicle.heading_rad)


def _check_altitude(path: MissionPath, vehicle: VehicleConfig) -> list[Finding]:
    out: list[Finding] = []
    ground_z = _alignment(path, vehicle).origin_m[2]
    for i, row in enumerate(path.rows):
        if not _finite(row):
            continue
        height = row.z_m - ground_z
        if height <= 0:
            out.append(Finding("error", "altitude", i, f"row is {height:.2f} m above the "
                               f"take-off point (z {ground_z:.2f} m): at or below ground"))
        elif height > vehicle.max_altitude_m:
            out.append(Finding("error", "altitude", i, f"row is {height:.2f} m above the "
                               f"take-off point, over max_altitude_m "
                               f"{vehicle.max_altitude_m:g} m"))
    return out


def _check_geofence(path: MissionPath, vehicle: VehicleConfig,
                    volume: FlightVolume | None) -> list[Finding]:
    if volume is None:
        return [Finding("info", "geofence", None, "no flight volume known (no planner "
                        "flight_volume_* and no cloud): geofence not checked")]
    margin = vehicle.geofence_margin_m
    lo = np.asarray(volume.min_m) - margin
    hi = np.asarray(volume.max_m) + margin
    out: list[Finding] = []
    for i, row in enumerate(path.rows):
        if not _finite(row):
            continue
        p = np.asarray(row.position_m)
        outside = float(np.max(np.maximum(lo - p, p - hi)))
        if outside > 0:
            out.append(Finding("error", "geofence", i, f"row {_fmt(p)} is {outside:.2f} m "
                               f"outside the flight volume {_fmt(volume.min_m)} - "
                               f"{_fmt(volume.max_m)} ({volume.origin}) plus the "
                               f"{margin:g} m margin"))
    if not out:
        out.append(Finding("info", "geofence", None, f"every row inside the flight volume "
                           f"{_fmt(volume.min_m)} - {_fmt(volume.max_m)} ({volume.origin}) "
                           f"plus {margin:g} m"))
    return out


def flight_time_s(path: MissionPath, vehicle: VehicleConfig) -> dict[str, float]:
    """Estimate of the whole flight (s): take-off, path with holds, captures, return, landing.

    Each capture is bounded by ``capture_timeout_s`` (the wait for its confirmation).
    The keys are ``takeoff_s``, ``path_s``, ``captures_s``, ``return_s``, ``landing_s``
    and ``total_s``.
    """
    rows = path.rows
    timing = plan_timing(path, vehicle)
    climb = PathRow(0.0, 0.0, 0.0, 0.0, 0.0, False)
    up = PathRow(0.0, 0.0, vehicle.takeoff_height_m, 0.0, 0.0, False)
    takeoff = segment_motion(climb, up, vehicle).duration_s
    back = segment_motion(rows[-1], rows[0], vehicle).duration_s if rows else 0.0
    landing = takeoff if vehicle.end_action == "land" else 0.0
    captures = len(path.captures) * vehicle.capture_timeout_s
    parts = {"takeoff_s": takeoff, "path_s": timing.duration_s, "captures_s": captures,
             "return_s": back, "landing_s": landing}
    parts["total_s"] = sum(parts.values())
    return parts


def _check_duration(path: MissionPath, vehicle: VehicleConfig,
                    limits: CheckLimits) -> list[Finding]:
    t = flight_time_s(path, vehicle)
    budget = vehicle.battery_budget_s
    share = t["total_s"] / budget
    text = (f"estimated flight {t['total_s']:.1f} s = take-off {t['takeoff_s']:.1f} s + "
            f"path and holds {t['path_s']:.1f} s + captures {t['captures_s']:.1f} s + return "
            f"{t['return_s']:.1f} s + landing {t['landing_s']:.1f} s; "
            f"{100 * share:.0f} % of battery_budget_s {budget:g} s")
    if share > 1:
        return [Finding("error", "battery", None, text)]
    if share > limits.battery_warn_share:
        return [Finding("warning", "battery", None, text)]
    return [Finding("info", "battery", None, text)]


def _check_captures(path: MissionPath, vehicle: VehicleConfig) -> list[Finding]:
    n = len(path.captures)
    if n == 0:
        return [Finding("error", "captures", None, "the path takes no image (no row has "
                        "capture 1)")]
    out = [Finding("info", "captures", None, f"{n} capture(s) in {len(path.rows)} rows")]
    for i in path.captures:
        hold = path.rows[i].hold_s
        if 0 <= hold < vehicle.hold_s:
            out.append(Finding("warning", "hold", i, f"hold_s {hold:g} s is shorter than "
                               f"the vehicle's hold_s {vehicle.hold_s:g} s"))
    return out


_SHOWN_ROWS = 8  # rows named in a tolerance warning, so it stays one line


@dataclass(frozen=True, slots=True)
class HoverRisk:
    """One capture judged against a hover error (``hover_risks``)."""

    row: int
    radius_m: float
    """The largest error within the capture's plan in every direction: its margins'
    ``radius_m`` where path.csv gives them, else its tolerance (a sphere)."""
    use: float
    """The share of the margins (or of the tolerance) the error spends pointing the
    worst way; above 1 the capture is at risk."""
    case: str
    """What sets ``radius_m``, in the margins' terms (``CaptureMargins.tightest``: "up
    0.154 m with depth 0.764 m, 0.151 m in the worst direction", "clearance 0.202 m"),
    or "tolerance 0.150 m"."""


def hover_risks(path: MissionPath, vehicle: VehicleConfig,
                error_m: float) -> list[HoverRisk]:
    """Every capture of ``path`` judged as fly-mission judges it, for a vehicle whose
    position is ``error_m`` off in an unknown direction (check-mission's and
    plan-mission's tolerance warning, plan.json ``hover``).

    A row with per-axis margins is at risk when that error, pointing the worst way,
    spends more than its margins (``CaptureMargins.worst_use``: the exact region
    ``use`` <= 1, whose inscribed ball has the radius ``radius_m``); a row without them
    when the error exceeds its tolerance (path.csv ``tolerance_m``, else the vehicle's
    ``capture_tolerance_m``), the sphere the flight client then judges by. The motion
    during the trigger latency is left out, as the error is a position error.
    """
    out = []
    for i in path.captures:
        row = path.rows[i]
        if row.margins is not None:
            out.append(HoverRisk(i, row.margins.radius_m(), row.margins.worst_use(error_m),
                                 row.margins.tightest()))
            continue
        radius = row.tolerance_m if row.tolerance_m is not None else vehicle.capture_tolerance_m
        out.append(HoverRisk(i, radius, error_m / radius, f"tolerance {radius:.3f} m"))
    return out


def check_tolerances(path: MissionPath, vehicle: VehicleConfig) -> list[Finding]:
    """Captures that an error of the vehicle's ``expected_hover_error_m`` in its worst
    direction puts beyond their margins (``hover_risks``): a vehicle that hovers that
    well will often miss them (fly-mission gives up on a capture beyond its margins)."""
    expected = vehicle.expected_hover_error_m
    tight = [r for r in hover_risks(path, vehicle, expected) if r.use > 1.0]
    if not tight:
        return []
    rows = ", ".join(str(r.row) for r in tight[:_SHOWN_ROWS])
    more = f" and {len(tight) - _SHOWN_ROWS} more" if len(tight) > _SHOWN_ROWS else ""
    worst = max(tight, key=lambda r: r.use)
    return [Finding("warning", "tolerance", None,
                    f"{len(tight)} of {len(path.captures)} captures allow less position error "
                    f"in their worst direction than the vehicle's expected_hover_error_m "
                    f"{expected:.2f} m (rows {rows}{more}; tightest row {worst.row}: "
                    f"{worst.case}, use {worst.use:.2f}): expect them retaken or missing; "
                    "plan-mission keeps each capture's margins at hover_margin_m "
                    "(default: this error) in the worst direction wherever the site allows "
                    "and names the captures at risk in plan.json 'hover'")]


MARGIN_ROUNDING_M = 1e-4
"""path.csv keeps margins and tolerances to 0.1 mm: a difference within it is none."""


def check_margins(path: MissionPath) -> list[Finding]:
    """Per-axis margins (mission/margins.py) that contradict the row: a ``tolerance_m``
    beyond the smallest of the along, up and clearance margins it stands for (the
    planner writes it as that minimum; fly-mission judges by the margins), or margins on
    a via-point, where no photograph uses them."""
    out = []
    for i, row in enumerate(path.rows):
        m = row.margins
        if m is None:
            continue
        if not row.capture:
            out.append(Finding("warning", "margins", i, f"row {i}: margins on a via-point "
                               "(capture 0) are not used"))
            continue
        least = min(m.along_m, m.up_m, m.clear_m)
        if row.tolerance_m is not None and row.tolerance_m > least + MARGIN_ROUNDING_M:
            out.append(Finding("error", "margins", i, (
                f"row {i}: tolerance_m {row.tolerance_m:.4f} m exceeds its margins (along "
                f"{m.along_m:.4f}, up {m.up_m:.4f}, clearance {m.clear_m:.4f} m): the "
                "tolerance is the smallest of them; re-plan or correct the row")))
    return out


def _obstacle_index(path: MissionPath, obstacles: Any, limits: CheckLimits) -> Any:
    """A clearance index; a raw (n, 3) cloud is cropped to the path's surroundings."""
    if not isinstance(obstacles, np.ndarray):
        return obstacles  # already an index or a tree
    positions = np.array([r.position_m for r in path.rows], dtype=float)
    return clearance_index(obstacles, positions.min(axis=0), positions.max(axis=0),
                           reach_m=limits.clearance_reach_m)


def _check_clearance(path: MissionPath, clearance_needed_m: float | None,
                     obstacles: Any, limits: CheckLimits) -> list[Finding]:
    if clearance_needed_m is None:
        return [Finding("warning", "clearance", None, "a cloud was given but no planner "
                        "clearance_m (use a mission config): clearance not checked")]
    if not all(_finite(r) for r in path.rows):
        return []  # already an error; distances from NaN mean nothing
    index = _obstacle_index(path, obstacles, limits)
    positions = np.array([r.position_m for r in path.rows], dtype=float)
    out: list[Finding] = []
    at_rows = clearance_m(index, positions)
    for i in np.flatnonzero(at_rows < clearance_needed_m):
        out.append(Finding("error", "clearance", int(i), f"row is {at_rows[i]:.2f} m from "
                           f"the nearest cloud point (< clearance_m {clearance_needed_m:g} m)"))
    worst = float(at_rows.min())
    if len(positions) >= 2:
        along = segment_clearance_m(index, positions[:-1], positions[1:],
                                    limits.segment_step_m)
        for i in np.flatnonzero(along < clearance_needed_m):
            out.append(Finding("error", "clearance-segment", int(i) + 1,
                               f"segment {i} -> {i + 1} passes within {max(along[i], 0):.2f}"
                               f" m of a cloud point (< clearance_m {clearance_needed_m:g} m)"))
        worst = min(worst, float(along.min()))
    if not out:
        out.append(Finding("info", "clearance", None, f"closest approach at least "
                           f"{worst:.2f} m >= clearance_m {clearance_needed_m:g} m"))
    return out


_PITCH_ROUNDING_RAD = 1e-6
"""path.csv keeps pitch to a microradian: a planned pitch at a gimbal limit may read
back this far beyond it."""


def _check_pitch(path: MissionPath, camera: Camera | None) -> list[Finding]:
    """Every row's camera pitch within the gimbal's range (a level camera: 0)."""
    if camera is None:
        return [Finding("warning", "pitch", path.pitched[0], f"{len(path.pitched)} rows "
                        "pitch the camera; not checked against a gimbal range (give a "
                        "mission config)")] if path.pitched else []
    lo, hi = camera.gimbal_pitch_min_rad, camera.gimbal_pitch_max_rad
    out = []
    for i, row in enumerate(path.rows):
        if not lo - _PITCH_ROUNDING_RAD <= row.pitch_rad <= hi + _PITCH_ROUNDING_RAD:
            key = "gimbal_pitch_max_deg" if row.pitch_rad > hi else "gimbal_pitch_min_deg"
            out.append(Finding("error", "pitch", i, f"pitch {math.degrees(row.pitch_rad):.2f} "
                               f"deg is beyond the camera's {key} = "
                               f"{math.degrees(hi if row.pitch_rad > hi else lo):g}"))
    return out


def check_mission(path: MissionPath, vehicle: VehicleConfig, *,
                  planner: PlannerParams | None = None, cloud_points: Any = None,
                  limits: CheckLimits | None = None,
                  camera: Camera | None = None) -> list[Finding]:
    """Validate ``path`` for ``vehicle``; errors first, then warnings, then infos.

    ``planner`` adds the start position, the flight volume and ``clearance_m``;
    ``camera`` the gimbal's pitch range (without it a pitched path is a warning);
    ``cloud_points`` ((n, 3) float array in the cloud frame, or a tree that
    ``mission.clearance.clearance_m`` accepts) adds clearance checks and, without a
    configured flight volume, the geofence from its bounds.
    """
    limits = limits or CheckLimits()
    findings = _check_rows(path, planner, limits) + _check_pitch(path, camera)
    if path.rows and _finite(path.rows[0]):
        findings += _check_segments(path, limits)
        findings += _check_altitude(path, vehicle)
        points = cloud_points if isinstance(cloud_points, np.ndarray) else None
        findings += _check_geofence(path, vehicle, flight_volume(planner, points))
        findings += _check_captures(path, vehicle)
        findings += check_tolerances(path, vehicle)
        findings += check_margins(path)
        if all(_finite(r) for r in path.rows):
            findings += _check_duration(path, vehicle, limits)
        if cloud_points is not None:
            clearance = planner.clearance_m if planner is not None else None
            findings += _check_clearance(path, clearance, cloud_points, limits)
    return sort_findings(findings)


def sort_findings(findings: Sequence[Finding]) -> list[Finding]:
    """Errors first, then warnings, then infos; by row within each (path-wide first)."""
    order = {s: k for k, s in enumerate(SEVERITIES)}
    return sorted(findings, key=lambda f: (order[f.severity], -1 if f.row is None else f.row))
