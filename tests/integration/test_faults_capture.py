"""Captures under faults (issue 6): a failing camera is retried at the same pose, a
capture that never succeeds is recorded as missing (continue or abort per config), and a
confirmation lost on the way (camera fault or link outage) never doubles a photograph."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from mission.frames import Alignment, CloudPose
from mission.path import read_path_csv
from tests.integration.faults_support import (
    SMALL_PATH,
    SMALL_PATH_CAPTURE_ROWS,
    assert_each_capture_once,
    assert_landed_disarmed,
    assert_no_image_twice,
    dry,
    flight_records,
    fly,
    logged_captures,
    sim_events,
    sim_log,
    vehicle_config,
)

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 45
SAME_POSE_M = 0.2


def _planned_ned(row_index: int):
    path = read_path_csv(SMALL_PATH)
    align = Alignment.for_path(path.rows[0].position_m, 1.5, None, 0.0)
    row = path.rows[row_index]
    return align.to_ned(CloudPose(row.x_m, row.y_m, row.z_m, row.yaw_rad))


def test_camera_that_always_fails_is_retried_at_the_pose_then_missing(tmp_path: Path):
    """Every shot fails (p = 1: failed or confirmation lost). Failed shots are retried at
    the same pose; a lost confirmation is recovered by index, never re-shot.

    An ideal vehicle (--ideal): "the same pose" is judged on the true pose within
    SAME_POSE_M, which a wandering hover (0.3 m on the PX4 flavour) would blur; the test
    is about the camera's faults, not the hover."""
    config = vehicle_config(tmp_path, capture_retries=2, on_missing_capture="continue",
                            capture_passes=0)  # in-place retries only (second chances: below)
    done, log_dir = fly(tmp_path, *dry("--camera-fail", "1.0", seed=5, ideal=True),
                        config=config)
    records = flight_records(log_dir)
    sim = sim_log(log_dir)
    shots = [r for r in sim if r["kind"] == "capture"]
    captured = logged_captures(records)
    missing = [r for r in records if r["event"] == "capture_missing"]
    assert len(captured) + len(missing) == 4, "every capture row either confirmed or missing"
    assert done.returncode == (0 if not missing else 1), done.stderr
    for r in missing:
        assert f"row {r['row']}" in done.stdout + done.stderr, "the summary lists it"
    # each capture row: at most retries + 1 shots, all at the planned pose
    by_row: dict[int, list[dict]] = {}
    for shot in shots:
        want = min((1, 2, 3, 4), key=lambda i: math.dist(
            (shot["north_m"], shot["east_m"], shot["down_m"]),
            (_planned_ned(i).north_m, _planned_ned(i).east_m, _planned_ned(i).down_m)))
        by_row.setdefault(want, []).append(shot)
        ned = _planned_ned(want)
        assert math.dist((shot["north_m"], shot["east_m"], shot["down_m"]),
                         (ned.north_m, ned.east_m, ned.down_m)) < SAME_POSE_M
    assert all(len(v) <= 3 for v in by_row.values()), {k: len(v) for k, v in by_row.items()}
    assert any(len(v) > 1 for v in by_row.values()), "some capture was retried"
    assert_no_image_twice(sim, records)  # a lost confirmation was fetched, not re-shot
    assert_landed_disarmed(sim)


def test_missing_capture_continues_or_aborts_per_config(tmp_path: Path):
    """No retries and a camera failing every shot: 'continue' flies every row and lists
    the missing ones; 'abort' stops at the first and lands."""
    results = {}
    for policy in ("continue", "abort"):
        sub = tmp_path / policy
        sub.mkdir()
        config = vehicle_config(sub, capture_retries=0, on_missing_capture=policy,
                                capture_passes=0)
        done, log_dir = fly(sub, *dry("--camera-fail", "1.0", seed=2), config=config)
        results[policy] = (done, flight_records(log_dir), sim_log(log_dir))
    done, records, sim = results["continue"]
    missing = [r for r in records if r["event"] == "capture_missing"]
    assert done.returncode == 1 and missing, done.stderr
    waypoints = {r["row"] for r in records if r["event"] == "waypoint"}
    assert waypoints == {0, 1, 2, 3, 4}, "continue: every row flown"
    assert "missing at rows" in done.stderr
    assert_no_image_twice(sim, records)
    assert_landed_disarmed(sim)
    done, records, sim = results["abort"]
    missing = [r for r in records if r["event"] == "capture_missing"]
    assert done.returncode == 1 and len(missing) == 1, done.stderr
    assert "on_missing_capture is abort" in done.stderr
    first_missing = missing[0]["row"]
    waypoints = {r["row"] for r in records if r["event"] == "waypoint"}
    assert max(waypoints) == first_missing, "abort: nothing flown after the missing one"
    assert_landed_disarmed(sim)


