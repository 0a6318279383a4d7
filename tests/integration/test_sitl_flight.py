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
from pathlib import Path

import pytest
import yaml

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


MILESTONES = frozenset({"connected", "camera", "preflight_ok", "armed", "takeoff_done",
                        "waypoint", "capture", "land", "disarmed", "landed", "session_end"})
"""The flight log's events that make its shape; estimate, mode and text events differ in
number between vehicles by nature."""


def _shape(records: list[dict]) -> list[str]:
    """The flight's milestones in order, each run of one kind (a row of captures) once.

    "landed" and "disarmed" come from two messages (EXTENDED_SYS_STATE, HEARTBEAT) that
    change within one update of each other at touch-down; which the client hears first
    is timing (seen both ways on ArduPilot SITL), so that pair counts in one order."""
    kinds = [r["event"] for r in records if r["event"] in MILESTONES]
    shape = [k for i, k in enumerate(kinds) if i == 0 or kinds[i - 1] != k]
    for i in range(len(shape) - 1):
        if shape[i:i + 2] == ["disarmed", "landed"]:
            shape[i:i + 2] = ["landed", "disarmed"]
    return shape


def test_stub_flies_the_mission_as_the_real_autopilot_does(sitl: Sitl, sitl_flight,
                                                           tmp_path: Path):
    """The same mission against sim-vehicle --like-real (same flavour, same config): the
    same outcome, the same log shape, the same confirmation messages and image numbering.

    Real hover is random: either vehicle may miss a capture at first and retake it as a
    second chance before home, so captures are compared as the set of rows each took, and
    the numbering by its first index (the autopilot's) and its order (one up per image)."""
    real, real_dir = sitl_flight
    stub_dir = tmp_path / "stub"
    stub = subprocess.run(
        fly_cmd(stub_dir, "--dry-run", "--autopilot", sitl.autopilot, "--speedup", "20",
                "--sim-arg=--like-real",
                config=VEHICLE_YAML, path=SITL_PATH),
        cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert stub.returncode == real.returncode == 0, stub.stdout[-2000:] + stub.stderr[-2000:]
    real_records, stub_records = flight_records(real_dir), flight_records(stub_dir)
    assert _shape(stub_records) == _shape(real_records)
    real_caps, stub_caps = logged_captures(real_records), logged_captures(stub_records)
    assert sorted(c["row"] for c in stub_caps) == sorted(c["row"] for c in real_caps)
    assert {c["confirmation"] for c in stub_caps} == {c["confirmation"] for c in real_caps}
    for caps in (real_caps, stub_caps):
        indices = [c["image_index"] for c in caps]
        assert indices == sorted(indices) and len(set(indices)) == len(indices), indices
    assert stub_caps[0]["image_index"] == real_caps[0]["image_index"]
    assert real_records[-1]["outcome"] == stub_records[-1]["outcome"]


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
