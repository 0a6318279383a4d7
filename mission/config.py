"""The one loader that turns the YAML files in ``configs/`` into frozen dataclasses.

Every key is declared once, with its type, range and unit, in the dataclass that holds
it (``field(metadata=...)``). Keys ending in ``_deg`` are the only place degrees exist:
the loader converts them to the ``_rad`` field of the same stem. Unknown, missing,
mistyped and out-of-range keys are a ``ConfigError`` naming the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from mission.errors import ConfigError

Vec3 = tuple[float, float, float]


def _spec(kind: str, *, lo: float | None = None, hi: float | None = None,
          lo_open: bool = False, hi_open: bool = False, yaml_key: str | None = None,
          choices: tuple[str, ...] = (), optional: bool = False, doc: str = "") -> dict:
    return {"kind": kind, "lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open,
            "yaml_key": yaml_key, "choices": choices, "optional": optional, "doc": doc}


def num(doc: str, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
        hi_open: bool = False, default: Any = MISSING, yaml_key: str | None = None,
        optional: bool = False) -> Any:
    """A float field; ``yaml_key`` ending in ``_deg`` is read in degrees and stored in rad."""
    return field(default=default, metadata=_spec("float", lo=lo, hi=hi, lo_open=lo_open,
                                                 hi_open=hi_open, yaml_key=yaml_key,
                                                 optional=optional, doc=doc))


def whole(doc: str, *, lo: int | None = None, hi: int | None = None,
          default: Any = MISSING) -> Any:
    """An integer field."""
    return field(default=default, metadata=_spec("int", lo=lo, hi=hi, doc=doc))


def vec3(doc: str, *, default: Any = MISSING, optional: bool = False) -> Any:
    """Three finite floats, e.g. a position in meters."""
    return field(default=default, metadata=_spec("vec3", optional=optional, doc=doc))


def choice(doc: str, choices: tuple[str, ...], *, default: Any = MISSING) -> Any:
    """One string out of a fixed set."""
    return field(default=default, metadata=_spec("choice", choices=choices, doc=doc))


def text(doc: str, *, default: Any = MISSING, optional: bool = False) -> Any:
    """A free string (a path, a name)."""
    return field(default=default, metadata=_spec("str", optional=optional, doc=doc))


def matrix4(doc: str, *, default: Any = None) -> Any:
    """A 4x4 row-major matrix of finite floats, or null."""
    return field(default=default, metadata=_spec("matrix4", optional=True, doc=doc))


# --------------------------------------------------------------------------- camera


@dataclass(frozen=True, slots=True, kw_only=True)
class Camera:
    """A pinhole camera with a thin-lens depth of field.

    Give ``hfov_deg`` or ``focal_length_m`` in the YAML (the other is derived from the
    sensor width). Depth of field needs the focal length, so the sensor width is always
    required.
    """

    image_width_px: int = whole("image width", lo=1)
    image_height_px: int = whole("image height", lo=1)
    sensor_width_m: float = num("sensor width", lo=0, lo_open=True, hi=0.2)
    hfov_rad: float = num("horizontal field of view", lo=0, hi=math.pi, lo_open=True,
                          hi_open=True, yaml_key="hfov_deg", optional=True, default=None)
    focal_length_m: float = num("focal length", lo=0, lo_open=True, hi=2.0,
                                optional=True, default=None)
    focus_distance_m: float = num("focus distance", lo=0, lo_open=True)
    f_number: float = num("f-number (aperture)", lo=0.5, hi=64)
    circle_of_confusion_m: float = num("acceptable circle of confusion", lo=0, lo_open=True,
                                       hi=1e-3)
    gimbal_pitch_min_rad: float = num("lowest camera pitch the gimbal reaches (positive up, "
                                      "0 horizontal)", lo=-math.pi / 2, hi=math.pi / 2,
                                      yaml_key="gimbal_pitch_min_deg", default=0.0)
    gimbal_pitch_max_rad: float = num("highest camera pitch the gimbal reaches (a fixed "
                                      "camera: min = max = 0)", lo=-math.pi / 2,
                                      hi=math.pi / 2, yaml_key="gimbal_pitch_max_deg",
                                      default=0.0)

    @property
    def pitches(self) -> bool:
        """True when the gimbal can pitch the camera at all (min < max or not level)."""
        return self.gimbal_pitch_min_rad != 0.0 or self.gimbal_pitch_max_rad != 0.0

    @property
    def vfov_rad(self) -> float:
        """Vertical field of view, from the image aspect ratio (square pixels)."""
        half = math.tan(self.hfov_rad / 2) * self.image_height_px / self.image_width_px
        return 2 * math.atan(half)

    @property
    def pixel_pitch_m(self) -> float:
        """Width of one pixel on the sensor."""
        return self.sensor_width_m / self.image_width_px

    def footprint_m(self, distance_m: float) -> tuple[float, float]:
        """Width and height of the area seen square-on at ``distance_m``."""
        return (2 * distance_m * math.tan(self.hfov_rad / 2),
                2 * distance_m * math.tan(self.vfov_rad / 2))

    def gsd_m(self, distance_m: float) -> float:
        """Ground sample distance (m per pixel) square-on at ``distance_m``."""
        return distance_m * self.pixel_pitch_m / self.focal_length_m

    def depth_of_field_m(self) -> tuple[float, float]:
        """Near and far limits of acceptable sharpness (far may be ``inf``)."""
        f, n, c, s = (self.focal_length_m, self.f_number, self.circle_of_confusion_m,
                      self.focus_distance_m)
        hyperfocal = f * f / (n * c) + f
        near = s * (hyperfocal - f) / (hyperfocal + s - 2 * f)
        far = math.inf if s >= hyperfocal else s * (hyperfocal - f) / (hyperfocal - s)
        return near, far


def _finish_camera(cam: Camera, source: str) -> Camera:
    given = (cam.hfov_rad is not None, cam.focal_length_m is not None)
    if given == (True, True) or given == (False, False):
        raise ConfigError(f"{source}: give exactly one of 'hfov_deg' and 'focal_length_m'")
    if cam.gimbal_pitch_min_rad > cam.gimbal_pitch_max_rad:
        raise ConfigError(f"{source}: key 'gimbal_pitch_min_deg': "
                          f"{math.degrees(cam.gimbal_pitch_min_rad):g} is above "
                          f"'gimbal_pitch_max_deg' {math.degrees(cam.gimbal_pitch_max_rad):g}")
    half_width = cam.sensor_width_m / 2
    if cam.hfov_rad is None:
        hfov = 2 * math.atan(half_width / cam.focal_length_m)
        return _replace(cam, hfov_rad=hfov)
    return _replace(cam, focal_length_m=half_width / math.tan(cam.hfov_rad / 2))


# --------------------------------------------------------------------------- planner


@dataclass(frozen=True, slots=True, kw_only=True)
class PlannerParams:
    """What the images must achieve and how the planner searches (chapter 3's P1-P8)."""

    overlap_x: float = num("overlap ratio along the wall (P6)", lo=0, hi=1, hi_open=True)
    overlap_y: float = num("overlap ratio up the wall (P6)", lo=0, hi=1, hi_open=True)
    max_view_angle_rad: float = num("largest angle between the view ray and the plane "
                                    "normal (P2)", lo=0, hi=math.pi / 2, hi_open=True,
                                    yaml_key="max_view_angle_deg")
    max_gsd_m: float = num("coarsest ground sample distance allowed at any point of a "
                           "cell (P3)", lo=0, lo_open=True)
    clearance_m: float = num("smallest distance from any obstacle point (P1, epsilon)",
                             lo=0, lo_open=True)
    desired_distance_m: float = num("working distance to the plane", lo=0, lo_open=True)
    min_distance_m: float = num("closest candidate distance", lo=0, lo_open=True)
    max_distance_m: float = num("farthest candidate distance", lo=0, lo_open=True)
    voxel_size_m: float = num("voxel edge of the occupancy grid", lo=0.01, hi=5)
    start_m: Vec3 = vec3("start/home hover position in the cloud frame")
    ransac_distance_m: float = num("RANSAC inlier distance to the plane", lo=0, lo_open=True)
    min_plane_inliers: int = whole("fewest inliers that make a plane", lo=3)
    flight_volume_min_m: Vec3 | None = vec3("lower corner of the flight volume (null: the "
                                            "cloud's bounds less the clearance)",
                                            optional=True, default=None)
    flight_volume_max_m: Vec3 | None = vec3("upper corner of the flight volume",
                                            optional=True, default=None)
    hover_margin_m: float | None = num("position error every capture must tolerate, in "
                                       "metres: the cell stays this far inside the image "
                                       "(P7) and the pose this far beyond clearance_m (P1) "
                                       "where any candidate allows it (null: the vehicle's "
                                       "expected_hover_error_m; 0: no such requirement)",
                                       lo=0, hi=10, optional=True, default=None)


def _finish_planner(p: PlannerParams, source: str) -> PlannerParams:
    if not p.min_distance_m <= p.desired_distance_m <= p.max_distance_m:
        raise ConfigError(f"{source}: need min_distance_m <= desired_distance_m <= "
                          f"max_distance_m, got {p.min_distance_m}, {p.desired_distance_m}, "
                          f"{p.max_distance_m}")
    lo, hi = p.flight_volume_min_m, p.flight_volume_max_m
    if (lo is None) != (hi is None):
        raise ConfigError(f"{source}: give both flight_volume_min_m and flight_volume_max_m "
                          "or neither")
    if lo is not None and not all(a < b for a, b in zip(lo, hi, strict=True)):
        raise ConfigError(f"{source}: flight_volume_min_m must be below flight_volume_max_m "
                          "on every axis")
    return p


# --------------------------------------------------------------------------- vehicle


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleConfig:
    """Limits, timing, budgets and link timeouts of the vehicle and the flight client."""

    max_speed_h_m_s: float = num("horizontal speed limit", lo=0, lo_open=True, hi=30)
    max_speed_v_m_s: float = num("vertical speed limit", lo=0, lo_open=True, hi=10)
    max_accel_m_s2: float = num("acceleration limit", lo=0, lo_open=True, hi=20)
    max_yaw_rate_rad_s: float = num("yaw rate limit", lo=0, lo_open=True, hi=2 * math.pi)
    hold_s: float = num("hover before each capture, once settled", lo=0, hi=60)
    capture_timeout_s: float = num("wait for a capture confirmation", lo=0, lo_open=True,
                                   hi=30)
    capture_retries: int = whole("extra capture attempts at the same pose", lo=0, hi=10)
    on_missing_capture: str = choice("after the retries: continue the mission or abort it",
                                     ("continue", "abort"))
    settle_position_m: float = num("position error under which the vehicle is settled",
                                   lo=0, lo_open=True, hi=2)
    settle_speed_m_s: float = num("speed under which the vehicle is settled", lo=0,
                                  lo_open=True, hi=2)
    settle_yaw_rad: float = num("yaw error under which the vehicle is settled", lo=0,
                                lo_open=True, hi=math.pi, yaml_key="settle_yaw_deg")
    setpoint_rate_hz: float = num("offboard setpoint stream rate", lo=5, hi=50)
    hold_setpoint_rate_hz: float = num("setpoint rate while the target is fixed (hover, "
                                       "capture): PX4 leaves OFFBOARD when none comes "
                                       "for COM_OF_LOSS_T (1 s)", lo=2, lo_open=True, hi=50,
                                       default=10.0)
    takeoff_height_m: float = num("height of the path's first row above the take-off "
                                  "point", lo=0, lo_open=True, hi=50)
    end_action: str = choice("after the last row: land at the start or hover there",
                             ("land", "hover"))
    battery_budget_s: float = num("flight time the battery allows, reserve excluded",
                                  lo=0, lo_open=True)
    battery_min_percent: float = num("return and land when the battery falls to this",
                                     lo=0, hi=100)
    max_altitude_m: float = num("highest allowed height above the take-off point", lo=0,
                                lo_open=True)
    geofence_margin_m: float = num("how far outside the flight volume the vehicle may "
                                   "stray", lo=0)
    heartbeat_timeout_s: float = num("vehicle silent this long means link lost", lo=0.1,
                                     hi=60)
    link_loss_abort_s: float = num("link lost this long: the vehicle's own failsafe has "
                                   "landed it, stop trying", lo=0.1, hi=600)
    command_timeout_s: float = num("wait for a COMMAND_ACK before resending", lo=0.05, hi=10)
    command_retries: int = whole("resends of an unacknowledged command", lo=0, hi=20)
    connect_timeout_s: float = num("wait for the first vehicle heartbeat", lo=0.1, hi=600)
    arm_timeout_s: float = num("keep retrying arming (position estimate not ready) this "
                               "long", lo=0.1, hi=600)
    origin_m: Vec3 | None = vec3("cloud-frame point of the vehicle's local NED origin (null: "
                                 "below the path's first row by takeoff_height_m)",
                                 optional=True, default=None)
    heading_rad: float = num("angle from the cloud's +x axis to local east, "
                             "counter-clockwise", lo=-2 * math.pi, hi=2 * math.pi,
                             yaml_key="heading_deg", default=0.0)
    home_lat_deg: float = num("latitude of the take-off point (simulator, logs)", lo=-90,
                              hi=90)
    home_lon_deg: float = num("longitude of the take-off point", lo=-180, hi=180)
    home_alt_m: float = num("altitude (MSL) of the take-off point", lo=-500, hi=9000)
    # capture policy, tracking and second chances (issue 9; docs/flying.md explains them)
    capture_window_s: float = num("after the hover of hold_s, look this long for the best "
                                  "moment to take a photograph", lo=0, hi=120, default=16.0)
    capture_tolerance_m: float = num("position error a photograph may have when path.csv "
                                     "gives no tolerance_m", lo=0, lo_open=True, hi=10,
                                     default=0.35)
    capture_latency_s: float = num("trigger to exposure: the speed times this is added to "
                                   "the measured error", lo=0, hi=5, default=0.15)
    expected_hover_error_m: float = num("typical size of this vehicle's position error in "
                                        "hover, in any direction (PX4 SIH about 0.2 m); "
                                        "captures whose margins an error this size in its "
                                        "worst direction exceeds are warned about", lo=0,
                                        hi=10, default=0.2)
    capture_passes: int = whole("revisits of the missing captures before returning home",
                                lo=0, hi=5, default=1)
    revisit_window_s: float = num("capture window of a revisit (second chance): the flight "
                                  "back is the expensive part, waiting there is cheap",
                                  lo=0, hi=600, default=24.0)
    setpoint_feed_forward: str = choice("what the setpoints carry besides position and yaw",
                                        ("none", "velocity", "acceleration"),
                                        default="acceleration")
    max_accel_v_m_s2: float | None = num("vertical part of the acceleration at most this "
                                         "(null: max_accel_m_s2 alone)", lo=0,
                                         lo_open=True, hi=20, optional=True, default=0.5)
    max_jerk_m_s3: float | None = num("jerk limit of the setpoint motion (null: none, "
                                      "the trapezoid); below the autopilot's own shaping "
                                      "limit (ArduPilot PSC_JERK_XY/Z 5 m/s3)", lo=0,
                                      lo_open=True, hi=100, optional=True, default=2.0)
    guided_timeout_s: float | None = num("ArduPilot: GUID_TIMEOUT set before arming when "
                                         "the setpoints carry feed-forward (it flies on "
                                         "with the last velocity and acceleration that "
                                         "long); null: left as it is", lo=0.1, hi=5,
                                         optional=True, default=0.25)
    max_cross_track_m: float = num("hold and report when the vehicle is farther than this "
                                   "off the planned segment (a share of the plan's "
                                   "clearance)", lo=0, lo_open=True, hi=50, default=0.45)
    estimate_hysteresis_s: float = num("a position-estimate change counts once it has "
                                       "lasted this long", lo=0, hi=30, default=1.0)
    # gimbal pointing (issue 10; docs/flying.md, "Pointing the gimbal")
    gimbal_pitch_tolerance_rad: float = num("a capture is taken once the gimbal's measured "
                                            "pitch is within this of the planned one",
                                            lo=0, lo_open=True, hi=math.radians(30),
                                            yaml_key="gimbal_pitch_tolerance_deg",
                                            default=math.radians(2.0))
    gimbal_settle_timeout_s: float = num("wait this long at a capture for the gimbal to "
                                         "reach the planned pitch (else the capture is "
                                         "missing and gets a second chance)", lo=0,
                                         lo_open=True, hi=60, default=5.0)


# --------------------------------------------------------------------------- mission


@dataclass(frozen=True, slots=True, kw_only=True)
class OrientedBox:
    """The area of interest: an axis-aligned box in its own frame, turned by yaw about z."""

    min_m: Vec3 = vec3("lower corner in the box frame (the box turns about its centre)")
    max_m: Vec3 = vec3("upper corner in the box frame")
    yaw_rad: float = num("rotation about z, counter-clockwise", lo=-2 * math.pi,
                         hi=2 * math.pi, yaml_key="yaw_deg", default=0.0)


@dataclass(frozen=True, slots=True, kw_only=True)
class CloudSource:
    """Where the site's point cloud is and how to bring it to the planner's z-up frame."""

    path: str = text("cloud file (PLY, PCD, XYZ, PTS; LAS/LAZ with laspy), relative to "
                     "this config")
    up_axis: str = choice("which of the file's axes points up", ("+x", "-x", "+y", "-y",
                                                                 "+z", "-z"), default="+z")
    transform: tuple | None = matrix4("4x4 row-major transform applied before anything "
                                      "else (overrides up_axis)")
    demo_scene_seed: int | None = field(default=None, metadata=_spec(
        "int", lo=0, optional=True, doc="generate the demo scene here if the file is absent"))
    demo_scene: str = choice("which demo scene demo_scene_seed generates",
                             ("church", "facade"), default="church")
    max_points: int = whole("the memory budget: a cloud with more points is refused before "
                            "it is read (plan-mission peaks near 100 MB + 60 B per point: "
                            "25 M points stay under 2 GB)", lo=1, default=25_000_000)


@dataclass(frozen=True, slots=True, kw_only=True)
class Georeference:
    """Where the cloud is on the Earth: its CRS, or an explicit origin (docs/frames.md).

    Give ``crs`` (an EPSG code such as ``EPSG:32633`` or ``EPSG:4978``; pyproj does the
    maths) with ``crs_origin``, or ``origin_lat_deg``/``origin_lon_deg``/``origin_alt_m``
    with ``x_bearing_deg``. Either way the planner works in a local metric z-up frame.
    """

    crs: str | None = text("the cloud file's coordinate reference system (EPSG:NNNN, a "
                           "projected or geocentric CRS in metres)", optional=True,
                           default=None)
    crs_origin: Vec3 | None = vec3("the point, in the CRS's own coordinates (m), that becomes "
                                   "the local ENU frame's (0, 0, 0)", optional=True,
                                   default=None)
    origin_lat_deg: float | None = num("WGS-84 latitude of the cloud frame's (0, 0, 0)",
                                       lo=-90, hi=90, optional=True, default=None)
    origin_lon_deg: float | None = num("WGS-84 longitude of the cloud frame's (0, 0, 0)",
                                       lo=-180, hi=180, optional=True, default=None)
    origin_alt_m: float | None = num("altitude of the cloud frame's (0, 0, 0), in "
                                     "altitude_datum", lo=-500, hi=9000, optional=True,
                                     default=None)
    x_bearing_rad: float | None = num("compass bearing of the cloud's +x axis, clockwise "
                                      "from true north (90: +x is east)", lo=-2 * math.pi,
                                      hi=2 * math.pi, yaml_key="x_bearing_deg",
                                      optional=True, default=None)
    altitude_datum: str = choice("what altitudes are measured from: mean sea level (amsl) "
                                 "or the WGS-84 ellipsoid", ("amsl", "ellipsoid"),
                                 default="amsl")


def _finish_georef(g: Georeference, source: str) -> Georeference:
    explicit = (g.origin_lat_deg, g.origin_lon_deg, g.origin_alt_m, g.x_bearing_rad)
    if g.crs is not None:
        if any(v is not None for v in explicit):
            raise ConfigError(f"{source}: give either 'crs' (with 'crs_origin') or the "
                              "explicit origin keys, not both")
        if g.crs_origin is None:
            raise ConfigError(f"{source}: missing key 'crs_origin' (the CRS point that "
                              "becomes the local frame's origin)")
        return g
    if g.crs_origin is not None:
        raise ConfigError(f"{source}: 'crs_origin' needs 'crs'")
    names = ("origin_lat_deg", "origin_lon_deg", "origin_alt_m", "x_bearing_deg")
    for name, value in zip(names, explicit, strict=True):
        if value is None:
            raise ConfigError(f"{source}: missing key '{name}' (or give 'crs' and "
                              "'crs_origin')")
    return g


@dataclass(frozen=True, slots=True)
class MissionConfig:
    """A whole mission: camera, requirements, vehicle, cloud and area of interest."""

    camera: Camera
    planner: PlannerParams
    vehicle: VehicleConfig
    cloud: CloudSource
    box: OrientedBox
    source: Path
    cloud_path: Path
    georef: Georeference | None = None


# --------------------------------------------------------------------------- loading


def _replace(obj: Any, **changes: Any) -> Any:
    values = {f.name: getattr(obj, f.name) for f in fields(obj)}
    values.update(changes)
    return type(obj)(**values)


def _read_yaml(path: Path) -> dict:
    path = Path(path)
    try:
        raw = path.read_text(encoding="utf-8")
    except OSError as error:
        raise ConfigError(f"{path}: cannot read: {error.strerror or error}") from None
    try:
        data = yaml.safe_load(raw)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        problem = getattr(error, "problem", None) or "invalid YAML"
        raise ConfigError(f"{path}:{where} {problem}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of keys, got {type(data).__name__}")
    return data


# YAML ints are unbounded; beyond this they cannot become a float (OverflowError).
_LARGEST_NUMBER = 1e300


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_finite_number(value: Any) -> bool:
    return _is_number(value) and abs(value) < _LARGEST_NUMBER and math.isfinite(value)


def _convert(value: Any, spec: dict, where: str, is_deg: bool) -> Any:
    kind = spec["kind"]
    if value is None:
        if spec["optional"]:
            return None
        raise ConfigError(f"{where}: must not be null")
    if kind in ("float", "int"):
        if kind == "int" and not (isinstance(value, int) and not isinstance(value, bool)):
            raise ConfigError(f"{where}: expected a whole number, got {value!r}")
        if not _is_number(value):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if isinstance(value, int) and abs(value) >= _LARGEST_NUMBER:
            raise ConfigError(f"{where}: number too large ({len(str(abs(value)))} digits)")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: must be finite, got {value!r}")
        converted = math.radians(value) if is_deg else value
        lo, hi = spec["lo"], spec["hi"]
        below = lo is not None and (converted <= lo if spec["lo_open"] else converted < lo)
        above = hi is not None and (converted >= hi if spec["hi_open"] else converted > hi)
        if below or above:
            scale = math.degrees if is_deg else (lambda x: x)
            lo_txt = "-inf" if lo is None else f"{scale(lo):g}"
            hi_txt = "inf" if hi is None else f"{scale(hi):g}"
            left = "(" if spec["lo_open"] or lo is None else "["
            right = ")" if spec["hi_open"] or hi is None else "]"
            raise ConfigError(f"{where}: {value!r} is out of range {left}{lo_txt}, "
                              f"{hi_txt}{right}")
        return float(converted) if kind == "float" else int(converted)
    if kind == "vec3":
        if (not isinstance(value, list) or len(value) != 3
                or not all(_is_finite_number(v) for v in value)):
            raise ConfigError(f"{where}: expected a list of three finite numbers, "
                              f"got {value!r}")
        return tuple(float(v) for v in value)
    if kind == "matrix4":
        rows = value if isinstance(value, list) else []
        if (len(rows) != 4 or not all(isinstance(r, list) and len(r) == 4 for r in rows)
                or not all(_is_finite_number(v) for r in rows for v in r)):
            raise ConfigError(f"{where}: expected 4 rows of 4 finite numbers")
        return tuple(tuple(float(v) for v in r) for r in rows)
    if kind == "choice":
        if value not in spec["choices"]:
            raise ConfigError(f"{where}: expected one of {', '.join(spec['choices'])}, "
                              f"got {value!r}")
        return value
    if kind == "str":
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{where}: expected a non-empty string, got {value!r}")
        return value
    raise TypeError(f"unknown field kind {kind}")


def build(cls: type, data: dict, source: str) -> Any:
    """Validate ``data`` against ``cls``'s declared fields; ``source`` names it in errors."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping of keys, got {type(data).__name__}")
    values: dict[str, Any] = {}
    known: set[str] = set()
    for f in fields(cls):
        spec = f.metadata
        if not spec:
            continue
        key = spec["yaml_key"] or f.name
        known.add(key)
        where = f"{source}: key '{key}'"
        if key in data:
            # Only a ``_deg`` key stored in a differently named (``_rad``) field is
            # converted; a field that is itself ``_deg`` (latitude) keeps degrees.
            is_deg = key.endswith("_deg") and key != f.name
            values[f.name] = _convert(data[key], spec, where, is_deg)
        elif f.default is MISSING:
            raise ConfigError(f"{source}: missing key '{key}' ({spec['doc']})")
    unknown = sorted(str(k) for k in data if k not in known)
    if unknown:
        raise ConfigError(f"{source}: unknown key {unknown[0]!r} (known: "
                          f"{', '.join(sorted(known))})")
    return cls(**values)


def load_camera(path: Path) -> Camera:
    """Read ``camera.yaml``."""
    return _finish_camera(build(Camera, _read_yaml(path), str(path)), str(path))


def load_planner_params(path: Path) -> PlannerParams:
    """Read ``planner.yaml``."""
    return _finish_planner(build(PlannerParams, _read_yaml(path), str(path)), str(path))


def load_vehicle(path: Path) -> VehicleConfig:
    """Read ``vehicle.yaml``."""
    return _finish_vehicle(build(VehicleConfig, _read_yaml(path), str(path)), str(path))


GUIDED_TIMEOUT_MIN_PERIODS = 4
"""GUID_TIMEOUT must be at least this many setpoint periods: the gap two setpoints lost
in a row leave (three periods), and one more for the link's jitter."""


def _finish_vehicle(v: VehicleConfig, source: str) -> VehicleConfig:
    """Cross-key rules. ArduPilot's GUIDED stops carrying a moving target along (its
    velocity and acceleration set to zero) once GUID_TIMEOUT passes without a setpoint:
    a timeout of a period or two would make every lost setpoint of a lossy link a stop
    (at 30 % loss, two in a row start at one setpoint in eleven)."""
    if v.setpoint_feed_forward != "none" and v.guided_timeout_s is not None:
        least_s = GUIDED_TIMEOUT_MIN_PERIODS / v.setpoint_rate_hz
        if v.guided_timeout_s < least_s - 1e-9:
            raise ConfigError(
                f"{source}: key 'guided_timeout_s': {v.guided_timeout_s:g} s is under "
                f"{GUIDED_TIMEOUT_MIN_PERIODS} periods of setpoint_rate_hz "
                f"{v.setpoint_rate_hz:g} ({least_s:.3g} s): ArduPilot would stop between "
                "setpoints whenever two are lost; raise guided_timeout_s or "
                "setpoint_rate_hz, or set setpoint_feed_forward: none")
    return v


_MISSION_KEYS = ("camera", "planner", "vehicle", "cloud", "box")
_OPTIONAL_MISSION_KEYS = ("georef",)


def load_mission_config(path: Path) -> MissionConfig:
    """Read a mission file such as ``configs/demo.yaml`` and the files it names.

    ``camera``, ``planner`` and ``vehicle`` are paths relative to the mission file;
    ``cloud``, ``box`` and the optional ``georef`` are inline mappings.
    """
    path = Path(path)
    data = _read_yaml(path)
    source = str(path)
    for key in data:
        if key not in _MISSION_KEYS + _OPTIONAL_MISSION_KEYS:
            raise ConfigError(f"{source}: unknown key {str(key)!r} (known: "
                              f"{', '.join(_MISSION_KEYS + _OPTIONAL_MISSION_KEYS)})")
    for key in _MISSION_KEYS:
        if key not in data:
            raise ConfigError(f"{source}: missing key '{key}'")
    parts = {}
    for key in ("camera", "planner", "vehicle"):
        if not isinstance(data[key], str) or not data[key]:
            raise ConfigError(f"{source}: key '{key}': expected a file path, "
                              f"got {data[key]!r}")
        parts[key] = (path.parent / data[key])
    cloud = build(CloudSource, data["cloud"], f"{source}: cloud")
    box = build(OrientedBox, data["box"], f"{source}: box")
    if not all(a < b for a, b in zip(box.min_m, box.max_m, strict=True)):
        raise ConfigError(f"{source}: box: min_m must be below max_m on every axis (the box "
                          "is empty)")
    georef = None
    if data.get("georef") is not None:
        georef = _finish_georef(build(Georeference, data["georef"], f"{source}: georef"),
                                f"{source}: georef")
    return MissionConfig(
        camera=load_camera(parts["camera"]),
        planner=load_planner_params(parts["planner"]),
        vehicle=load_vehicle(parts["vehicle"]),
        cloud=cloud,
        box=box,
        source=path,
        cloud_path=(path.parent / cloud.path),
        georef=georef,
    )


def load_vehicle_or_mission_config(path: Path) -> VehicleConfig | MissionConfig:
    """Read a ``vehicle.yaml`` or, when the file names a vehicle file, a whole mission."""
    path = Path(path)
    data = _read_yaml(path)
    if "vehicle" in data and isinstance(data.get("vehicle"), str):
        return load_mission_config(path)
    return _finish_vehicle(build(VehicleConfig, data, str(path)), str(path))


def load_vehicle_or_mission(path: Path) -> VehicleConfig:
    """Accept either a ``vehicle.yaml`` or a mission file that names one."""
    loaded = load_vehicle_or_mission_config(path)
    return loaded.vehicle if isinstance(loaded, MissionConfig) else loaded