def _still_missing_at(records: list[dict], end: int) -> list[int]:
    """Capture rows recorded missing (retakeable: not unconfirmed) and not captured in
    ``records[:end]``: what a second chance starting at ``end`` must revisit."""
    missed: dict[int, bool] = {}
    for r in records[:end]:
        if r["event"] == "capture_missing":
            missed[r["row"]] = bool(r["unconfirmed"])
        elif r["event"] == "capture":
            missed.pop(r["row"], None)
    return sorted(row for row, unconfirmed in missed.items() if not unconfirmed)


def test_missing_captures_get_a_second_chance_before_home(tmp_path: Path):
    """No retries at the pose, half the shots failing: what is still missing after the
    rows is flown to again along the path and retaken; a row is logged captured once,
    and the camera holds one image per logged capture. Every judgement is on the facts
    of one run: retries are timed, so two runs of one seed need not miss the same rows.
    An ideal vehicle (--ideal): the misses come from the camera faults alone."""
    runs = {}
    for passes in (0, 2):
        sub = tmp_path / f"passes{passes}"
        sub.mkdir()
        config = vehicle_config(sub, capture_retries=0, capture_passes=passes)
        done, log_dir = fly(sub, *dry("--camera-fail", "0.5", seed=1, ideal=True),
                            config=config)
        records = flight_records(log_dir)
        sim = sim_log(log_dir)
        assert_no_image_twice(sim, records)
        assert_landed_disarmed(sim)
        captured = {r["row"] for r in logged_captures(records)}
        assert_each_capture_once(records, rows=sorted(captured))
        never = set(SMALL_PATH_CAPTURE_ROWS) - captured
        reasons = {r["row"]: r["reason"] for r in records if r["event"] == "capture_missing"}
        for row in never:  # reported missing with its reason, and in the summary
            assert reasons.get(row), f"row {row}: neither captured nor reported missing"
            assert f"row {row}" in done.stderr, done.stderr
        assert done.returncode == (1 if never else 0), done.stderr
        runs[passes] = (records, captured)
    records, _ = runs[0]
    assert not [r for r in records if r["event"] == "revisit"], "passes 0: no second chance"
    records, captured = runs[2]
    at = [i for i, r in enumerate(records) if r["event"] == "revisit"]
    # the camera's first draw at this seed fails row 1's first shot in every run
    assert at, "seed 1 at p = 0.5 misses a capture in the first pass"
    for i in at:
        assert records[i]["rows"] == _still_missing_at(records, i), records[i]
        assert records[i]["rows"], "a pass revisits something"
    # every revisited row was tried again: a capture or a new miss after the revisit
    tried = {r["row"] for r in records[at[0]:] if r["event"] in ("capture", "capture_missing")}
    assert set(records[at[0]]["rows"]) <= tried
    # a revisit's window is revisit_window_s (24 s), the first pass's capture_window_s
    first = {r["window_s"] for r in records[:at[0]] if r["event"] == "capture"}
    again = {r["window_s"] for r in records[at[0]:] if r["event"] == "capture"
             and r["row"] in records[at[0]]["rows"]}
    assert first == {16.0} and again <= {24.0}, (first, again)
    # the revisit flew back along the path's own rows only: every waypoint is a row
    order = [r["row"] for r in records if r["event"] == "waypoint"]
    assert all(abs(a - b) <= 1 for a, b in zip(order, order[1:], strict=False))


@pytest.mark.parametrize("seed", [3, 8])
def test_lost_confirmations_and_outages_never_double_a_photo(tmp_path: Path, seed: int):
    """Confirmations lost by the camera (p = 0.5) and two 2.5 s link outages across the
    capture rows, with packet loss: each capture row is logged once and the camera holds
    one image per logged capture, plus at most one for a row reported unconfirmed."""
    done, log_dir = fly(tmp_path, *dry("--camera-fail", "0.5", "--loss", "0.1",
                                       "--outage", "21:2.5", "--outage", "29:2.5", seed=seed))
    records = flight_records(log_dir)
    sim = sim_log(log_dir)
    assert done.returncode in (0, 1), done.stderr
    assert_no_image_twice(sim, records)
    # missing at the end: a row missed once may have been retaken (second chances)
    missing = ({r["row"] for r in records if r["event"] == "capture_missing"}
               - {r["row"] for r in logged_captures(records)})
    captured = sorted({r["row"] for r in logged_captures(records)})
    assert_each_capture_once(records, rows=captured)
    if records[-1]["outcome"] not in ("link_lost", "refused"):
        # only the vehicle's own failsafe (an outage during the climb on a loaded
        # machine: the outages are on the simulator's clock) or a vehicle that stopped
        # answering mode changes (a client starved at 20x: PX4's offboard-loss hold)
        # may leave rows unflown
        assert captured == [r for r in (1, 2, 3, 4) if r not in missing], records[-1]
    assert_landed_disarmed(sim)
    if done.returncode == 0:
        assert len(logged_captures(records)) == 4
    # the recovery path was exercised: a re-requested confirmation or a same-number retry
    recovered = (sim_events(sim, "capture_repeat")
                 + [r for r in sim_events(sim, "command") if r["command"] == 512
                    and r["params"][0] == 263])
    events = [r["event"] for r in records]
    assert recovered or "link_lost" in events
