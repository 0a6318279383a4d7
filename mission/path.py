"""The mission path: rows of pose, hover and capture mark, and its two file formats.

``path.csv`` (header ``x,y,z,yaw,hold_s,capture``) is what the planner writes and the
flight client reads. Positions are meters in the cloud's frame (z up); yaw is radians
counter-clockwise from +x, the direction the camera looks; ``hold_s`` is the hover
before the capture; ``capture`` is 1 where an image is taken, 0 on via-points. An
optional seventh column ``tolerance_m`` (written by the planner from each capture's P7
and clearance margins; an empty field or no column: the vehicle.yaml default) is how
far the vehicle may be off the pose before the photograph no longer serves the plan.

The thesis's MRS format is headerless ``x,y,z,yaw`` sampled every ``dt``: a run of
identical rows is a hover, and a hover of at least ``hold_s`` is a capture point.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from mission.errors import InputError, one_line

HEADER = ("x", "y", "z", "yaw", "hold_s", "capture")
OPTIONAL_COLUMNS = ("tolerance_m",)
"""Columns a path.csv may add after HEADER, in this order."""
_MAX_TOLERANCE_M = 100.0
_MAX_HOLD_S = 3600.0


@dataclass(frozen=True, slots=True)
class PathRow:
    """One row of the path, in the cloud frame."""

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    hold_s: float
    capture: bool
    tolerance_m: float | None = None  # None: vehicle.yaml's capture_tolerance_m

    @property
    def position_m(self) -> tuple[float, float, float]:
        """``(x_m, y_m, z_m)``."""
        return (self.x_m, self.y_m, self.z_m)


@dataclass(frozen=True, slots=True)
class MissionPath:
    """A whole path; ``source`` names the file it came from (for messages)."""

    rows: tuple[PathRow, ...]
    source: str = "<memory>"

    @property
    def captures(self) -> tuple[int, ...]:
        """Row indices where an image is taken, in tour order."""
        return tuple(i for i, row in enumerate(self.rows) if row.capture)


_SHOWN_CHARS = 40  # of a bad field in a message, so a message stays one short line


def _shown(text: str) -> str:
    text = text.strip()
    return repr(text) if len(text) <= _SHOWN_CHARS else repr(text[:_SHOWN_CHARS]) + "..."


def _number(text: str, where: str, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{where}, column '{column}': not a number: {_shown(text)}") from None
    if not math.isfinite(value):
        raise InputError(f"{where}, column '{column}': must be finite, got {_shown(text)}")
    return value


def _parse_row(fields: list[str], where: str, columns: tuple[str, ...]) -> list[float]:
    if len(fields) != len(columns):
        raise InputError(f"{where}: expected {len(columns)} columns "
                         f"({','.join(columns)}), got {len(fields)}")
    return [_number(text, where, column) for text, column in zip(fields, columns, strict=True)]


def _read_text(path: Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file (not UTF-8)") from None
    except OSError as error:
        raise InputError(f"{path}: cannot read: {error.strerror or error}") from None


def _lines(text: str) -> Iterable[tuple[int, list[str]]]:
    """Yield (line number, fields) for each non-blank line."""
    reader = csv.reader(io.StringIO(text))
    try:
        for fields in reader:
            # line_num counts physical lines, so a quoted field spanning lines keeps the
            # count right (the record is named by its last line).
            if fields and any(f.strip() for f in fields):
                yield reader.line_num, fields
    except csv.Error as error:
        raise InputError(f"line {reader.line_num}: malformed CSV: {error}") from None


def _tolerance(text: str, where: str) -> float | None:
    """The optional ``tolerance_m`` field: empty is None, else a positive length."""
    if not text.strip():
        return None
    value = _number(text, where, "tolerance_m")
    if not 0 < value <= _MAX_TOLERANCE_M:
        raise InputError(f"{where}, column 'tolerance_m': {value:g} is outside (0, "
                         f"{_MAX_TOLERANCE_M:g}] m")
    return value


def parse_path_csv(text: str, source: str) -> MissionPath:
    """Parse ``path.csv`` text; errors name ``source``, the line and the column."""
    rows: list[PathRow] = []
    header: tuple[str, ...] | None = None
    try:
        lines = list(_lines(text))
    except InputError as error:
        raise InputError(f"{source}: {error}") from None
    for number, fields in lines:
        where = f"{source}: line {number}"
        if header is None:
            names = tuple(f.strip() for f in fields)
            extra = names[len(HEADER):]
            if names[:len(HEADER)] != HEADER or extra != OPTIONAL_COLUMNS[:len(extra)]:
                raise InputError(f"{where}: expected the header {','.join(HEADER)}, got "
                                 f"{one_line(','.join(names))[:80]}")
            header = names
            continue
        tolerance = None
        if len(header) > len(HEADER) and len(fields) == len(header):
            tolerance = _tolerance(fields[len(HEADER)], where)
            fields = fields[:len(HEADER)]
        elif len(fields) != len(header):
            _parse_row(fields, where, header)  # the column-count message
        x, y, z, yaw, hold, capture = _parse_row(fields, where, HEADER)
        if hold < 0 or hold > _MAX_HOLD_S:
            raise InputError(f"{where}, column 'hold_s': {hold:g} is outside [0, "
                             f"{_MAX_HOLD_S:g}] s")
        if capture not in (0.0, 1.0):
            raise InputError(f"{where}, column 'capture': must be 0 or 1, got {capture:g}")
        rows.append(PathRow(x, y, z, yaw, hold, capture == 1.0, tolerance))
    if header is None:
        raise InputError(f"{source}: empty file (expected the header {','.join(HEADER)})")
    if not rows:
        raise InputError(f"{source}: no rows after the header")
    return MissionPath(tuple(rows), source)


def read_path_csv(path: Path) -> MissionPath:
    """Read ``path.csv``."""
    return parse_path_csv(_read_text(path), str(path))


def format_path_csv(mission: MissionPath) -> str:
    """The text of ``path.csv`` (millimetre positions, microradian yaw); the
    ``tolerance_m`` column only when some row has one."""
    tolerances = any(r.tolerance_m is not None for r in mission.rows)
    out = [",".join(HEADER + (OPTIONAL_COLUMNS[:1] if tolerances else ()))]
    for r in mission.rows:
        line = (f"{r.x_m:.4f},{r.y_m:.4f},{r.z_m:.4f},{r.yaw_rad:.6f},{r.hold_s:.3f},"
                f"{int(r.capture)}")
        if tolerances:
            line += "," + ("" if r.tolerance_m is None else f"{r.tolerance_m:.4f}")
        out.append(line)
    return "\n".join(out) + "\n"


def write_path_csv(path: Path, mission: MissionPath) -> None:
    """Write ``path.csv`` (the caller writes into a temporary directory, then renames)."""
    Path(path).write_text(format_path_csv(mission), encoding="utf-8")


def parse_padded(text: str, source: str, dt_s: float, hold_s: float) -> MissionPath:
    """Parse the thesis's padded ``x,y,z,yaw`` format sampled every ``dt_s``.

    A run of identical rows lasting at least ``hold_s`` becomes one capture row whose
    ``hold_s`` is the run's duration; other rows become via-points.
    """
    if not (dt_s > 0 and math.isfinite(dt_s)):
        raise InputError(f"{source}: dt must be a positive number of seconds, got {dt_s}")
    columns = ("x", "y", "z", "yaw")
    samples: list[tuple[float, ...]] = []
    try:
        lines = list(_lines(text))
    except InputError as error:
        raise InputError(f"{source}: {error}") from None
    for number, fields in lines:
        samples.append(tuple(_parse_row(fields, f"{source}: line {number}", columns)))
    if not samples:
        raise InputError(f"{source}: no rows")
    rows: list[PathRow] = []
    i = 0
    while i < len(samples):
        j = i
        while j + 1 < len(samples) and samples[j + 1] == samples[i]:
            j += 1
        held_s = (j - i) * dt_s
        x, y, z, yaw = samples[i]
        capture = j > i and held_s >= hold_s - 1e-9
        rows.append(PathRow(x, y, z, yaw, held_s if capture else 0.0, capture))
        i = j + 1
    return MissionPath(tuple(rows), source)


def read_padded(path: Path, dt_s: float, hold_s: float) -> MissionPath:
    """Read the thesis's padded format (see ``parse_padded``)."""
    return parse_padded(_read_text(path), str(path), dt_s, hold_s)


def read_any(path: Path, dt_s: float | None, hold_s: float) -> MissionPath:
    """Read ``path.csv``, or the padded format when ``dt_s`` is given or no header is found."""
    text = _read_text(path)
    first = next((line for line in text.splitlines() if line.strip()), "")
    if dt_s is None and first.replace(" ", "").startswith("x,"):
        return parse_path_csv(text, str(path))
    if dt_s is None:
        raise InputError(f"{path}: line 1: no header {','.join(HEADER)}; for the padded "
                         "x,y,z,yaw format give --dt")
    return parse_padded(text, str(path), dt_s, hold_s)
