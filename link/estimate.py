"""Is the vehicle's position estimate usable? One source per autopilot, with hysteresis.

Two messages answer the question and, after boot, disagree for a while: ArduPilot's
SYS_STATUS GPS health bit and EKF_STATUS_REPORT flipped between valid and invalid 127
times before arming on the SITL. The client therefore listens to the one the
autopilot's own arming logic uses, PX4's ESTIMATOR_STATUS flags (commander's position
checks) and ArduPilot's EKF_STATUS_REPORT flags (the EKF pre-arm check), and falls back
to any source only until that one is heard (a vehicle or simulator that never sends
it). A change counts once the new value has lasted ``hysteresis_s`` (vehicle s): the
log shows changes, not flips. Pure: no clock, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

PREFERRED_SOURCE = {"px4": "estimator_status", "ardupilot": "ekf_status_report"}
"""The estimate message each autopilot's arming logic follows (wire source names)."""


@dataclass(frozen=True, slots=True)
class EstimateChange:
    """The debounced estimate became ``valid`` at ``time_s`` (after ``flips`` raw flips)."""

    valid: bool
    time_s: float
    source: str
    flips: int


class EstimateFilter:
    """Debounces position-estimate reports (see the module docstring)."""

    def __init__(self, hysteresis_s: float, preferred: str | None = None) -> None:
        self.hysteresis_s = hysteresis_s
        self.preferred = preferred
        self.valid: bool | None = None  # the debounced value (None: nothing heard yet)
        self._preferred_heard = False
        self._pending: tuple[bool, float] | None = None  # raw value differing, since when
        self._flips = 0

    def prefer(self, source: str | None) -> None:
        """Listen to ``source`` from now on (once it is heard)."""
        self.preferred = source
        self._preferred_heard = False

    def offer(self, valid: bool, source: str, time_s: float) -> EstimateChange | None:
        """Feed one report; returns the change it completes, if any."""
        if self.preferred is not None:
            if source == self.preferred:
                self._preferred_heard = True
            elif self._preferred_heard:
                return None  # another message's opinion, once ours speaks
        if self.valid is None:
            self.valid = valid
            return EstimateChange(valid, time_s, source, 0)
        if valid == self.valid:
            if self._pending is not None:
                self._flips += 1  # it went back before lasting: a flip
            self._pending = None
            return None
        if self._pending is None:
            self._pending = (valid, time_s)
        if time_s - self._pending[1] >= self.hysteresis_s:
            flips, self._flips = self._flips, 0
            self.valid, self._pending = valid, None
            return EstimateChange(valid, time_s, source, flips)
        return None
