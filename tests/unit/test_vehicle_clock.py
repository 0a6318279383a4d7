"""The client's estimate of the vehicle's clock: its rate, and when it is trusted.

Samples are (wall s received, vehicle s sent); each arrives late by a delay of its own,
never early. Worked cases with a known true rate and delays drawn from a seeded
generator: a quiet link (exponential delays of 0.3 ms mean) and a loaded machine (runs of
samples held back 5-20 ms, as a stalled reader or sender holds them).
"""

from __future__ import annotations

import random
import statistics

import pytest

from link import telemetry
from link.telemetry import VehicleClockEstimate, least_delay_rate

MESSAGE_PERIOD_S = 0.05
"""Vehicle s between clock samples: position and attitude at 10 Hz each."""
STALL_CHANCE = 0.005
"""Per sample, on a loaded machine: at 100x (2,000 samples a wall second) ten stalls of
5-20 ms a second, each holding back the 10-40 samples behind it."""


def _samples(speedup: float, wall_span_s: float, seed: int, stalls: bool
             ) -> list[tuple[float, float]]:
    """Samples of a vehicle clock running ``speedup`` times the wall's, from vehicle
    time 5 s on, over ``wall_span_s`` of wall time. One sender on one socket: a sample
    held back holds back those after it (they arrive together), none overtakes."""
    rng = random.Random(seed)
    out: list[tuple[float, float]] = []
    vehicle_s = 5.0
    while (vehicle_s - 5.0) / speedup <= wall_span_s:
        delay = rng.expovariate(1 / 0.0003)
        if stalls and rng.random() < STALL_CHANCE:
            delay += rng.uniform(0.005, 0.02)
        arrival = vehicle_s / speedup + delay
        out.append((max(arrival, out[-1][0]) if out else arrival, vehicle_s))
        vehicle_s += MESSAGE_PERIOD_S
    return out


def test_least_delay_rate_beats_the_slope_between_the_ends() -> None:
    # 100x, 0.04 s of wall time (80 samples) with stalls, 50 seeds
    ends, least = [], []
    for seed in range(50):
        samples = _samples(100.0, 0.04, seed, stalls=True)
        (w0, b0), (w1, b1) = samples[0], samples[-1]
        rough = (b1 - b0) / (w1 - w0)
        ends.append(abs(rough / 100.0 - 1))
        least.append(abs(least_delay_rate(samples, rough) / 100.0 - 1))
    # measured: median 0.05 % against 0.59 %, 90th percentile 0.20 % against 5.4 %
    assert statistics.median(least) < 0.001 < 0.004 < statistics.median(ends)
    assert sorted(least)[45] < 0.005 < 0.03 < sorted(ends)[45]
    # a stall over the whole last third tilts it too: the clock's _agrees check is for that


def test_least_delay_rate_of_a_clean_line_is_exact() -> None:
    samples = [(w / 10, 3.0 + 50 * w / 10) for w in range(30)]
    assert least_delay_rate(samples, 40.0) == pytest.approx(50.0, rel=1e-12)
    assert least_delay_rate(samples[:1], 40.0) == 40.0  # one sample: no slope


def _feed(clock: VehicleClockEstimate, samples: list[tuple[float, float]]) -> float | None:
    """Feed ``samples``; the wall span (s) after which the clock counted as settled."""
    first = samples[0][0]
    for wall_s, vehicle_s in samples:
        clock.sample(vehicle_s, wall_s)
        if clock.settled:
            return wall_s - first
    return None


def test_at_100x_the_clock_settles_after_two_vehicle_seconds_of_0_04_s_wall() -> None:
    clock = VehicleClockEstimate()
    settled_after = _feed(clock, _samples(100.0, 0.2, seed=1, stalls=False))
    assert settled_after is not None and 0.04 <= settled_after < 0.045
    assert clock.rate == pytest.approx(100.0, rel=0.01)


def test_at_1x_the_clock_settles_after_0_3_s_of_wall_time() -> None:
    clock = VehicleClockEstimate()
    settled_after = _feed(clock, _samples(1.0, 1.0, seed=2, stalls=False))
    assert settled_after is not None and 0.3 <= settled_after < 0.36
    assert clock.rate == pytest.approx(1.0, rel=0.01)


def test_at_10x_two_vehicle_seconds_are_0_2_s_wall() -> None:
    clock = VehicleClockEstimate()
    settled_after = _feed(clock, _samples(10.0, 1.0, seed=3, stalls=False))
    assert settled_after is not None and 0.2 <= settled_after < 0.21


def test_a_reboot_starts_the_estimate_again() -> None:
    clock = VehicleClockEstimate()
    _feed(clock, _samples(100.0, 0.2, seed=4, stalls=False))
    assert clock.settled
    wall_s = 10.0
    clock.sample(0.5, wall_s)  # the vehicle's clock went back: a reboot
    assert len(clock._samples) == 1


def test_the_settled_rate_at_100x_holds_through_stalls() -> None:
    # 200 seeds: at most 1.6 % off once settled (0.16 % p90), settled within 0.058 s wall
    for seed in range(200):
        clock = VehicleClockEstimate()
        settled_after = _feed(clock, _samples(100.0, 0.3, seed, stalls=True))
        assert settled_after is not None and settled_after < 0.1, seed
        assert clock.rate == pytest.approx(100.0, rel=0.02), seed



def _passes_once_settled(monkeypatch: pytest.MonkeyPatch, clock: VehicleClockEstimate,
                         samples: list[tuple[float, float]]) -> int:
    """Feed all ``samples``; the full passes over the window (one ``least_delay_rate``
    each, ``_agrees`` aside) made after the clock settled."""
    calls = [0]
    real = telemetry.least_delay_rate

    def counted(window, rough_rate):
        calls[0] += 1
        return real(window, rough_rate)
    monkeypatch.setattr(telemetry, "least_delay_rate", counted)
    at_settling = None
    for wall_s, vehicle_s in samples:
        clock.sample(vehicle_s, wall_s)
        if at_settling is None and clock.settled:
            at_settling = calls[0]
    assert at_settling is not None
    return calls[0] - at_settling


def test_at_1x_the_window_is_passed_over_once_a_vehicle_second(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # 60 s at 1x, 20 samples a second: a pass every 0.1 s of wall time was 600 passes
    clock = VehicleClockEstimate()
    passes = _passes_once_settled(monkeypatch, clock, _samples(1.0, 60.0, seed=5,
                                                               stalls=False))
    assert 55 <= passes <= 61  # ~1.05 s apart: the first sample a second after
    assert clock.rate == pytest.approx(1.0, rel=0.001)


def test_at_100x_the_wall_time_still_decides_the_passes(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # 1 s of wall time at 100x: a pass every 0.1 s of wall time (10 vehicle s), as before
    clock = VehicleClockEstimate()
    passes = _passes_once_settled(monkeypatch, clock, _samples(100.0, 1.0, seed=6,
                                                               stalls=False))
    assert 9 <= passes <= 10
    assert clock.rate == pytest.approx(100.0, rel=0.005)
