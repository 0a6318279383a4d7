"""fly-mission against the real autopilots: ArduPilot Copter SITL and PX4 SIH (issue 9).

Each autopilot gets one SITL with a camera for the flights (mission, Ctrl-C, SIGKILL and
--resume in the air, flown one after the other on the same vehicle, each starting and
ending on the ground) and one without (the pre-flight refusal). Assertions about where
the vehicle was are made on the SITL's own telemetry as fly-mission's .tlog recorded it,
not on what the client concluded. Skips, saying so, when ../shared/sitl is absent.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator
from itertools import pairwise
from pathlib import Path

import pytest
import yaml

from link.tracking import cross_track_m
from mission.frames import Alignment, CloudPose
from mission.path import read_path_csv
from tests.integration.faults_support import (
    EXIT_INTERRUPTED,
    flight_records,
    fly_cmd,
    log_has,
    logged_captures,
    popen,
    stop,
    wait_until,
)
from tests.integration.sitl import (
    Sitl,
    TlogTrack,
    read_tlog,
    running_sitl,
    set_param,
    skip_without_sitl,
)

pytestmark = [pytest.mark.integration, skip_without_sitl()]
TEST_TIMEOUT_S = 300  # PX4 SIH lockstep slows to 2-3x real time on a loaded machine

ROOT = Path(__file__).resolve().parents[2]
SITL_PATH = Path(__file__).parent / "data" / "sitl_path.csv"
VEHICLE_YAML = ROOT / "configs" / "vehicle.yaml"
CAPTURE_ROWS = (1, 2, 3, 4, 5, 6)
SLOTS = {"ardupilot": (0, 1), "px4": (2, 3)}  # (with camera, without) instance offsets

PLANNED_TOLERANCE_M = {"ardupilot": 0.15, "px4": 0.9}
"""How far the SITL's own telemetry at a capture may be from the planned geometry: a few
cm on ArduPilot (its SITL hovers within mm); on PX4 SIH the estimate wanders 0.14-0.43 m
per axis in hover (docs/simulator.md), and the difference of two captures doubles it."""
SPEED_TOLERANCE_M_S = {"ardupilot": 0.15, "px4": 0.7}
BOOKKEEPING_TOLERANCE_M = 0.08
"""The client's recorded capture pose vs the SITL's LOCAL_POSITION_NED at that moment:
the same estimate, a few messages apart."""


def _fly_args(sitl: Sitl) -> list[str]:
    return ["--link", sitl.link, "--autopilot", sitl.autopilot]


def _client_help() -> str:
    return subprocess.run([sys.executable, "-m", "link.cli", "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=30).stdout


HAS_CAMERA_CHECK = "--no-camera-check" in _client_help()


@pytest.fixture(scope="module", params=["ardupilot", "px4"])
def sitl(request: pytest.FixtureRequest) -> Iterator[Sitl]:
    """One real SITL with a camera per autopilot, shared by the flights of this module."""
    with running_sitl(request.param, SLOTS[request.param][0]) as s:
        yield s


def _assert_captures_match_telemetry(log_dir: Path, autopilot: str, rows: tuple[int, ...]
                                     ) -> None:
    """Every capture confirmed once, and the SITL's own telemetry at each capture matches
    the plan's geometry, the client's record, and shows the vehicle at rest."""
    records = flight_records(log_dir)
    captures = logged_captures(records)
    assert Counter(c["row"] for c in captures) == Counter(rows), "each capture exactly once"
    path = read_path_csv(SITL_PATH)
    vehicle = yaml.safe_load(VEHICLE_YAML.read_text())
    align = Alignment.for_path(path.rows[0].position_m, vehicle["takeoff_height_m"], None,
                               math.radians(vehicle["heading_deg"]))
    track = TlogTrack(read_tlog(log_dir / "flight.tlog"))
    assert track.confirmations() >= len(rows), "the autopilot confirmed every photograph"
    first = None
    for c in sorted(captures, key=lambda c: c["row"]):
        got = track.at(c["time_s"])
        planned = align.to_ned(CloudPose(**_pose(c["planned"])))
        recorded = align.to_ned(CloudPose(**_pose(c["actual"])))
        if first is None:
            first = (got, planned, recorded)
            continue
        d_got = [a - b for a, b in zip(got.position, first[0].position, strict=True)]
        d_plan = [a - b for a, b in zip(_ned(planned), _ned(first[1]), strict=True)]
        d_rec = [a - b for a, b in zip(_ned(recorded), _ned(first[2]), strict=True)]
        assert math.dist(d_got, d_plan) < PLANNED_TOLERANCE_M[autopilot], (
            f"row {c['row']}: telemetry {d_got} vs plan {d_plan}")
        assert math.dist(d_got, d_rec) < BOOKKEEPING_TOLERANCE_M, (
            f"row {c['row']}: telemetry {d_got} vs the client's record {d_rec}")
        assert got.speed_m_s < SPEED_TOLERANCE_M_S[autopilot], (
            f"row {c['row']}: moving at {got.speed_m_s:.2f} m/s")


def _pose(p: dict) -> dict:
    return {"x_m": p["x_m"], "y_m": p["y_m"], "z_m": p["z_m"], "yaw_rad": p["yaw_rad"]}


def _ned(p) -> tuple[float, float, float]:
    return (p.north_m, p.east_m, p.down_m)


def _assert_landed(log_dir: Path) -> None:
    track = TlogTrack(read_tlog(log_dir / "flight.tlog"))
    assert not track.last_armed(), "the SITL's last heartbeat says disarmed"
    assert track.last_landed_state() == 1, "the SITL's last EXTENDED_SYS_STATE says on ground"


@pytest.fixture(scope="module")
def sitl_flight(sitl: Sitl, tmp_path_factory: pytest.TempPathFactory
                ) -> tuple[subprocess.CompletedProcess, Path]:
    """The mission flown once on the module's real SITL: fly-mission's result and log dir."""
    tmp = tmp_path_factory.mktemp(f"sitl-{sitl.autopilot}")
    log_dir = tmp / "log"
    done = subprocess.run(
        fly_cmd(log_dir, *_fly_args(sitl), config=VEHICLE_YAML,
                path=SITL_PATH), cwd=ROOT, capture_output=True, text=True, timeout=240)
    return done, log_dir


def test_mission_every_capture_confirmed_on_the_real_autopilot(sitl: Sitl, sitl_flight):
    done, log_dir = sitl_flight
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    n = len(CAPTURE_ROWS)
    assert f"{n}/{n} captures confirmed" in done.stdout + done.stderr
    _assert_captures_match_telemetry(log_dir, sitl.autopilot, CAPTURE_ROWS)
    _assert_landed(log_dir)


CROSS_TRACK_BOUND_M = {"ardupilot": 0.15}
"""How far the SITL's own LOCAL_POSITION_NED may stray from the planned polyline between
the first row and the last. ArduPilot SITL with the jerk-limited reference and position +
velocity + acceleration setpoints: 0.09-0.11 m on this path, 0.06-0.10 m on the demo
mission (its hover alone 0.04-0.07 m from the setpoint); position-only setpoints on the
trapezoid: 0.28 m. 0.15 m is half of that, 0.04 m above the worst seen. PX4 SIH's hover
wanders 0.3-0.9 m from a fixed setpoint (docs/flying.md, "Tracking"), more than any
tracking error: not bounded here."""
CLOCK_LEAD_LIMIT_S = 1.0
STREAM_GAP_LIMIT_S = 0.25
"""The bound needs setpoints on the vehicle's time. A loaded machine breaks that two
ways at 10x: the client's estimate of the SITL's clock runs ahead of a SITL slowed below
its speed-up (seen at load 9-12 on 2 cores: 2.0-2.5 s ahead, then 0.09-0.30 m off), and
the stream stalls (a 48 ms stall of the client is 0.48 s of vehicle time, over which
ArduPilot extrapolates the last target's velocity and acceleration; seen at load 14:
0.21 m off). Then the flight says nothing about tracking and the check is skipped,
saying so; with the clock within 1 s and no gap over 0.25 s (5 periods): 0.09-0.11 m."""


def _distance_to_path_m(point: tuple[float, float, float],
                        polyline: list[tuple[float, float, float]]) -> float:
    return min(cross_track_m(point, a, b) for a, b in pairwise(polyline))


def _setpoint_timing_s(messages: list, start_s: float, end_s: float
                       ) -> tuple[float, float]:
    """In [start, end] of vehicle time: the largest lead of the setpoints' time_boot_ms
    (the client's estimate of the vehicle's clock) over the newest LOCAL_POSITION_NED
    heard before each was sent, and the largest gap between two setpoints."""
    newest = previous = None
    lead = gap = 0.0
    for m in messages:  # in the order the client wrote them
        if m.get_type() == "LOCAL_POSITION_NED" and m.get_srcSystem() != 255:
            newest = m.time_boot_ms / 1000.0
        elif m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            sent = m.time_boot_ms / 1000.0
            if newest is not None and start_s <= newest <= end_s:
                lead = max(lead, sent - newest)
                if previous is not None:
                    gap = max(gap, sent - previous)
            previous = sent
    return lead, gap


def test_track_stays_on_the_planned_path(sitl: Sitl, sitl_flight):
    """The SITL's own position telemetry against the planned polyline, from the first
    row reached to the last row's waypoint."""
    bound = CROSS_TRACK_BOUND_M.get(sitl.autopilot)
    if bound is None:
        pytest.skip(f"{sitl.autopilot}: hover wander exceeds any tracking error")
    done, log_dir = sitl_flight
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    records = flight_records(log_dir)
    start = next(r["time_s"] for r in records if r["event"] == "takeoff_done")
    end = max(r["time_s"] for r in records if r["event"] == "waypoint")
    messages = read_tlog(log_dir / "flight.tlog")
    lead, gap = _setpoint_timing_s(messages, start, end)
    if lead > CLOCK_LEAD_LIMIT_S or gap > STREAM_GAP_LIMIT_S:
        pytest.skip(f"machine too loaded to measure tracking: the client's clock ran "
                    f"{lead:.2f} s ahead of the SITL's, setpoints {gap:.2f} s apart")
    path = read_path_csv(SITL_PATH)
    vehicle = yaml.safe_load(VEHICLE_YAML.read_text())
    align = Alignment.for_path(path.rows[0].position_m, vehicle["takeoff_height_m"], None,
                               math.radians(vehicle["heading_deg"]))
    polyline = [_ned(align.to_ned(CloudPose(r.x_m, r.y_m, r.z_m, r.yaw_rad)))
                for r in path.rows]
    flown = [s for s in TlogTrack(messages).samples if start <= s.t_s <= end]
    assert len(flown) > 100, "the SITL's own position telemetry over the mission"
    worst = max(flown, key=lambda s: _distance_to_path_m(s.position, polyline))
    off = _distance_to_path_m(worst.position, polyline)
    assert off <= bound, f"{off:.3f} m off the planned path at t = {worst.t_s:.1f} s"


