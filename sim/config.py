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
