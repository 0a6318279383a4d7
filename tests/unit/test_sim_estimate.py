"""sim/estimate.py and the second-order controller response of sim/kinematics.py, with
worked numbers: the wander has the configured size and a consistent rate, and the
controller's step and ramp responses have the overshoot and lag they are chosen for."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.config import VehicleLimits
from sim.estimate import VERTICAL_SHARE, HoverModel, HoverWander, SmoothNoise
from sim.kinematics import Multicopter, Target


def test_smooth_noise_has_the_configured_std_and_its_rate_is_the_derivative():
    noise = SmoothNoise(0.3, np.random.default_rng(1))
    t = np.arange(0.0, 2000.0, 0.05)
    values = np.array([noise.value(x) for x in t])
    std = values.std(axis=0)
    assert std[0] == pytest.approx(0.3, rel=0.1) and std[1] == pytest.approx(0.3, rel=0.1)
    assert std[2] == pytest.approx(0.3 * VERTICAL_SHARE, rel=0.1)
    h = 1e-4
    numeric = (noise.value(12.3 + h) - noise.value(12.3 - h)) / (2 * h)
    assert noise.rate(12.3) == pytest.approx(numeric, abs=1e-6)
    assert np.abs(values).max() <= 0.3 * math.sqrt(2.0 / 4) * 4 + 1e-9, "bounded"


def test_zero_sized_wander_is_inactive_and_exactly_zero():
    w = HoverWander(HoverModel(), np.random.default_rng(0))
    assert not w.active
    assert not w.goal_offset(5.0).any() and not w.estimate_error(5.0).any()


def test_estimate_error_and_goal_offset_are_seeded_and_reported_accuracy_is_2d_rms():
    model = HoverModel(wander_m=0.3, error_m=0.2, noise_m=0.0)
    a, b = (HoverWander(model, np.random.default_rng(7)) for _ in range(2))
    assert a.goal_offset(3.0) == pytest.approx(b.goal_offset(3.0))
    assert model.accuracy_m == pytest.approx(0.2 * math.sqrt(2.0))
    # goal = wander - error: with no wander the controller is misled by exactly -error
    c = HoverWander(HoverModel(error_m=0.2), np.random.default_rng(3))
    assert c.goal_offset(4.0) == pytest.approx(-c.estimate_error(4.0))


def _step_and_ramp(response):
    v = Multicopter(VehicleLimits())
    v.motors_on, v.on_ground = True, False
    v.pos[:] = [0.0, 0.0, -2.0]
    v.response = response
    v.set_target(Target(0.0, 0.0, -2.0, 0.0))
    v.step(2.0)
    v.set_target(Target(2.0, 0.0, -2.0, 0.0))
    xs = []
    for _ in range(500):
        v.step(0.02)
        xs.append(v.pos[0])
    overshoot = max(xs) / 2.0 - 1.0
    v.pos[:], v.vel[:] = [0.0, 0.0, -2.0], 0.0
    v.set_target(Target(0.0, 0.0, -2.0, 0.0), restart_lag=True)
    v.step(3.0)
    lags = []
    for i in range(300):
        t = i * 0.02
        v.set_target(Target(t, 0.0, -2.0, 0.0))  # a setpoint moving at 1 m/s
        v.step(0.02)
        if t > 4.0:
            lags.append(t + 0.02 - v.pos[0])
    return overshoot, float(np.median(lags))


@pytest.mark.parametrize(("response", "overshoot", "lag_s"), [
    (None, 0.0, 0.8),            # 0.15 s first-order lag + 1/1.5 s approach gain, no overshoot
    ((1.2, 0.45), 0.137, 1.38),  # default PX4 (SIH: 8-12 %, 1.4-1.5 s)
    ((2.0, 0.55), 0.055, 1.20),  # default ArduPilot (SITL: 5 %, 1.2 s)
])
def test_controller_response_overshoot_and_ramp_lag(response, overshoot, lag_s):
    got_overshoot, got_lag = _step_and_ramp(response)
    assert got_overshoot == pytest.approx(overshoot, abs=0.01)
    assert got_lag == pytest.approx(lag_s, abs=0.03)


ARDUPILOT_VERTICAL = (3.0, 0.5, 4.0)  # sim/config.py REALISM["ardupilot"].vertical_response


def _hovering(vertical) -> Multicopter:
    """The ArduPilot flavour's response (vertical: its own or None) settled at 2 m."""
    v = Multicopter(VehicleLimits())
    v.motors_on, v.on_ground = True, False
    v.pos[:] = [0.0, 0.0, -2.0]
    v.response, v.vertical_response = (2.0, 0.55), vertical
    v.set_target(Target(0.0, 0.0, -2.0, 0.0))
    v.step(5.0)
    return v


