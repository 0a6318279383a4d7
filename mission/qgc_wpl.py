"""The ``QGC WPL 110`` text mission (``.waypoints``), written and read.

First line ``QGC WPL 110``; then one item per line, twelve tab-separated fields: INDEX,
CURRENT_WP, COORD_FRAME, COMMAND, PARAM1-4, PARAM5/X/LATITUDE, PARAM6/Y/LONGITUDE,
PARAM7/Z/ALTITUDE, AUTOCONTINUE (mavlink.io, file_formats). Line 0 is home, as
ArduPilot's ground stations write it: frame 0 (absolute altitude), command 16.
"""

from __future__ import annotations

import math

from mission.errors import InputError
from mission.items import Command, Frame, MissionItem, MissionPlan

HEADER = "QGC WPL 110"
_FIELDS = 12


def _text(value: float, digits: int) -> str:
    return "nan" if not math.isfinite(value) else f"{value:.{digits}f}"


def _line(index: int, item: MissionItem, current: bool) -> str:
    p = item.params
    fields = [str(index), str(int(current)), str(int(item.frame)), str(int(item.command))]
    fields += [_text(v, 6) for v in p[:4]]
    fields += [_text(p[4], 9), _text(p[5], 9), _text(p[6], 4), str(int(item.autocontinue))]
    return "\t".join(fields)


def format_waypoints(plan: MissionPlan) -> str:
    """The ``.waypoints`` text of ``plan`` (home on line 0)."""
    lat, lon, alt = plan.home_lla
    home = MissionItem(Command.NAV_WAYPOINT, Frame.GLOBAL, (0, 0, 0, 0, lat, lon, alt))
    lines = [HEADER, _line(0, home, True)]
    lines += [_line(i + 1, item, False) for i, item in enumerate(plan.items)]
    return "\n".join(lines) + "\n"


def parse_waypoints(text: str, source: str, autopilot: str = "ardupilot",
                    altitude_datum: str = "amsl") -> tuple[MissionPlan, tuple[str, ...]]:
    """Read ``.waypoints`` text: the mission (line 0 is home) and a label per item."""
    lines = [(n, line) for n, line in enumerate(text.splitlines(), start=1) if line.strip()]
    if not lines or lines[0][1].strip() != HEADER:
        raise InputError(f"{source}: line 1: expected '{HEADER}'")
    rows = []
    for number, line in lines[1:]:
        fields = line.strip().split("\t")
        where = f"{source}: line {number}"
        if len(fields) != _FIELDS:
            raise InputError(f"{where}: expected {_FIELDS} tab-separated fields, got "
                             f"{len(fields)}")
        try:
            index, _, frame, command = (int(f) for f in fields[:4])
            values = tuple(float(f) for f in fields[4:11])
            autocontinue = int(fields[11])
        except ValueError:
            raise InputError(f"{where}: a field is not a number") from None
        if index != len(rows):
            raise InputError(f"{where}: INDEX {index}, expected {len(rows)}")
        rows.append((number, MissionItem(command, frame, values, bool(autocontinue))))
    if not rows:
        raise InputError(f"{source}: no home line (line 0) and no items")
    home = rows[0][1].params
    labels = tuple(f"line {n} (INDEX {i + 1})" for i, (n, _) in enumerate(rows[1:]))
    plan = MissionPlan(home_lla=(home[4], home[5], home[6]),
                       items=tuple(item for _, item in rows[1:]), autopilot=autopilot,
                       altitude_datum=altitude_datum)
    return plan, labels
