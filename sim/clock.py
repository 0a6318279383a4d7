"""Simulated time: wall-clock monotonic time scaled by the speed-up.

Every rate, timeout and timer in the simulator runs on this clock, and `time_boot_ms` in
every message is this clock, so a client that times itself on time_boot_ms works at any
speed-up.
"""

from __future__ import annotations

import time


class SimClock:
    """Simulated seconds since boot, running `speedup` times faster than the wall clock."""

    def __init__(self, speedup: float) -> None:
        if not speedup > 0:
            raise ValueError("speedup must be > 0")
        self.speedup = float(speedup)
        self._wall_t0_s = time.monotonic()

    def now_s(self) -> float:
        """Simulated seconds since boot."""
        return (time.monotonic() - self._wall_t0_s) * self.speedup

    def time_boot_ms(self) -> int:
        """The value every message's time_boot_ms carries (wraps like a uint32)."""
        return int(self.now_s() * 1000.0) & 0xFFFFFFFF

    def wall_delay_s(self, sim_t_s: float) -> float:
        """Wall seconds until simulated time `sim_t_s` (0 if already past)."""
        return max(0.0, (sim_t_s - self.now_s()) / self.speedup)
