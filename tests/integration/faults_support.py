"""Helpers for the fault tests (issue 6): fly the real fly-mission against the real
sim-vehicle on loopback and read what *really* happened from the simulator's state log.

Every judgement is made on ``sim_state.jsonl`` (true pose, mode, armed, the camera's own
capture records), never on what the client believed; the client's ``flight.jsonl`` is
checked for being complete and for listing each capture exactly once.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path

import yaml

from tests.integration.conftest import free_udp_port, read_jsonl, stop

ROOT = Path(__file__).resolve().parents[2]
SMALL_PATH = Path(__file__).parent / "data" / "small_path.csv"
VEHICLE_YAML = ROOT / "configs" / "vehicle.yaml"
SPEEDUP = 20
SMALL_PATH_CAPTURE_ROWS = (1, 2, 3, 4)
EXIT_INTERRUPTED = 130


def vehicle_config(tmp_path: Path, **changes: object) -> Path:
    """A copy of configs/vehicle.yaml with ``changes`` applied, in ``tmp_path``."""
    data = yaml.safe_load(VEHICLE_YAML.read_text())
    data.update(changes)
    out = tmp_path / "vehicle.yaml"
    out.write_text(yaml.safe_dump(data))
    return out


def fly_cmd(log_dir: Path, *args: str, config: Path | None = None,
            path: Path = SMALL_PATH) -> list[str]:
    """The fly-mission command line (``python -m link.cli``)."""
    return [sys.executable, "-m", "link.cli", str(path), "--config",
            str(config or VEHICLE_YAML), "--log-dir", str(log_dir), *args]


def fly(tmp_path: Path, *args: str, config: Path | None = None, timeout_s: float = 40,
        path: Path = SMALL_PATH, log_dir: Path | None = None
        ) -> tuple[subprocess.CompletedProcess, Path]:
    """Run fly-mission to its end; returns (process, log dir)."""
    log_dir = log_dir or tmp_path / "log"
    done = subprocess.run(fly_cmd(log_dir, *args, config=config, path=path), cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout_s)
    return done, log_dir


def dry(*faults: str, speedup: float = SPEEDUP, seed: int = 1, ideal: bool = False
        ) -> list[str]:
    """``--dry-run`` arguments with a seed and the given fault flags; ``ideal``: the
    simulator hovers still with an exact estimate (sim-vehicle ``--ideal``; its default
    hovers as the real autopilot of its flavour does)."""
    return ["--dry-run", "--speedup", f"{speedup:g}", "--seed", str(seed), *faults,
            *(["--sim-arg=--ideal"] if ideal else [])]


def sim_cmd(port: int, state_log: Path, *args: str, speedup: float = SPEEDUP,
            config: Path | None = None, listen: bool = False) -> list[str]:
    """sim-vehicle sending to a client listening on ``udpin:127.0.0.1:port`` (or, with
    ``listen``, itself bound to that port for a ``udpout:`` client)."""
    link = f"{'udpin' if listen else 'udpout'}:127.0.0.1:{port}"
    return [sys.executable, "-m", "sim.cli", "--link", link,
            "--speedup", f"{speedup:g}", "--config", str(config or VEHICLE_YAML),
            "--state-log", str(state_log), *args]


# ------------------------------------------------------------------ the simulator's truth


def sim_log(log_dir_or_file: Path) -> list[dict]:
    """Records of sim_state.jsonl (given its directory or the file)."""
    path = log_dir_or_file
    if path.is_dir():
        path = path / "sim_state.jsonl"
    return read_jsonl(path)


def states(sim: list[dict]) -> list[dict]:
    return [r for r in sim if r["kind"] == "state"]


def images_taken(sim: list[dict]) -> list[dict]:
    """The camera's records of images really taken (result 1)."""
    return [r for r in sim if r["kind"] == "capture" and r["result"] == 1]


def sim_events(sim: list[dict], name: str) -> list[dict]:
    return [r for r in sim if r["kind"] == "event" and r.get("event") == name]


def final_state(sim: list[dict]) -> dict:
    got = states(sim)
    assert got, "the simulator logged no state"
    return got[-1]


def assert_landed_disarmed(sim: list[dict]) -> None:
    last = final_state(sim)
    assert not last["armed"] and last["on_ground"], (
        f"the vehicle ends {'armed' if last['armed'] else 'disarmed'}, "
        f"{'on the ground' if last['on_ground'] else 'in the air'} ({last['mode']})")


def assert_never_airborne_without_control(sim: list[dict], control_modes: Sequence[str]
                                          ) -> None:
    """Whenever the vehicle is in the air, it is in a control, hold or land mode."""
    safe = set(control_modes) | {"LOITER", "LAND", "HOLD", "RTL", "TAKEOFF", "GUIDED",
                                 "OFFBOARD", "AUTO.LOITER", "AUTO.LAND"}
    for r in states(sim):
        if not r["on_ground"]:
            assert r["mode"] in safe, f"t={r['t_s']}: airborne in {r['mode']}"


