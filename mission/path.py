"""The mission path: rows of pose, hover and capture mark, and its two file formats.

``path.csv`` (header ``x,y,z,yaw,hold_s,capture``) is what the planner writes and the
flight client reads. Positions are meters in the cloud's frame (z up); yaw is radians
counter-clockwise from +x, the direction the camera looks; ``hold_s`` is the hover
before the capture; ``capture`` is 1 where an image is taken, 0 on via-points. An
optional column ``tolerance_m`` (written by the planner from each capture's P7 and
clearance margins; an empty field or no column: the vehicle.yaml default) is how far the
vehicle may be off the pose before the photograph no longer serves the plan. Four optional
columns ``margin_along_m``, ``margin_up_m``, ``margin_depth_m``, ``margin_clear_m``
(together or not at all, mission/margins.py) split that tolerance per axis of the
camera, so an error is judged by the margin it actually spends. An optional
column ``pitch`` is the camera's pitch (rad, positive up, 0 horizontal); a file without it
means 0 everywhere, and it is written only when some pitch is not 0, so a level-camera
plan's file keeps its columns.

The thesis's MRS format is headerless ``x,y,z,yaw`` sampled every ``dt``: a run of
identical rows is a hover, and a hover of at least ``hold_s`` is a capture point. A
fifth column, when the first line has one, is the camera pitch (rad).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable
from dataclasses import KW_ONLY, dataclass
from pathlib import Path

from mission.errors import InputError, one_line
from mission.margins import COLUMNS as MARGIN_COLUMNS
from mission.margins import CaptureMargins

HEADER = ("x", "y", "z", "yaw", "hold_s", "capture")
OPTIONAL = ("tolerance_m", "pitch") + MARGIN_COLUMNS
"""Columns a file may add after ``HEADER``, each at most once, in any order."""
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
    _: KW_ONLY  # the optional columns by name only, so they cannot be swapped
    tolerance_m: float | None = None  # None: vehicle.yaml's capture_tolerance_m
    margins: CaptureMargins | None = None  # None: the scalar tolerance only
    pitch_rad: float = 0.0
    """Camera pitch, positive up (0: level)."""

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

    @property
    def pitched(self) -> tuple[int, ...]:
        """Row indices whose camera pitch is not 0 (a gimbal must point the camera)."""
        return tuple(i for i, row in enumerate(self.rows) if row.pitch_rad != 0.0)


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


def _tolerance(text: str, where: str, column: str = "tolerance_m") -> float | None:
    """An optional length field (``tolerance_m``, a margin): empty is None, else > 0."""
    if not text.strip():
        return None
    value = _number(text, where, column)
    if not 0 < value <= _MAX_TOLERANCE_M:
        raise InputError(f"{where}, column '{column}': {value:g} is outside (0, "
                         f"{_MAX_TOLERANCE_M:g}] m")
    return value


def _margins(values: dict[str, float | None], where: str) -> CaptureMargins | None:
    """A row's margin columns: all empty (or absent) is None, all given a margin."""
    given = [values.get(c) for c in MARGIN_COLUMNS]
    if all(v is None for v in given):
        return None
    if any(v is None for v in given):
        empty = next(c for c, v in zip(MARGIN_COLUMNS, given, strict=True) if v is None)
        raise InputError(f"{where}, column '{empty}': empty, but the row gives other "
                         "margins (all four or none)")
    return CaptureMargins(*given)


def _parse_fields(fields: list[str], where: str, columns: tuple[str, ...]
                  ) -> dict[str, float | None]:
    """One data row as {column: value}; ``tolerance_m`` and the margins may be empty
    (None)."""
    if len(fields) != len(columns):
        _parse_row(fields, where, columns)  # the column-count message
    lengths = ("tolerance_m",) + MARGIN_COLUMNS
    return {column: (_tolerance(text, where, column) if column in lengths
                     else _number(text, where, column))
            for text, column in zip(fields, columns, strict=True)}


