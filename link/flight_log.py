"""The flight log: one JSON object per line, each written whole, flushed and fsync'd.

``flight.jsonl`` in the log directory gets a record per event as it happens (session
start and end, connection, mode changes, arming, landed state, STATUSTEXT warnings,
waypoints reached, and one ``"event": "capture"`` record per confirmed image with its
index, row, planned pose, actual pose and time). A killed client leaves every record
it wrote complete; a torn last line (power loss mid-write) is skipped on reading.
``flight.tlog`` beside it is the MAVLink telemetry log of every session (wire.py
writes it; sessions append, which the format allows).

``--resume`` reads the capture records back: ``done_capture_rows`` are the rows
already photographed.

A record is written and flushed to the operating system before ``event`` returns (a
killed client loses nothing it logged); the fsync that makes it survive a power loss
runs on a thread of its own, at once. It took 1.5-5 ms per record on the development
machine, in the flight's own thread: at ``--speedup 100`` each was 0.15-0.5 s of the
vehicle's clock, 20 s of a 160 s demo flight (docs/benchmarks.md).
"""

from __future__ import annotations

import datetime as dt
import json
import os
import threading
from pathlib import Path

from mission.errors import InputError

LOG_NAME = "flight.jsonl"
TLOG_NAME = "flight.tlog"


class FlightLog:
    """Appends event records to ``<log_dir>/flight.jsonl``."""

    def __init__(self, log_dir: Path) -> None:
        self.dir = Path(log_dir)
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            self._file = open(self.dir / LOG_NAME, "a", encoding="utf-8")  # noqa: SIM115
        except OSError as error:
            raise InputError(f"{log_dir}: cannot write the flight log: "
                             f"{error.strerror or error}") from None
        self._lock = threading.Lock()
        self._dirty = threading.Condition(self._lock)  # written since the last fsync
        self._unsynced = False
        self._closing = False
        self._syncer = threading.Thread(target=self._sync_loop, name="flight-log-fsync",
                                        daemon=True)
        self._syncer.start()

    @property
    def path(self) -> Path:
        """``flight.jsonl``."""
        return self.dir / LOG_NAME

    @property
    def tlog_path(self) -> Path:
        """``flight.tlog``."""
        return self.dir / TLOG_NAME

    def event(self, kind: str, /, **fields: object) -> dict:
        """Write one record ``{"event": kind, "wall_time": ..., **fields}``; return it."""
        record = {"event": kind,
                  "wall_time": dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")}
        record.update(fields)
        line = json.dumps(record, separators=(",", ":"), allow_nan=False,
                          default=_jsonable) + "\n"
        with self._lock:
            if self._file.closed:
                return record
            self._file.write(line)
            self._file.flush()
            self._unsynced = True
            self._dirty.notify()
        return record

    def _sync_loop(self) -> None:
        """fsync whatever was written, as soon as it was written, until close()."""
        while True:
            with self._lock:
                while not self._unsynced and not self._closing:
                    self._dirty.wait()
                if self._file.closed or (self._closing and not self._unsynced):
                    return
                self._unsynced = False
                fd = self._file.fileno()
            try:
                os.fsync(fd)  # outside the lock: event() goes on writing meanwhile
            except OSError:
                pass  # a closed or failing descriptor: close() syncs and reports

    def close(self) -> None:
        """Close the log (later records are dropped), after a last fsync."""
        with self._lock:
            self._closing = True
            self._dirty.notify()
        self._syncer.join(timeout=5.0)
        with self._lock:
            if not self._file.closed:
                self._file.flush()
                os.fsync(self._file.fileno())
                self._file.close()


def _jsonable(value: object) -> object:
    if hasattr(value, "__dataclass_fields__"):
        return {k: getattr(value, k) for k in value.__dataclass_fields__}
    if isinstance(value, tuple | set | frozenset):
        return list(value)
    return str(value)


def read_records(log_dir: Path) -> list[dict]:
    """Every complete record of ``<log_dir>/flight.jsonl`` (a torn last line is skipped)."""
    path = Path(log_dir) / LOG_NAME
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no flight log to resume from") from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot read: {error}") from None
    records = []
    lines = text.splitlines()
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            if number == len(lines):
                continue  # torn by a crash mid-write
            raise InputError(f"{path}: line {number}: not a JSON record") from None
        if isinstance(record, dict):
            records.append(record)
    return records


def done_capture_rows(records: list[dict], path_digest: str) -> set[int]:
    """Rows with a confirmed capture in sessions that flew the path ``path_digest``."""
    sessions = [r for r in records if r.get("event") == "session_start"]
    if not sessions:
        raise InputError("the flight log has no session to resume")
    digests = {r.get("path_sha256") for r in sessions}
    if path_digest not in digests:
        raise InputError("the flight log is of another path (its sha256 differs): resume "
                         "with the path it flew")
    return {int(r["row"]) for r in records
            if r.get("event") == "capture" and isinstance(r.get("row"), int)}