def test_guided_timeout_set_before_arming(sitl: Sitl, sitl_flight):
    """ArduPilot with feed-forward setpoints: the SITL itself reports GUID_TIMEOUT at
    guided_timeout_s before it first reports armed (a stalled link then stops it within
    0.25 s instead of flying on for 3 s: docs/flying.md, "Tracking")."""
    if sitl.autopilot != "ardupilot":
        pytest.skip("PX4 does not extrapolate its offboard target")
    _, log_dir = sitl_flight
    vehicle = yaml.safe_load(VEHICLE_YAML.read_text())
    want = vehicle["guided_timeout_s"]
    confirmed = armed = None
    for i, m in enumerate(read_tlog(log_dir / "flight.tlog")):
        if m.get_srcSystem() == 255 or m.get_srcComponent() != 1:
            continue
        if (m.get_type() == "PARAM_VALUE" and m.param_id == "GUID_TIMEOUT"
                and math.isclose(m.param_value, want, abs_tol=1e-6) and confirmed is None):
            confirmed = i
        if (m.get_type() == "HEARTBEAT" and armed is None and m.type != 6
                and m.base_mode & 128):
            armed = i
    assert confirmed is not None, f"the SITL never reported GUID_TIMEOUT = {want}"
    assert armed is not None and confirmed < armed, "GUID_TIMEOUT set before arming"


