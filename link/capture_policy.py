"""When to take a photograph in a real hover: the best moment within a window.

A real multicopter never hovers still: PX4 SIH's estimate wanders 0.13-0.27 m (standard
deviation per axis) with 0.46 m/s peaks, as a GNSS-only drone does. Waiting for an ideal
(0.10 m, 0.05 m/s) misses every photograph; taking the first moment after the hover
takes them at random. The policy instead scores every position sample by the error the
photograph would have::

    score_m = |position - planned| + speed * latency_s

(the vehicle keeps moving between the trigger and the exposure), and within the window:

1. takes the photograph at once when the score is within the *ideal* error, which is
   ``settle_position_m`` or the estimator's own reported accuracy, whichever is larger,
   at most the tolerance (asking for less than the estimator can tell is waiting for
   noise); with margins, when its use is within that ideal's share of the tolerance
   (PX4 SIH, accuracy 0.29 m over a 0.20 m tolerance: any sample within the margins;
   its best moments come as the hold ends and are gone within a second, so watching
   them pass loses the photograph: docs/flying.md);
2. otherwise watches the first ``LEARN_SHARE`` of the window, then takes the first
   moment at least as good as the best it saw, the bar rising linearly to the
   capture's tolerance at the window's end (so a later, better moment is still taken
   while the window lasts, and some moment within tolerance is found if one comes);
3. gives up only when no sample within the window came within the tolerance: the
   tolerance is where the photograph stops serving the plan (path.csv ``tolerance_m``,
   the planner's P7 / clearance margin of the pose).

Where path.csv gives the per-axis margins (mission/margins.py), a sample is judged by
the share of them it spends (``use``: its offset in the camera's axes, along the wall,
up, toward the wall, each against its own margin) instead of its distance against the
scalar tolerance, the smallest of those margins. The choice is then made on ``use``:
the tolerance is a use of 1, the bar rises from the best use seen to 1; without
margins ``use`` is ``score_m / tolerance_m`` and the choice is the same as on metres.

A sample whose yaw is farther off than ``max_yaw_rad`` never qualifies. Pure: feed it
samples, it answers; no clock, no I/O.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from mission.frames import ViewOffset
from mission.margins import CaptureMargins

LEARN_SHARE = 0.25
"""Share of the window spent only watching (unless the ideal is met)."""


@dataclass(frozen=True, slots=True)
class Sample:
    """One position sample during the capture window (vehicle clock)."""

    time_s: float
    error_m: float  # distance from the planned position
    speed_m_s: float
    yaw_error_rad: float
    accuracy_m: float | None = None  # the estimator's own horizontal accuracy, if reported
    offset: ViewOffset | None = None  # from the planned pose, in its camera's axes


@dataclass(frozen=True, slots=True)
class CapturePolicy:
    """The thresholds of one capture (built per capture row from vehicle.yaml and path.csv)."""

    ideal_error_m: float  # settle_position_m
    tolerance_m: float  # beyond this the photograph breaks the plan
    latency_s: float  # trigger to exposure
    max_yaw_rad: float
    window_s: float
    margins: CaptureMargins | None = None  # per axis (path.csv); None: tolerance_m only

    def score_m(self, sample: Sample) -> float:
        """The error the photograph would have if triggered at ``sample`` (m)."""
        return sample.error_m + sample.speed_m_s * self.latency_s

    def use(self, sample: Sample) -> float:
        """The share of the plan's margin a photograph at ``sample`` spends (1: at the
        limit): per axis where the capture has margins, else score over tolerance."""
        if self.margins is not None and sample.offset is not None:
            return self.margins.use(sample.offset, sample.speed_m_s * self.latency_s)
        return self.score_m(sample) / self.tolerance_m

    def ideal_m(self, sample: Sample) -> float:
        """The ideal error for ``sample``: never below the estimator's own accuracy."""
        accuracy = sample.accuracy_m if sample.accuracy_m is not None else 0.0
        return max(self.ideal_error_m, min(accuracy, self.tolerance_m))


class Verdict(enum.Enum):
    """What to do with the latest sample."""

    WAIT = "wait"
    TAKE = "take"
    GIVE_UP = "give_up"


class Chooser:
    """Decides, sample by sample, when to trigger (see the module docstring); every
    threshold is a ``use`` of the plan's margin, 1 the tolerance."""

    def __init__(self, policy: CapturePolicy, start_s: float) -> None:
        self.policy = policy
        self.start_s = start_s
        self.best_seen = math.inf  # best use while watching
        self.best_sample: Sample | None = None  # best qualifying sample of the window
        self.samples = 0
        self.lowest_m = math.inf  # best score of any sample (yaw aside), for the report
        self.lowest_use = math.inf  # best use of any sample (yaw aside), for the report

    def bar(self, time_s: float) -> float:
        """The use a sample must reach at ``time_s`` (after the watching share)."""
        p = self.policy
        learn_end = self.start_s + LEARN_SHARE * p.window_s
        if time_s < learn_end:
            return -math.inf
        rest = max(p.window_s * (1 - LEARN_SHARE), 1e-9)
        share = min(1.0, (time_s - learn_end) / rest)
        best = min(self.best_seen, 1.0)
        return best + share * (1.0 - best)

    def offer(self, sample: Sample) -> Verdict:
        """TAKE at ``sample``, WAIT for a better one, or GIVE_UP (window over)."""
        p = self.policy
        self.samples += 1
        use = p.use(sample)
        self.lowest_m = min(self.lowest_m, p.score_m(sample))
        self.lowest_use = min(self.lowest_use, use)
        qualifies = sample.yaw_error_rad <= p.max_yaw_rad and use <= 1.0
        if qualifies and (self.best_sample is None or use < p.use(self.best_sample)):
            self.best_sample = sample
        if qualifies and use <= p.ideal_m(sample) / p.tolerance_m:
            return Verdict.TAKE
        if sample.time_s < self.start_s + LEARN_SHARE * p.window_s:
            if sample.yaw_error_rad <= p.max_yaw_rad:
                self.best_seen = min(self.best_seen, use)
            return Verdict.WAIT
        if qualifies and use <= self.bar(sample.time_s):
            return Verdict.TAKE
        if sample.time_s >= self.start_s + p.window_s:
            return Verdict.GIVE_UP
        return Verdict.WAIT


def capture_tolerance_m(row_tolerance_m: float | None, default_m: float) -> float:
    """The tolerance of a capture: path.csv's column where given, else the default."""
    return default_m if row_tolerance_m is None else row_tolerance_m
