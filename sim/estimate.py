"""How the position estimate and the true pose wander in a hover, as on a GNSS-only drone.

Measured on PX4 SIH (docs/simulator.md): in position hold the estimate wanders (0.14-0.43 m
per axis), the true position wanders more (0.2-0.7 m), and the estimate differs from the
truth by about 0.3 m rms. Two smooth random processes model it, each a sum of sinusoids
with seeded random periods (WANDER_PERIODS_S) and phases, so it is smooth (finite
velocity), bounded, reproducible, and has exactly the configured standard deviation:

- ``wander`` w(t): the vehicle is pushed about and its estimate sees it (gusts, the
  controller's own limit cycle);
- ``error`` e(t): the estimate is wrong and the controller flies the wrong estimate, so
  the truth moves by -e(t) while the estimate stays put.

The controller's goal is shifted by w - e; the reported estimate is the truth + e + white
noise. The state log keeps the truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

WANDER_PERIODS_S = (4.0, 20.0)
"""Range of the sinusoids' periods: hover wander on PX4 SIH is seconds to tens of seconds."""
COMPONENTS = 4
VERTICAL_SHARE = 0.25
"""Vertical standard deviation relative to horizontal (PX4 SIH: 0.06 m vs 0.14-0.43 m)."""


@dataclass(frozen=True, slots=True)
class HoverModel:
    """Sizes of the three effects, standard deviation per horizontal axis (m)."""

    wander_m: float = 0.0
    error_m: float = 0.0
    noise_m: float = 0.0

    @property
    def accuracy_m(self) -> float:
        """Horizontal accuracy the estimator would report (2-D rms of its error)."""
        return math.hypot(self.error_m, self.noise_m) * math.sqrt(2.0)


class SmoothNoise:
    """A seeded sum of sinusoids per axis (north, east, down) with a given std."""

    def __init__(self, std_m: float, rng: np.random.Generator) -> None:
        lo, hi = WANDER_PERIODS_S
        self.omega = 2.0 * math.pi / rng.uniform(lo, hi, (3, COMPONENTS))
        self.phase = rng.uniform(0.0, 2.0 * math.pi, (3, COMPONENTS))
        scale = np.array([1.0, 1.0, VERTICAL_SHARE])[:, None]
        self.amplitude = std_m * math.sqrt(2.0 / COMPONENTS) * scale * np.ones((3, COMPONENTS))
        # the same terms as Python floats: evaluated several times per loop wake-up, where
        # numpy's per-call cost on (3, 4) arrays was most of the price
        self._terms = [list(zip(a, w, p, strict=True)) for a, w, p in
                       zip(self.amplitude.tolist(), self.omega.tolist(), self.phase.tolist(),
                           strict=True)]

    def value(self, t_s: float) -> np.ndarray:
        """(3,) metres at t_s."""
        sin = math.sin
        return np.array([sum(a * sin(w * t_s + p) for a, w, p in axis) for axis in self._terms])

    def rate(self, t_s: float) -> np.ndarray:
        """(3,) metres per second at t_s."""
        cos = math.cos
        return np.array([sum(a * w * cos(w * t_s + p) for a, w, p in axis)
                         for axis in self._terms])


class HoverWander:
    """The wander and estimate error of one run; zero-sized effects cost nothing."""

    def __init__(self, model: HoverModel, rng: np.random.Generator) -> None:
        self.model = model
        self.rng = rng
        self._wander = SmoothNoise(model.wander_m, rng)
        self._error = SmoothNoise(model.error_m, rng)

    @property
    def active(self) -> bool:
        """Whether anything wanders at all."""
        return self.model.wander_m > 0 or self.model.error_m > 0 or self.model.noise_m > 0

    def goal_offset(self, t_s: float) -> np.ndarray:
        """(3,) shift of the controller's goal: pushed by the wander, misled by the error."""
        return self._wander.value(t_s) - self._error.value(t_s)

    def estimate_error(self, t_s: float) -> np.ndarray:
        """(3,) estimate minus truth at t_s (smooth error plus a fresh white sample)."""
        e = self._error.value(t_s)
        if self.model.noise_m > 0:
            e = e + self.rng.normal(0.0, self.model.noise_m, 3)
        return e

    def velocity_error(self, t_s: float) -> np.ndarray:
        """(3,) estimated minus true velocity (the smooth error's rate)."""
        return self._error.rate(t_s)