# ------------------------------------------------------------------ the client's log


def flight_records(log_dir: Path) -> list[dict]:
    """Every line of flight.jsonl, each of which must parse as a JSON object."""
    lines = (log_dir / "flight.jsonl").read_text(encoding="utf-8").splitlines()
    out = []
    for number, line in enumerate(lines, start=1):
        record = json.loads(line)  # raises: a torn or invalid record fails the test
        assert isinstance(record, dict), f"line {number} is not an object"
        out.append(record)
    return out


def logged_captures(records: list[dict]) -> list[dict]:
    return [r for r in records if r["event"] == "capture"]


def assert_each_capture_once(records: list[dict], rows: Sequence[int] = SMALL_PATH_CAPTURE_ROWS
                             ) -> None:
    counts = Counter(r["row"] for r in logged_captures(records))
    assert sorted(counts) == sorted(rows), f"captured rows {sorted(counts)} != {list(rows)}"
    assert all(n == 1 for n in counts.values()), f"a row logged twice: {counts}"


def unconfirmed_rows(records: list[dict]) -> dict[int, int | None]:
    """Rows the client reported triggered with an unknown outcome (the camera may hold
    their image) and never captured afterwards: row -> the trigger's sequence number (None
    where the log has none, e.g. mission mode)."""
    captured = {r["row"] for r in logged_captures(records)}
    rows: dict[int, int | None] = {}
    for r in records:
        if r.get("row") in captured:
            continue
        if r["event"] == "capture_unconfirmed" or (r["event"] == "capture_missing"
                                                   and r.get("unconfirmed")):
            rows[r["row"]] = r.get("sequence", rows.get(r["row"]))
    return rows


def assert_no_image_twice(sim: list[dict], records: list[dict]) -> None:
    """No photograph the client cannot account for, and none taken twice.

    Every logged capture is a distinct image the camera took; an image nobody logged is
    allowed only for a row the client reported unconfirmed (the flight ended, or the
    capture was given up, before its outcome was known), at most one per such row, and it
    carries that row's last trigger number where both logs have one."""
    taken = images_taken(sim)
    logged = logged_captures(records)
    indices = [r["image_index"] for r in logged]
    assert len(set(indices)) == len(indices), f"two captures logged one image: {indices}"
    by_index = {r["image_index"]: r for r in taken}
    assert set(indices) <= set(by_index), (
        f"logged images {sorted(set(indices) - set(by_index))} were never taken")
    extra = [r for r in taken if r["image_index"] not in set(indices)]
    open_rows = unconfirmed_rows(records)
    assert len(extra) <= len(open_rows), (
        f"camera took {len(taken)} images for {len(logged)} logged captures and "
        f"{len(open_rows)} reported unconfirmed (rows {sorted(open_rows)})")
    numbers = set(open_rows.values())
    if None not in numbers:
        for image in extra:
            assert image["seq"] is None or image["seq"] in numbers, (
                f"image {image['image_index']} (sequence {image['seq']}) belongs to no "
                f"unconfirmed row: {open_rows}")


# ------------------------------------------------------------------ processes


def wait_until(predicate: Callable[[], bool], timeout_s: float, what: str,
               period_s: float = 0.02) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(period_s)
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")


def log_has(log_dir: Path, predicate: Callable[[dict], bool]) -> bool:
    return any(predicate(r) for r in read_jsonl(log_dir / "flight.jsonl"))


def children_of(pid: int) -> list[int]:
    """Direct child pids of ``pid`` (from /proc)."""
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def pid_alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def popen(cmd: Sequence[str], stdout: Path | None = None) -> subprocess.Popen:
    out = open(stdout, "wb") if stdout is not None else subprocess.DEVNULL  # noqa: SIM115
    try:
        return subprocess.Popen(list(cmd), cwd=ROOT, stdin=subprocess.DEVNULL, stdout=out,
                                stderr=subprocess.STDOUT,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})
    finally:
        if stdout is not None:
            out.close()


__all__ = ["EXIT_INTERRUPTED", "ROOT", "SMALL_PATH", "SPEEDUP", "VEHICLE_YAML",
           "assert_each_capture_once", "assert_landed_disarmed",
           "assert_never_airborne_without_control", "assert_no_image_twice", "children_of",
           "dry", "final_state", "flight_records", "fly", "fly_cmd", "free_udp_port",
           "images_taken", "log_has", "logged_captures", "pid_alive", "popen",
           "sim_cmd", "sim_events", "sim_log", "states", "stop", "unconfirmed_rows",
           "vehicle_config",
           "wait_until"]