def test_ctrl_c_mid_mission_lands(sitl: Sitl, tmp_path: Path):
    log_dir = tmp_path / "log"
    client = popen(fly_cmd(log_dir, *_fly_args(sitl), config=VEHICLE_YAML,
                           path=SITL_PATH), stdout=tmp_path / "out")
    try:
        wait_until(lambda: log_has(log_dir, lambda r: r["event"] == "capture"), 150,
                   "the first capture")
        client.send_signal(signal.SIGINT)
        code = client.wait(timeout=120)
    finally:
        stop(client)
    assert code == EXIT_INTERRUPTED, (tmp_path / "out").read_text()[-3000:]
    records = flight_records(log_dir)
    assert records[-1]["event"] == "session_end" and records[-1]["outcome"] == "interrupted"
    _assert_landed(log_dir)


HOLD_BEFORE_RESUME_S = 10.0
"""Simulated s between the kill and --resume: PX4 is in Hold (COM_OF_LOSS_T: 4 s at 8x)."""
LOSS_ACTION_HOLD = {"px4": ("COM_OBL_RC_ACT", 5)}
"""PX4's factory offboard-loss action (0, position mode) needs RC; without one PX4 lands
within seconds (SITL: disarmed 8 simulated s after the kill). Hold (5) hovers until
--resume (seen for 190 simulated s). ArduPilot's GUIDED holds at factory settings."""


