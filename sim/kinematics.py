"""A kinematic multicopter: position controller with speed, acceleration and yaw-rate limits.

Not a dynamics model: it exists so a client sees believable motion (no teleporting, a
little lag behind the setpoint, braking before the target) and cannot cheat by assuming a
setpoint is reached the moment it is sent. Frame: local NED relative to home, z down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.config import VehicleLimits

GRAVITY_M_S2 = 9.81
SUBSTEP_S = 0.02
"""Integration step; long gaps between loop wake-ups are integrated in these steps."""
SETPOINT_LAG_S = 0.15
"""Time constant of the first-order filter between the commanded and the tracked target."""
POSITION_GAIN_1_S = 1.5
"""Linear region of the approach profile (speed = gain * distance near the target)."""
YAW_GAIN_1_S = 2.0
GROUND_EPS_M = 0.02
LAND_SPEED_M_S = 0.5


def wrap_pi(angle_rad: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, slots=True)
class Pose:
    """True state of the vehicle at one instant (local NED, home origin)."""

    north_m: float
    east_m: float
    down_m: float
    yaw_rad: float
    v_north_m_s: float
    v_east_m_s: float
    v_down_m_s: float
    yaw_rate_rad_s: float
    on_ground: bool


@dataclass(frozen=True, slots=True)
class Target:
    """What the position controller tracks; `land` descends at LAND_SPEED_M_S to the ground."""

    north_m: float
    east_m: float
    down_m: float
    yaw_rad: float | None  # None: keep the current heading
    land: bool = False
    position_only: bool = False
    """A position setpoint without feed-forward (SET_POSITION_TARGET_LOCAL_NED, position
    and yaw only): ArduPilot's GUIDED shapes it per axis group (``input_pos_NEU_cm``), so
    ``Multicopter.vertical_response`` applies. Not with velocity or acceleration
    feed-forward (one kinematic state, shaped as a whole; the feed-forward itself is not
    modelled: the stub follows the position), nor to holds, take-offs, landings or
    mission items (AUTO keeps to the line between waypoints)."""


class _State:
    """A Multicopter's integrated state as Python floats, for the duration of one step()."""

    __slots__ = ("pn", "pe", "pd", "vn", "ve", "vd", "tn", "te", "td", "tvn", "tve", "tvd",
                 "off_n", "off_e", "off_d", "on_ground")

    def __init__(self, v: Multicopter) -> None:
        self.pn, self.pe, self.pd = v.pos.tolist()
        self.vn, self.ve, self.vd = v.vel.tolist()
        self.tn, self.te, self.td = v._tracked.tolist()
        self.tvn, self.tve, self.tvd = v._tracked_v.tolist()
        self.off_n, self.off_e, self.off_d = (float(x) for x in v.goal_offset)
        self.on_ground = v.on_ground

    def store(self, v: Multicopter) -> None:
        """Write the state back into the vehicle's arrays."""
        v.pos[0], v.pos[1], v.pos[2] = self.pn, self.pe, self.pd
        v.vel[0], v.vel[1], v.vel[2] = self.vn, self.ve, self.vd
        v._tracked[0], v._tracked[1], v._tracked[2] = self.tn, self.te, self.td
        v._tracked_v[0], v._tracked_v[1], v._tracked_v[2] = self.tvn, self.tve, self.tvd
        v.on_ground = self.on_ground


