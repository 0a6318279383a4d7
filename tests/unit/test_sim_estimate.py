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
