"""The few vehicle.yaml keys the simulator needs, read without importing mission/.

The project's vehicle.yaml also holds client-only keys (timeouts, budgets): they are
ignored here on purpose so one file configures both sides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import yaml


class SimConfigError(ValueError):
    """Bad simulator configuration; str() is the whole one-line message."""


@dataclass(frozen=True, slots=True)
class VehicleLimits:
    """Kinematic limits of the simulated multicopter (SI units)."""

    max_speed_h_m_s: float = 1.5
    max_speed_v_m_s: float = 0.8
    max_accel_m_s2: float = 1.0
    max_yaw_rate_rad_s: float = 0.785


@dataclass(frozen=True, slots=True)
class Realism:
    """How the vehicle departs from an ideal one, as its flavour's real SITL does.

    Sizes are standard deviations per horizontal axis (sim/estimate.py); `response` is the
    position controller's second-order (natural frequency rad/s, damping ratio), None the
    ideal 0.15 s first-order lag; `vertical_response` the vertical axis's own (natural
    frequency, damping ratio, approach gain 1/s), None as the horizontal ones;
    `gps_early_s`: ArduPilot's SYS_STATUS calls GPS healthy this long before
    EKF_STATUS_REPORT has a position."""

    hover_wander_m: float = 0.0
    estimate_error_m: float = 0.0
    position_noise_m: float = 0.0
    response: tuple[float, float] | None = None
    gps_early_s: float = 0.0
    vertical_response: tuple[float, float, float] | None = None


IDEAL = Realism()
"""`sim-vehicle --ideal`: still hover, exact estimate, 0.15 s lag, sources agree."""

REALISM = {
    "px4": Realism(0.22, 0.2, 0.02, (1.2, 0.45)),
    "ardupilot": Realism(0.005, 0.005, 0.002, (2.0, 0.55), gps_early_s=3.0,
                         vertical_response=(3.0, 0.5, 4.0)),
}
"""sim-vehicle's defaults, from the real SITLs (benchmarks/measure_sitl.py; docs/simulator.md,
"Real autopilots vs the stub"). PX4 SIH in hold: estimate std 0.14-0.43 m per axis, truth
0.2-0.7 m, estimate 0.21-0.29 m rms off the truth, step overshoot 8-12 %, ramp lag 1.4 s.
ArduPilot SITL: a few mm in hover, overshoot 5 %, ramp lag 1.2 s; for position-only
setpoints vertically apart from that (so a climbing segment leaves its line: 0.18 m on
sitl_path.csv's first climb), a 1 m step up rising in 1.1 s (10-90 %) with 6 % overshoot,
settled in 1.8 s, a 0.5 m/s climb 0.71 s behind: the stub's vertical (3.0 rad/s, 0.5,
approach gain 4 /s) gives 1.1 s, 7 %, 1.6 s, 0.69 s (2026-12-22). Its SYS_STATUS calls GPS
healthy 31 s before the EKF has a position (armable at 41 s): the stub keeps that
disagreement within its own 5 s boot (`--estimate-delay 41 --gps-early 31` for the real
lengths)."""


@dataclass(frozen=True, slots=True)
class Home:
    """Take-off point: origin of LOCAL_NED and HOME_POSITION."""

    lat_deg: float = 49.5938
    lon_deg: float = 17.2509
    alt_m: float = 219.0


_LIMIT_KEYS = ("max_speed_h_m_s", "max_speed_v_m_s", "max_accel_m_s2", "max_yaw_rate_rad_s")
_HOME_KEYS = {"home_lat_deg": "lat_deg", "home_lon_deg": "lon_deg", "home_alt_m": "alt_m"}


def _number(path: Path, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise SimConfigError(f"{path}: {key} must be a finite number, got {value!r}")
    return float(value)


def load_config(path: Path) -> tuple[VehicleLimits, Home]:
    """Read limits and home from vehicle.yaml; missing keys keep their defaults."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SimConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise SimConfigError(f"{path}: not valid YAML: {str(exc).splitlines()[0]}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise SimConfigError(f"{path}: expected a mapping of keys, got {type(data).__name__}")
    limits: dict[str, float] = {}
    for key in _LIMIT_KEYS:
        if key in data:
            value = _number(path, key, data[key])
            if value <= 0:
                raise SimConfigError(f"{path}: {key} must be > 0, got {value}")
            limits[key] = value
    home: dict[str, float] = {}
    for key, field in _HOME_KEYS.items():
        if key in data:
            home[field] = _number(path, key, data[key])
    if not -90.0 <= home.get("lat_deg", 0.0) <= 90.0:
        raise SimConfigError(f"{path}: home_lat_deg must be within -90..90")
    if not -180.0 <= home.get("lon_deg", 0.0) <= 180.0:
        raise SimConfigError(f"{path}: home_lon_deg must be within -180..180")
    return VehicleLimits(**limits), Home(**home)
