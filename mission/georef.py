"""Where the cloud frame is on the Earth: cloud frame <-> WGS-84, with pyproj doing the maths.

A mission file's ``georef`` (``mission.config.Georeference``) ties the planner's local,
metric, z-up cloud frame to the Earth in one of two ways (docs/frames.md):

- **CRS.** The cloud file is in a projected or geocentric CRS (a UTM zone, a national
  grid, ECEF ``EPSG:4978``). The cloud frame is then the local east-north-up (ENU)
  tangent frame at ``crs_origin``: PROJ's ``topocentric`` conversion, x east, y north,
  z along the ellipsoid normal. Reading the cloud converts every point into it.
- **Explicit origin.** The cloud is already local and metric; the cloud frame's
  (0, 0, 0) is at ``origin_lat_deg``, ``origin_lon_deg``, ``origin_alt_m`` and its +x axis
  points along the compass bearing ``x_bearing_deg``.

Latitudes and longitudes are degrees (WGS-84, EPSG:4979), as every map and autopilot
writes them; altitudes are meters in the configured datum. PROJ ships no geoid grid
here, so heights are never converted between AMSL and the ellipsoid: an AMSL height is
used as if it were ellipsoidal for the geometry (a uniform offset of the geoid
undulation N, which moves a point 100 m from the origin by N / R * 100 m, under 2 mm
for |N| < 100 m) and written back as AMSL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError, ProjError

from mission.config import Georeference
from mission.errors import ConfigError, InputError

WGS84_3D = "EPSG:4979"  # latitude, longitude (degrees), ellipsoidal height (m)
ECEF = "EPSG:4978"

# A site is flown in one local tangent frame: farther than this from its origin, "z up"
# tilts by more than 0.1 deg and the Earth drops away by more than 8 m.
MAX_SITE_RADIUS_M = 10_000.0
# A cloud point outside its CRS's area of use by more than this is not in that CRS
# (UTM is usable a little past its zone; degrees read as metres land far outside it).
AREA_OF_USE_MARGIN_DEG = 1.0
# Heights a georeferenced site can have (the same range as vehicle.yaml's home_alt_m).
MIN_HEIGHT_M, MAX_HEIGHT_M = -500.0, 9000.0
# Points of a cloud tested against its CRS (evenly spaced, plus the bounding box corners).
FIT_SAMPLE = 2000


def _topocentric(lat_deg: float, lon_deg: float, h_m: float) -> Transformer:
    """ECEF (EPSG:4978) -> local ENU at the given origin (PROJ's topocentric conversion)."""
    return Transformer.from_pipeline(
        f"+proj=topocentric +ellps=WGS84 +lat_0={lat_deg!r} +lon_0={lon_deg!r} +h_0={h_m!r}")


@dataclass(frozen=True, slots=True)
class Georef:
    """The cloud frame's place on the Earth; build it with ``Georef.from_config``.

    ``origin_lla`` is the cloud frame's (0, 0, 0) as (lat_deg, lon_deg, alt_m);
    ``x_bearing_rad`` the compass bearing of its +x axis (pi / 2 in CRS mode, ENU).
    """

    origin_lla: tuple[float, float, float]
    x_bearing_rad: float
    altitude_datum: str
    crs: str | None = None
    crs_origin: tuple[float, float, float] | None = None
    _crs_to_ecef: Transformer | None = field(default=None, repr=False, compare=False)
    _ecef_to_enu: Transformer | None = field(default=None, repr=False, compare=False)
    _ecef_to_lla: Transformer | None = field(default=None, repr=False, compare=False)

    @classmethod
    def from_config(cls, config: Georeference, source: str) -> Georef:
        """Check ``config`` with pyproj; errors are one line naming ``source`` and the key."""
        ecef_to_lla = Transformer.from_crs(ECEF, WGS84_3D, always_xy=True)
        if config.crs is None:
            lat, lon, alt = config.origin_lat_deg, config.origin_lon_deg, config.origin_alt_m
            return cls(origin_lla=(lat, lon, alt), x_bearing_rad=config.x_bearing_rad,
                       altitude_datum=config.altitude_datum,
                       _ecef_to_enu=_topocentric(lat, lon, alt), _ecef_to_lla=ecef_to_lla)
        crs = _known_crs(config.crs, source)
        if crs.is_geocentric and config.altitude_datum != "ellipsoid":
            raise ConfigError(f"{source}: key 'altitude_datum': a geocentric CRS "
                              f"({config.crs}) gives heights above the ellipsoid: set "
                              "'altitude_datum: ellipsoid'")
        crs_to_ecef = Transformer.from_crs(crs, ECEF, always_xy=True)
        origin = np.array([config.crs_origin], dtype=float)
        lla = _lla(crs_to_ecef, ecef_to_lla, origin)
        problem = _misfit(lla, crs)
        if problem is not None:
            raise ConfigError(f"{source}: key 'crs_origin': {list(config.crs_origin)} is not a "
                              f"point of {config.crs}: {problem}")
        lat, lon, alt = (float(v) for v in lla[0])
        return cls(origin_lla=(lat, lon, alt), x_bearing_rad=math.pi / 2,
                   altitude_datum=config.altitude_datum, crs=config.crs,
                   crs_origin=tuple(float(v) for v in config.crs_origin),
                   _crs_to_ecef=crs_to_ecef, _ecef_to_enu=_topocentric(lat, lon, alt),
                   _ecef_to_lla=ecef_to_lla)

    # ------------------------------------------------------------------ positions

    def _enu_from_cloud(self, points: np.ndarray) -> np.ndarray:
        b = self.x_bearing_rad
        x, y, z = points[:, 0], points[:, 1], points[:, 2]
        return np.column_stack([x * math.sin(b) - y * math.cos(b),
                                x * math.cos(b) + y * math.sin(b), z])

    def _cloud_from_enu(self, enu: np.ndarray) -> np.ndarray:
        b = self.x_bearing_rad
        e, n, u = enu[:, 0], enu[:, 1], enu[:, 2]
        return np.column_stack([e * math.sin(b) + n * math.cos(b),
                                -e * math.cos(b) + n * math.sin(b), u])

    def to_wgs84(self, points_m: np.ndarray) -> np.ndarray:
        """(n, 3) cloud-frame points -> (n, 3) ``lat_deg, lon_deg, alt_m`` (WGS-84)."""
        enu = self._enu_from_cloud(np.atleast_2d(np.asarray(points_m, dtype=float)))
        x, y, z = self._ecef_to_enu.transform(enu[:, 0], enu[:, 1], enu[:, 2],
                                              direction="INVERSE")
        lon, lat, alt = self._ecef_to_lla.transform(x, y, z)
        return np.column_stack([lat, lon, alt])

    def from_wgs84(self, lla: np.ndarray) -> np.ndarray:
        """(n, 3) ``lat_deg, lon_deg, alt_m`` -> (n, 3) cloud-frame points (meters)."""
        lla = np.atleast_2d(np.asarray(lla, dtype=float))
        x, y, z = self._ecef_to_lla.transform(lla[:, 1], lla[:, 0], lla[:, 2],
                                              direction="INVERSE")
        e, n, u = self._ecef_to_enu.transform(x, y, z)
        return self._cloud_from_enu(np.column_stack([e, n, u]))

    def crs_to_cloud(self, points: np.ndarray, source: str) -> np.ndarray:
        """(n, 3) points in the configured CRS -> the cloud frame (local ENU at crs_origin).

        A cloud that is not in that CRS (degrees given as metres, the wrong zone, a
        site far from ``crs_origin``) is an ``InputError`` naming ``source``.
        """
        if self._crs_to_ecef is None:
            raise TypeError("crs_to_cloud needs a georef with a CRS")
        points = np.asarray(points, dtype=float)
        sample = _fit_sample(points)
        problem = _misfit(_lla(self._crs_to_ecef, self._ecef_to_lla, sample),
                          CRS.from_user_input(self.crs))
        if problem is not None:
            raise InputError(f"{source}: the cloud does not fit its CRS {self.crs}: {problem}")
        x, y, z = self._crs_to_ecef.transform(points[:, 0], points[:, 1], points[:, 2])
        e, n, u = self._ecef_to_enu.transform(x, y, z)
        local = np.column_stack([e, n, u])
        far = float(np.max(np.linalg.norm(local[:, :2], axis=1)))
        if not np.isfinite(local).all() or far > MAX_SITE_RADIUS_M:
            raise InputError(f"{source}: the cloud reaches {far / 1000:.1f} km from "
                             f"crs_origin {list(self.crs_origin)}; one local frame serves a "
                             f"site within {MAX_SITE_RADIUS_M / 1000:g} km of its origin")
        return local

    def cloud_to_crs(self, points_m: np.ndarray) -> np.ndarray:
        """(n, 3) cloud-frame points -> the configured CRS (the inverse of ``crs_to_cloud``)."""
        if self._crs_to_ecef is None:
            raise TypeError("cloud_to_crs needs a georef with a CRS")
        enu = np.atleast_2d(np.asarray(points_m, dtype=float))
        x, y, z = self._ecef_to_enu.transform(enu[:, 0], enu[:, 1], enu[:, 2],
                                              direction="INVERSE")
        cx, cy, cz = self._crs_to_ecef.transform(x, y, z, direction="INVERSE")
        return np.column_stack([cx, cy, cz])

    # ------------------------------------------------------------------ directions

    def bearing_rad(self, yaw_rad: np.ndarray | float) -> np.ndarray:
        """Compass bearing (clockwise from true north at the origin, [0, 2 pi)) of a cloud yaw.

        Cloud yaws are counter-clockwise from +x, so the bearing is ``x_bearing - yaw``.
        """
        return np.mod(self.x_bearing_rad - np.asarray(yaw_rad, dtype=float), 2 * math.pi)

    def yaw_from_bearing(self, bearing_rad: np.ndarray | float) -> np.ndarray:
        """Cloud yaw in [-pi, pi) of a compass bearing (the inverse of ``bearing_rad``)."""
        yaw = self.x_bearing_rad - np.asarray(bearing_rad, dtype=float)
        return np.mod(yaw + math.pi, 2 * math.pi) - math.pi

    def describe(self) -> dict:
        """A JSON-ready summary (plan.json, exports)."""
        lat, lon, alt = self.origin_lla
        out = {"origin_lat_deg": lat, "origin_lon_deg": lon, "origin_alt_m": alt,
               "altitude_datum": self.altitude_datum,
               "x_bearing_deg": math.degrees(self.x_bearing_rad)}
        if self.crs is not None:
            out.update(crs=self.crs, crs_origin=list(self.crs_origin),
                       frame="local ENU at crs_origin (x east, y north, z up)")
        return out


def georef_of(config: Georeference | None, source: str) -> Georef | None:
    """``Georef.from_config`` when the mission has a ``georef`` section, else None."""
    return None if config is None else Georef.from_config(config, source)


def _known_crs(text: str, source: str) -> CRS:
    try:
        crs = CRS.from_user_input(text)
    except CRSError:
        raise ConfigError(f"{source}: key 'crs': {text!r} is not a CRS pyproj knows (give "
                          "an EPSG code such as EPSG:32633)") from None
    if crs.is_geographic:
        raise ConfigError(f"{source}: key 'crs': {text} is geographic (degrees); a point "
                          "cloud needs a projected or geocentric CRS in metres")
    units = {axis.unit_name for axis in crs.axis_info}
    if units - {"metre"}:
        raise ConfigError(f"{source}: key 'crs': {text} has axes in "
                          f"{', '.join(sorted(units))}; a point cloud needs metres")
    return crs


def _lla(crs_to_ecef: Transformer, ecef_to_lla: Transformer, points: np.ndarray) -> np.ndarray:
    try:
        x, y, z = crs_to_ecef.transform(points[:, 0], points[:, 1], points[:, 2],
                                        errcheck=False)
        lon, lat, alt = ecef_to_lla.transform(x, y, z, errcheck=False)
    except ProjError:
        return np.full((len(points), 3), np.nan)
    return np.column_stack([lat, lon, alt])


def _fit_sample(points: np.ndarray) -> np.ndarray:
    step = max(1, len(points) // FIT_SAMPLE)
    lo, hi = points.min(axis=0), points.max(axis=0)
    corners = np.array([[hi[0] if i & 1 else lo[0], hi[1] if i & 2 else lo[1],
                         hi[2] if i & 4 else lo[2]] for i in range(8)])
    return np.vstack([points[::step], corners])


def _misfit(lla: np.ndarray, crs: CRS) -> str | None:
    """Why points (as lat, lon, height) cannot be in ``crs``, or None if they can."""
    if not np.isfinite(lla).all():
        return "some points have no WGS-84 position in it"
    lat, lon, h = lla[:, 0], lla[:, 1], lla[:, 2]
    area = crs.area_of_use
    if area is not None:
        m = AREA_OF_USE_MARGIN_DEG
        west, south, east, north = area.bounds
        lon_ok = (lon >= west - m) & (lon <= east + m) if west <= east else \
            (lon >= west - m) | (lon <= east + m)  # an area across the antimeridian
        outside = ~lon_ok | (lat < south - m) | (lat > north + m)
        if outside.any():
            i = int(np.argmax(outside))
            return (f"lat {lat[i]:.4f}, lon {lon[i]:.4f} is outside its area of use "
                    f"(lon {west:g} to {east:g}, lat {south:g} to {north:g} deg)")
    bad = (h < MIN_HEIGHT_M) | (h > MAX_HEIGHT_M)
    if bad.any():
        i = int(np.argmax(bad))
        return (f"height {h[i]:.0f} m is not near the Earth's surface ({MIN_HEIGHT_M:g} to "
                f"{MAX_HEIGHT_M:g} m): are these metres in {crs.to_string()}?")
    return None