def parse_path_csv(text: str, source: str) -> MissionPath:
    """Parse ``path.csv`` text; errors name ``source``, the line and the column."""
    rows: list[PathRow] = []
    header_seen = False
    columns = HEADER
    try:
        lines = list(_lines(text))
    except InputError as error:
        raise InputError(f"{source}: {error}") from None
    for number, fields in lines:
        where = f"{source}: line {number}"
        if not header_seen:
            columns = _header(tuple(f.strip() for f in fields), where)
            header_seen = True
            continue
        values = _parse_fields(fields, where, columns)
        x, y, z, yaw, hold, capture = (values[c] for c in HEADER)
        tolerance = values.get("tolerance_m")
        pitch = values.get("pitch", 0.0)
        if abs(pitch) > math.pi / 2:
            raise InputError(f"{where}, column 'pitch': {pitch:g} rad is outside "
                             "[-pi/2, pi/2]")
        if hold < 0 or hold > _MAX_HOLD_S:
            raise InputError(f"{where}, column 'hold_s': {hold:g} is outside [0, "
                             f"{_MAX_HOLD_S:g}] s")
        if capture not in (0.0, 1.0):
            raise InputError(f"{where}, column 'capture': must be 0 or 1, got {capture:g}")
        rows.append(PathRow(x, y, z, yaw, hold, capture == 1.0, tolerance_m=tolerance,
                            margins=_margins(values, where), pitch_rad=pitch))
    if not header_seen:
        raise InputError(f"{source}: empty file (expected the header {','.join(HEADER)})")
    if not rows:
        raise InputError(f"{source}: no rows after the header")
    return MissionPath(tuple(rows), source)


def _header(names: tuple[str, ...], where: str) -> tuple[str, ...]:
    """The file's columns: ``HEADER``, then optional ones, each known and at most once."""
    extra = names[len(HEADER):]
    if (names[:len(HEADER)] != HEADER or len(set(extra)) != len(extra)
            or not set(extra) <= set(OPTIONAL)):
        raise InputError(f"{where}: expected the header {','.join(HEADER)} (optionally "
                         f"followed by {','.join(OPTIONAL)}), got "
                         f"{one_line(','.join(names))[:80]}")
    margins = [c for c in MARGIN_COLUMNS if c in extra]
    if margins and len(margins) != len(MARGIN_COLUMNS):
        missing = next(c for c in MARGIN_COLUMNS if c not in extra)
        raise InputError(f"{where}: margin columns come together: no '{missing}'")
    return names


def read_path_csv(path: Path) -> MissionPath:
    """Read ``path.csv``."""
    return parse_path_csv(_read_text(path), str(path))


def format_path_csv(mission: MissionPath) -> str:
    """The text of ``path.csv`` (millimetre positions, microradian yaw and pitch); the
    ``tolerance_m`` column only when some row has one, the margins only when some row
    has them, ``pitch`` only when some row's pitch is not 0."""
    tolerances = any(r.tolerance_m is not None for r in mission.rows)
    margins = any(r.margins is not None for r in mission.rows)
    pitched = bool(mission.pitched)
    out = [",".join(HEADER + (("tolerance_m",) if tolerances else ())
                    + (MARGIN_COLUMNS if margins else ())
                    + (("pitch",) if pitched else ()))]
    for r in mission.rows:
        line = (f"{r.x_m:.4f},{r.y_m:.4f},{r.z_m:.4f},{r.yaw_rad:.6f},{r.hold_s:.3f},"
                f"{int(r.capture)}")
        if tolerances:
            line += "," + ("" if r.tolerance_m is None else f"{r.tolerance_m:.4f}")
        if margins:
            line += ("," * len(MARGIN_COLUMNS) if r.margins is None else
                     "".join(f",{v:.4f}" for v in r.margins.values()))
        if pitched:
            line += f",{r.pitch_rad:.6f}"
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
    samples: list[tuple[float, ...]] = []
    try:
        lines = list(_lines(text))
    except InputError as error:
        raise InputError(f"{source}: {error}") from None
    columns = ("x", "y", "z", "yaw") + (("pitch",) if lines and len(lines[0][1]) == 5
                                        else ())
    for number, fields in lines:
        samples.append(tuple(_parse_row(fields, f"{source}: line {number}", columns)))
    for number, values in zip((n for n, _ in lines), samples, strict=True):
        if len(values) == 5 and abs(values[4]) > math.pi / 2:
            raise InputError(f"{source}: line {number}, column 'pitch': {values[4]:g} rad "
                             "is outside [-pi/2, pi/2]")
    if not samples:
        raise InputError(f"{source}: no rows")
    rows: list[PathRow] = []
    i = 0
    while i < len(samples):
        j = i
        while j + 1 < len(samples) and samples[j + 1] == samples[i]:
            j += 1
        held_s = (j - i) * dt_s
        x, y, z, yaw = samples[i][:4]
        pitch = samples[i][4] if len(samples[i]) == 5 else 0.0
        capture = j > i and held_s >= hold_s - 1e-9
        rows.append(PathRow(x, y, z, yaw, held_s if capture else 0.0, capture,
                            pitch_rad=pitch))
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
