"""What a human sees while fly-mission runs: a live line and a summary table.

``LiveProgress`` is the flight's ``Reporter``: the flight calls ``update(...)`` with
whatever changed (phase, waypoint i/N, captures k/M, distance to the target, battery,
mode) and ``note(text)`` for messages (the vehicle's STATUSTEXT, warnings). On a
terminal a rich ``Live`` display redraws itself; elsewhere (a pipe, CI) the notes are
plain lines on stderr and nothing is redrawn.
"""

from __future__ import annotations

import math
import sys
import threading

from rich.console import Console
from rich.live import Live
from rich.table import Table
from rich.text import Text

from link.results import FlightResult, Outcome

_SEVERITY_STYLE = {0: "bold red", 1: "bold red", 2: "bold red", 3: "red", 4: "yellow"}


class LiveProgress:
    """A live status line on a terminal; plain notes otherwise."""

    def __init__(self, console: Console | None = None, live: bool | None = None) -> None:
        self.console = console or Console(stderr=True)
        self._fields: dict[str, object] = {}
        self._lock = threading.Lock()
        use_live = self.console.is_terminal if live is None else live
        self._live = (Live(get_renderable=self._render, console=self.console,
                           refresh_per_second=4, transient=True) if use_live else None)

    def __enter__(self) -> LiveProgress:
        if self._live is not None:
            self._live.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.stop()

    def update(self, **fields: object) -> None:
        """Show the latest value of some fields (None leaves a field as it was)."""
        with self._lock:
            self._fields.update({k: v for k, v in fields.items() if v is not None})

    def note(self, text: str, severity: int = 6) -> None:
        """Print one message above the live line, coloured by severity."""
        style = _SEVERITY_STYLE.get(severity, "")
        self.console.print(Text(text, style=style), highlight=False)

    def _render(self) -> Text:
        with self._lock:
            f = dict(self._fields)
        parts = [f"[{f.get('phase', 'starting')}]"]
        if "waypoints" in f:
            parts.append(f"waypoint {f.get('waypoint', 1)}/{f['waypoints']}")
        if "captures_total" in f:
            parts.append(f"captures {f.get('captures_done', 0)}/{f['captures_total']}")
        distance = f.get("distance_m")
        if isinstance(distance, float) and math.isfinite(distance):
            parts.append(f"to target {distance:5.2f} m")
        battery = f.get("battery_percent")
        if isinstance(battery, float | int):
            parts.append(f"battery {battery:.0f} %")
        if "mode" in f:
            parts.append(f"mode {f['mode']}")
        return Text("  ".join(parts))


def summary_table(result: FlightResult) -> Table:
    """The end-of-flight table: one row per capture, then the totals."""
    table = Table(title=f"fly-mission: {result.outcome.value} ({result.autopilot})",
                  show_lines=False)
    for name in ("capture", "row", "image", "tries", "pos err (m)", "yaw err (deg)", "status"):
        table.add_column(name, justify="right" if name != "status" else "left")
    rows = [(c.index, c.row, str(c.image_index), str(c.attempts),
             "-" if c.position_error_m is None else f"{c.position_error_m:.3f}",
             "-" if c.yaw_error_rad is None else f"{math.degrees(c.yaw_error_rad):.2f}",
             "confirmed") for c in result.captures]
    rows += [(m.index, m.row, "-", "-", "-", "-", f"missing: {m.reason}")
             for m in result.missing]
    for index, row, *rest in sorted(rows, key=lambda r: r[0]):
        table.add_row(str(index + 1), str(row), *rest)
    done = len(result.captures)
    todo = result.planned_captures - result.skipped_captures
    table.caption = (f"{done}/{todo} captures confirmed"
                     + (f" ({result.skipped_captures} done earlier)"
                        if result.skipped_captures else "")
                     + f"; flight time {result.flight_time_s:.1f} s"
                     + ("" if result.max_cross_track_m is None else
                        f"; max cross-track {result.max_cross_track_m:.2f} m"
                        + (f" ({result.track_holds} holds)" if result.track_holds else ""))
                     + pitch_summary(result)
                     + f"; vehicle {result.vehicle_left}")
    return table


def pitch_summary(result: FlightResult) -> str:
    """``; worst pitch error 0.40 deg (row 7)`` over the captures the gimbal pointed."""
    errors = [(abs(c.pitch_measured_rad - c.pitch_commanded_rad), c.row)
              for c in result.captures
              if c.pitch_commanded_rad is not None and c.pitch_measured_rad is not None]
    if not errors:
        return ""
    worst, row = max(errors)
    return f"; worst pitch error {math.degrees(worst):.2f} deg (row {row})"


def print_summary(result: FlightResult, console: Console | None = None) -> None:
    """Print the summary table and the one-line outcome."""
    console = console or Console(stderr=True)
    if result.captures or result.missing:
        console.print(summary_table(result))
    style = "green" if result.outcome is Outcome.COMPLETED else "red"
    console.print(Text(f"{result.outcome.value}: {result.message}", style=style),
                  highlight=False)


def plain_console() -> Console:
    """A console on stderr that never emits control codes when it is not a terminal."""
    return Console(stderr=True, force_terminal=None, soft_wrap=True,
                   width=None if sys.stderr.isatty() else 120)