class Multicopter:
    """Integrates the vehicle forward in time towards its Target, within its limits."""

    def __init__(self, limits: VehicleLimits) -> None:
        self.limits = limits
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)
        self.yaw_rad = 0.0
        self.yaw_rate_rad_s = 0.0
        self.on_ground = True
        self.motors_on = False
        self.target: Target | None = None
        self._tracked = np.zeros(3)
        self._tracked_v = np.zeros(3)
        self.distance_m = 0.0
        self.goal_offset = np.zeros(3)
        """Shift of the goal the controller really flies to (sim/estimate.py: wander and
        estimate error); the caller updates it."""
        self.response: tuple[float, float] | None = None
        """(natural frequency rad/s, damping ratio): the setpoint reaches the controller
        through this second-order filter, as the real autopilots' position controllers
        respond (overshoot, ramp lag 2 zeta / wn); None: the 0.15 s first-order lag."""
        self.vertical_response: tuple[float, float, float] | None = None
        """(natural frequency rad/s, damping ratio, approach gain 1/s) of the vertical
        axis alone, None: as the horizontal ones (``response``, POSITION_GAIN_1_S).
        ArduPilot shapes horizontal and vertical motion separately and climbs with less
        lag, so a climbing segment leaves its straight line; one response for all three
        axes keeps the vehicle on it. Used for ``Target.position_only`` targets alone."""

    def pose(self) -> Pose:
        """The true state now."""
        n, e, d = (float(x) for x in self.pos)
        vn, ve, vd = (float(x) for x in self.vel)
        return Pose(n, e, d, self.yaw_rad, vn, ve, vd, self.yaw_rate_rad_s, self.on_ground)

    def set_target(self, target: Target | None, restart_lag: bool = False) -> None:
        """Track a new target; the lag filter restarts at the vehicle for holds and landings."""
        if restart_lag or (self.target is None and target is not None):
            self._tracked = self.pos.copy()
            self._tracked_v = self.vel.copy()
        self.target = target

    def step(self, dt_s: float) -> None:
        """Advance by dt_s in SUBSTEP_S pieces.

        The state is copied into Python floats for the sub-steps and back into the arrays
        once: the same arithmetic as on (3,) arrays, without numpy's per-operation cost
        (a sub-step took about 40 us in numpy, 1,000-5,000 of them a wall second at 100x).
        """
        if dt_s <= 1e-9:
            return
        s = _State(self)
        while dt_s > 1e-9:
            h = min(SUBSTEP_S, dt_s)
            self._substep(s, h)
            dt_s -= h
        s.store(self)

    def _substep(self, s: _State, h: float) -> None:
        lim = self.limits
        if not self.motors_on:
            self.yaw_rate_rad_s = 0.0
            if s.on_ground:
                s.vn = s.ve = s.vd = 0.0
                return
            # Motors off in the air: free fall until the ground.
            s.vd += GRAVITY_M_S2 * h
            self._integrate(s, h)
            return
        target = self.target
        if target is None:
            dvn = dve = dvd = 0.0
            desired_yaw = None
        else:
            gn = target.north_m + s.off_n
            ge = target.east_m + s.off_e
            gd = 1.0 if target.land else target.down_m + s.off_d
            # below the ground when landing: keep descending until contact
            vertical = self.vertical_response if target.position_only else None
            self._filter(s, gn, ge, gd, h, vertical)
            en, ee, ed = s.tn - s.pn, s.te - s.pe, s.td - s.pd
            dvn = dve = dvd = 0.0
            err_h = math.hypot(en, ee)
            if err_h > 1e-6:
                speed = min(lim.max_speed_h_m_s, math.sqrt(2.0 * 0.8 * lim.max_accel_m_s2 * err_h),
                            POSITION_GAIN_1_S * err_h)
                dvn = en / err_h * speed
                dve = ee / err_h * speed
            err_v = abs(ed)
            vmax_v = LAND_SPEED_M_S if target.land else lim.max_speed_v_m_s
            gain_v = POSITION_GAIN_1_S if vertical is None else vertical[2]
            if err_v > 1e-6:
                speed = min(vmax_v, math.sqrt(2.0 * 0.8 * lim.max_accel_m_s2 * err_v),
                            gain_v * err_v)
                dvd = math.copysign(speed, ed)
            if target.land:
                dvd = LAND_SPEED_M_S
            desired_yaw = target.yaw_rad
        dvn -= s.vn
        dve -= s.ve
        dvd -= s.vd
        dv_norm = math.sqrt(dvn * dvn + dve * dve + dvd * dvd)
        max_dv = lim.max_accel_m_s2 * h
        if dv_norm > max_dv:
            k = max_dv / dv_norm
            dvn *= k
            dve *= k
            dvd *= k
        s.vn += dvn
        s.ve += dve
        s.vd += dvd
        if s.on_ground and s.vd >= 0.0:
            s.vn = s.ve = s.vd = 0.0  # armed on the ground and not climbing: sit still
        else:
            self._integrate(s, h)
        if desired_yaw is not None and not s.on_ground:
            err_yaw = wrap_pi(desired_yaw - self.yaw_rad)
            rate = max(-lim.max_yaw_rate_rad_s, min(lim.max_yaw_rate_rad_s, YAW_GAIN_1_S * err_yaw))
            if abs(rate * h) > abs(err_yaw):
                rate = err_yaw / h
            self.yaw_rate_rad_s = rate
            self.yaw_rad = wrap_pi(self.yaw_rad + rate * h)
        else:
            self.yaw_rate_rad_s = 0.0

    def _filter(self, s: _State, gn: float, ge: float, gd: float, h: float,
                vertical: tuple[float, float, float] | None) -> None:
        if self.response is None:
            k = min(1.0, h / SETPOINT_LAG_S)
            s.tn += k * (gn - s.tn)
            s.te += k * (ge - s.te)
            if vertical is None:
                s.td += k * (gd - s.td)
        else:
            wn, zeta = self.response
            w2, damp = wn * wn, 2.0 * zeta * wn
            # semi-implicit Euler: stable for wn * h << 1
            s.tvn += (w2 * (gn - s.tn) - damp * s.tvn) * h
            s.tve += (w2 * (ge - s.te) - damp * s.tve) * h
            s.tn += s.tvn * h
            s.te += s.tve * h
            if vertical is None:
                s.tvd += (w2 * (gd - s.td) - damp * s.tvd) * h
                s.td += s.tvd * h
        if vertical is not None:
            wn_v, zeta_v, _ = vertical
            s.tvd += (wn_v * wn_v * (gd - s.td) - 2.0 * zeta_v * wn_v * s.tvd) * h
            s.td += s.tvd * h

    def _integrate(self, s: _State, h: float) -> None:
        sn, se, sd = s.vn * h, s.ve * h, s.vd * h
        s.pn += sn
        s.pe += se
        s.pd += sd
        self.distance_m += math.sqrt(sn * sn + se * se + sd * sd)
        if s.pd >= 0.0:
            s.pd = 0.0
            if s.vd > 0.0:
                s.vn = s.ve = s.vd = 0.0
            s.on_ground = True
        elif s.pd < -GROUND_EPS_M:
            s.on_ground = False

    def stopping_point(self) -> tuple[float, float, float]:
        """Where the vehicle would come to rest braking at its acceleration limit."""
        a = max(self.limits.max_accel_m_s2 * 0.8, 1e-3)
        speed = float(np.linalg.norm(self.vel))
        if speed < 1e-6:
            return float(self.pos[0]), float(self.pos[1]), float(self.pos[2])
        p = self.pos + self.vel * (speed / (2.0 * a))
        return float(p[0]), float(p[1]), min(float(p[2]), 0.0)