def test_sigkill_in_the_air_then_resume_takes_the_vehicle_over(sitl: Sitl, tmp_path: Path):
    """The client dies mid-mission and the vehicle holds in the air (ArduPilot keeps its
    GUIDED target with FS_GCS_ENABLE 0; PX4 with the offboard-loss action Hold).
    ``--resume`` connects to the flying vehicle and takes it over: no arming, no
    take-off, on along the path to the captures not yet logged, each capture once across
    both sessions, landed and disarmed (the SITL's own telemetry)."""
    if sitl.autopilot in LOSS_ACTION_HOLD:
        set_param(sitl, *LOSS_ACTION_HOLD[sitl.autopilot])
    log_dir = tmp_path / "log"
    client = popen(fly_cmd(log_dir, *_fly_args(sitl), config=VEHICLE_YAML, path=SITL_PATH),
                   stdout=tmp_path / "first.out")
    try:
        wait_until(lambda: log_has(log_dir, lambda r: r["event"] == "capture"
                                   and r["index"] == 1), 150, "the second capture")
        os.kill(client.pid, signal.SIGKILL)
        client.wait(timeout=5)
    finally:
        stop(client)
    first = flight_records(log_dir)
    assert first[-1]["event"] != "session_end", "killed, not ended"
    assert {r["row"] for r in logged_captures(first)} >= {1, 2}
    time.sleep(sitl.wall_s(HOLD_BEFORE_RESUME_S))
    resumed = subprocess.run(
        fly_cmd(log_dir, *_fly_args(sitl), "--resume", str(log_dir), config=VEHICLE_YAML,
                path=SITL_PATH), cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert resumed.returncode == 0, resumed.stdout[-3000:] + resumed.stderr[-3000:]
    records = flight_records(log_dir)
    second = records[[i for i, r in enumerate(records) if r["event"] == "session_start"][1]:]
    events = [r["event"] for r in second]
    assert "flying_on_connect" in events and "taken_over" in events, events
    assert "armed_by_client" not in events and "takeoff" not in events, "no second take-off"
    # in the air when the second session connected, by the SITL's own telemetry
    track = TlogTrack(read_tlog(log_dir / "flight.tlog"))
    taken_at = next(r for r in second if r["event"] == "taken_over")["time_s"]
    height_m = track.samples[0].position[2] - track.at(taken_at).position[2]
    assert height_m > 1.0, f"still flying when taken over ({height_m:.2f} m up)"
    counts = Counter(r["row"] for r in logged_captures(records))
    assert counts == Counter(CAPTURE_ROWS), f"each capture once across both sessions: {counts}"
    _assert_landed(log_dir)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
@pytest.mark.xfail(not HAS_CAMERA_CHECK, strict=True,
                   reason="fly-mission has no pre-flight camera check yet (issue 9, i9-link)")
def test_no_camera_refused_before_take_off(autopilot: str, tmp_path: Path):
    """Factory parameters (no camera): fly-mission must refuse on the ground, one line
    naming the parameter to set; arming at all is a failure, found as soon as it happens."""
    log_dir = tmp_path / "log"
    with running_sitl(autopilot, SLOTS[autopilot][1], camera=False) as s:
        client = popen(fly_cmd(log_dir, *_fly_args(s), config=VEHICLE_YAML,
                               path=SITL_PATH), stdout=tmp_path / "out")
        try:
            wait_until(lambda: client.poll() is not None or log_has(
                log_dir, lambda r: r["event"] in ("armed", "takeoff")), 60,
                "fly-mission to refuse or to arm")
            armed = client.poll() is None
        finally:
            stop(client)
    out = (tmp_path / "out").read_text()
    assert not armed, "fly-mission armed a vehicle that cannot take a photograph"
    assert client.returncode == 1, out[-2000:]
    last = out.strip().splitlines()[-1]
    assert "CAM1_TYPE" in last or "TRIG_MODE" in last, last
    track = TlogTrack(read_tlog(log_dir / "flight.tlog"))
    assert track.heartbeats and not track.ever_armed(), "refused before arming"
