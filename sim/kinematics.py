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
        """Advance by dt_s in SUBSTEP_S pieces."""
        while dt_s > 1e-9:
            h = min(SUBSTEP_S, dt_s)
            self._substep(h)
            dt_s -= h

    def _substep(self, h: float) -> None:
        lim = self.limits
        if not self.motors_on:
            self.yaw_rate_rad_s = 0.0
            if self.on_ground:
                self.vel[:] = 0.0
                return
            # Motors off in the air: free fall until the ground.
            self.vel[2] += GRAVITY_M_S2 * h
            self._integrate(h)
            return
        target = self.target
        if target is None:
            desired_v = np.zeros(3)
            desired_yaw = None
        else:
            goal = np.array([target.north_m, target.east_m, target.down_m]) + self.goal_offset
            if target.land:
                goal[2] = 1.0  # below the ground: keep descending until contact
            self._filter(goal, h)
            err = self._tracked - self.pos
            desired_v = np.zeros(3)
            err_h = float(math.hypot(err[0], err[1]))
            if err_h > 1e-6:
                speed = min(lim.max_speed_h_m_s, math.sqrt(2.0 * 0.8 * lim.max_accel_m_s2 * err_h),
                            POSITION_GAIN_1_S * err_h)
                desired_v[0:2] = err[0:2] / err_h * speed
            err_v = float(abs(err[2]))
            vmax_v = LAND_SPEED_M_S if target.land else lim.max_speed_v_m_s
            if err_v > 1e-6:
                speed = min(vmax_v, math.sqrt(2.0 * 0.8 * lim.max_accel_m_s2 * err_v),
                            POSITION_GAIN_1_S * err_v)
                desired_v[2] = math.copysign(speed, err[2])
            if target.land:
                desired_v[2] = LAND_SPEED_M_S
            desired_yaw = target.yaw_rad
        dv = desired_v - self.vel
        dv_norm = float(np.linalg.norm(dv))
        max_dv = lim.max_accel_m_s2 * h
        if dv_norm > max_dv:
            dv *= max_dv / dv_norm
        self.vel += dv
        if self.on_ground and self.vel[2] >= 0.0:
            self.vel[:] = 0.0  # armed on the ground and not climbing: sit still
        else:
            self._integrate(h)
        if desired_yaw is not None and not self.on_ground:
            err_yaw = wrap_pi(desired_yaw - self.yaw_rad)
            rate = max(-lim.max_yaw_rate_rad_s, min(lim.max_yaw_rate_rad_s, YAW_GAIN_1_S * err_yaw))
            if abs(rate * h) > abs(err_yaw):
                rate = err_yaw / h
            self.yaw_rate_rad_s = rate
            self.yaw_rad = wrap_pi(self.yaw_rad + rate * h)
        else:
            self.yaw_rate_rad_s = 0.0

    def _filter(self, goal: np.ndarray, h: float) -> None:
        if self.response is None:
            self._tracked += min(1.0, h / SETPOINT_LAG_S) * (goal - self._tracked)
            return
        wn, zeta = self.response
        accel = wn * wn * (goal - self._tracked) - 2.0 * zeta * wn * self._tracked_v
        self._tracked_v += accel * h  # semi-implicit Euler: stable for wn * h << 1
        self._tracked += self._tracked_v * h

    def _integrate(self, h: float) -> None:
        step = self.vel * h
        self.pos += step
        self.distance_m += float(np.linalg.norm(step))
        if self.pos[2] >= 0.0:
            self.pos[2] = 0.0
            if self.vel[2] > 0.0:
                self.vel[:] = 0.0
            self.on_ground = True
        elif self.pos[2] < -GROUND_EPS_M:
            self.on_ground = False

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