@dataclass(frozen=True, slots=True)
class BatteryModel:
    """Linear 4S pack: drains with time when armed, faster with speed; sags under load."""

    full_voltage_v: float = 16.8
    empty_voltage_v: float = 14.0
    hover_endurance_s: float = 1500.0
    idle_drain_per_s: float = 1.0 / 36000.0
    speed_drain_per_m: float = 1.0 / 20000.0
    sag_factor: float = 1.0


class Battery:
    """State of charge (0..1) of the simulated pack."""

    def __init__(self, model: BatteryModel) -> None:
        self.model = model
        self.charge = 1.0
        self.current_a = 0.0

    def step(self, dt_s: float, armed: bool, speed_m_s: float) -> None:
        """Drain for dt_s seconds."""
        m = self.model
        rate = m.idle_drain_per_s
        if armed:
            rate = 1.0 / m.hover_endurance_s + speed_m_s * m.speed_drain_per_m
        rate *= m.sag_factor
        self.charge = max(0.0, self.charge - rate * dt_s)
        self.current_a = (0.3 if not armed else 12.0 + 3.0 * speed_m_s) * m.sag_factor

    def voltage_v(self) -> float:
        """Terminal voltage: linear in charge, minus a load sag."""
        m = self.model
        v = m.empty_voltage_v + (m.full_voltage_v - m.empty_voltage_v) * self.charge
        return max(0.0, v - 0.01 * self.current_a * m.sag_factor)

    def percent(self) -> int:
        """battery_remaining as MAVLink wants it (0..100)."""
        return int(round(self.charge * 100.0))
