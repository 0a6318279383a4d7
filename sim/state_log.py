"""--state-log: JSONL of what really happened (true pose, mode, armed, captures).

Tests and the flight-client developer check this instead of the telemetry a client saw.
Each line is one complete JSON object, written whole and flushed, so a killed simulator
leaves a valid file.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import IO


def _clean(value: object) -> object:
    """JSON has no NaN: non-finite floats become null, also inside lists and dicts."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return value


class StateLog:
    """Appends records; every record has kind, t_s (simulated) and time_boot_ms."""

    def __init__(self, path: Path | None) -> None:
        self._file: IO[str] | None = None
        if path is not None:
            self._file = path.open("w", encoding="utf-8")

    @property
    def enabled(self) -> bool:
        """False when no --state-log was given."""
        return self._file is not None

    def write(self, kind: str, t_s: float, **fields: object) -> None:
        """One line, flushed."""
        if self._file is None:
            return
        record = {"kind": kind, "t_s": round(t_s, 4), "time_boot_ms": int(t_s * 1000)}
        record.update({k: _clean(v) for k, v in fields.items()})
        self._file.write(json.dumps(record, separators=(",", ":")) + "\n")
        self._file.flush()

    def close(self) -> None:
        """Close the file."""
        if self._file is not None:
            self._file.close()
            self._file = None