def _climb(vertical, position_only: bool = True):
    """1 m step up (overshoot, 10-90 % rise), then a setpoint climbing at 0.5 m/s (lag)."""
    v = _hovering(vertical)
    v.set_target(Target(0.0, 0.0, -3.0, 0.0, position_only=position_only))
    ups = []
    for _ in range(500):
        v.step(0.02)
        ups.append(-v.pos[2] - 2.0)
    t10 = next(i for i, u in enumerate(ups) if u >= 0.1) * 0.02
    t90 = next(i for i, u in enumerate(ups) if u >= 0.9) * 0.02
    lags = []
    for i in range(300):
        t = i * 0.02
        v.set_target(Target(0.0, 0.0, -(3.0 + 0.5 * t), 0.0,
                            position_only=position_only))
        v.step(0.02)
        if t > 4.0:
            lags.append((3.0 + 0.5 * (t + 0.02) + v.pos[2]) / 0.5)
    return max(ups) - 1.0, t90 - t10, float(np.median(lags))


def test_ardupilot_vertical_response_is_its_sitls_climb():
    """ArduPilot SITL (benchmarks/measure_sitl.py, 2026-12-22): a 1 m step up rises in
    1.1 s with 6.3 % overshoot, a 0.5 m/s climb lags 0.71 s (horizontally 1.17 s); the
    stub's vertical (3.0 rad/s, 0.5, gain 4): 1.1 s, 7 %, 0.63 s (the filter's 2 zeta /
    wn = 0.33 s, and the approach, at 0.5 m/s on its sqrt(2 * 0.8 * a * e) branch below
    gain * e: e = 0.5^2 / 1.6 = 0.16 m, 0.31 s). Without it the vertical axis is the
    horizontal one's, 1.4 s, 2 %, 1.2 s; so it is for a target with feed-forward (shaped
    as one state) or any other than a position-only setpoint."""
    overshoot, rise, lag = _climb(ARDUPILOT_VERTICAL)
    assert (overshoot, rise, lag) == pytest.approx((0.07, 1.1, 0.63), abs=0.015)
    one = _climb(None)
    assert one == pytest.approx((0.023, 1.4, 1.2), abs=0.03)
    assert _climb(ARDUPILOT_VERTICAL, position_only=False) == pytest.approx(one)


def _diagonal_cross_track_m(vertical, position_only: bool = True) -> float:
    """Steady distance from the line of a setpoint climbing along (3, 0, -1) at 0.5 m/s."""
    v = _hovering(vertical)
    u = np.array([3.0, 0.0, -1.0]) / math.sqrt(10.0)
    off = []
    for i in range(500):
        t = i * 0.02
        p = np.array([0.0, 0.0, -2.0]) + 0.5 * (t + 0.02) * u
        v.set_target(Target(*p, 0.0, position_only=position_only))
        v.step(0.02)
        if t > 6.0:
            d = v.pos - np.array([0.0, 0.0, -2.0])
            off.append(float(np.linalg.norm(d - (d @ u) * u)))
    return float(np.median(off))


def test_a_climbing_segment_leaves_its_line_when_the_axes_lag_differently():
    """Lags tau_h = 2 * 0.55 / 2.0 + 1 / 1.5 = 1.217 s and tau_v = 2 * 0.5 / 3.0 + 1 / 4
    = 0.583 s (both axes in their linear regions at 0.5 m/s along (3, 0, -1)): the
    vehicle trails by tau v cos(theta) horizontally and tau_v v sin(theta) vertically, off
    the line by v (tau_h - tau_v) cos(theta) sin(theta) = 0.5 * 0.633 * 0.3 = 0.095 m
    (ArduPilot SITL: 0.18 m on sitl_path.csv's first climb, position-only). One response
    for all axes, or a feed-forward target: on the line."""
    assert _diagonal_cross_track_m(ARDUPILOT_VERTICAL) == pytest.approx(0.095, abs=0.003)
    assert _diagonal_cross_track_m(None) < 1e-3
    assert _diagonal_cross_track_m(ARDUPILOT_VERTICAL, position_only=False) < 1e-3
