"""fly-mission end to end against the real sim-vehicle process on loopback.

Every assertion about where the vehicle was is made on the simulator's own state log
(``sim_state.jsonl``: the true pose, and the estimate the vehicle reported), not on what
the client believed. sim-vehicle hovers as the real autopilots do by default (PX4: the
estimate wanders 0.2-0.4 m), so captures are checked against what the capture policy
promises, not against an ideal.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mission.frames import Alignment, CloudPose, NedSetpoint, view_offset, wrap_pi
from mission.path import read_path_csv
from sim.estimate import HoverModel
from tests.integration.conftest import free_udp_port, read_jsonl

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 60  # the conftest's hard deadline per test

ROOT = Path(__file__).resolve().parents[2]
SMALL_PATH = Path(__file__).parent / "data" / "small_path.csv"
VEHICLE_YAML = ROOT / "configs" / "vehicle.yaml"
SPEEDUP = 20
POSITION_TOLERANCE_M = 0.2  # an ideal stub (--ideal): the truth is where the client saw it
YAW_TOLERANCE_RAD = math.radians(3.0)
SPEED_TOLERANCE_M_S = 0.1
LATENCY_SLACK_M = 0.05
"""The estimate moves on between the sample the client chose and the exposure (its score
allows for capture_latency_s of it)."""
ESTIMATE_SIGMAS = 3.0
HOVER_SPEED_M_S = 0.7
"""Hover is never still: PX4 SIH's estimate peaks at 0.46-0.70 m/s (docs/simulator.md)."""


def _vehicle_config(tmp_path: Path, **changes: object) -> Path:
    data = yaml.safe_load(VEHICLE_YAML.read_text())
    data.update(changes)
    out = tmp_path / "vehicle.yaml"
    out.write_text(yaml.safe_dump(data))
    return out


def _fly(tmp_path: Path, *args: str, config: Path | None = None, timeout_s: float = 60,
         path: Path = SMALL_PATH) -> tuple[subprocess.CompletedProcess, Path]:
    log_dir = tmp_path / "log"
    cmd = [sys.executable, "-m", "link.cli", str(path), "--config",
           str(config or VEHICLE_YAML), "--log-dir", str(log_dir), *args]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)
    return done, log_dir


def _nearest_state(states: list[dict], t_s: float) -> dict:
    return min(states, key=lambda r: abs(r["t_s"] - t_s))


def _hover_accuracy_m(sim: list[dict]) -> float:
    """The stub's estimator accuracy (its 2-D rms error, as ESTIMATOR_STATUS reports it)."""
    start = next(r for r in sim if r["kind"] == "start")
    return HoverModel(start["hover_wander_m"], start["estimate_error_m"],
                      start["position_noise_m"]).accuracy_m


def _assert_captures_on_pose(log_dir: Path, path_csv: Path = SMALL_PATH) -> None:
    """Every planned capture confirmed once, as the capture policy promises, judged from
    the simulator's own log: the vehicle's estimate at the exposure within the capture's
    tolerance (path.csv's tolerance_m, else capture_tolerance_m; with per-axis margins,
    how far they reach in the estimate's direction from the plan), the TRUE pose within
    that plus the estimator's own error (ESTIMATE_SIGMAS x its accuracy: no client can see
    it), the heading within 3 degrees, at hover speed. On an ideal stub (--ideal: no
    wander, exact estimate) the truth is within 0.2 m and slower than 0.1 m/s."""
    path = read_path_csv(path_csv)
    vehicle = yaml.safe_load(VEHICLE_YAML.read_text())
    align = Alignment.for_path(path.rows[0].position_m, vehicle["takeoff_height_m"], None,
                               math.radians(vehicle["heading_deg"]))
    records = read_jsonl(log_dir / "flight.jsonl")
    captures = {r["image_index"]: r for r in records if r["event"] == "capture"}
    assert sorted(c["row"] for c in captures.values()) == sorted(path.captures)
    sim = read_jsonl(log_dir / "sim_state.jsonl")
    shots = [r for r in sim if r["kind"] == "capture" and r["result"] == 1]
    states = [r for r in sim if r["kind"] == "state"]
    assert len(shots) == len(path.captures), "the camera took exactly one image per capture"
    accuracy_m = _hover_accuracy_m(sim)
    ideal = accuracy_m == 0.0 and next(r for r in sim if r["kind"] == "start")[
        "hover_wander_m"] == 0.0
    for shot in shots:
        row_index = captures[shot["image_index"]]["row"]
        row = path.rows[row_index]
        want = align.to_ned(CloudPose(row.x_m, row.y_m, row.z_m, row.yaw_rad))
        planned = (want.north_m, want.east_m, want.down_m)
        error_m = math.dist((shot["north_m"], shot["east_m"], shot["down_m"]), planned)
        est_error_m = math.dist((shot["est_north_m"], shot["est_east_m"], shot["est_down_m"]),
                                planned)
        tolerance_m = row.tolerance_m or vehicle["capture_tolerance_m"]
        if row.margins is not None:  # per-axis: the reach of the margins this way
            planned_pose = CloudPose(row.x_m, row.y_m, row.z_m, row.yaw_rad)
            est = align.to_cloud(NedSetpoint(shot["est_north_m"], shot["est_east_m"],
                                             shot["est_down_m"], 0.0))
            use = row.margins.use(view_offset(planned_pose, est, row.pitch_rad))
            tolerance_m = est_error_m / use if use > 0 else tolerance_m
        yaw_error = abs(wrap_pi(shot["yaw_rad"] - want.yaw_rad))
        state = _nearest_state(states, shot["t_s"])
        speed = math.sqrt(state["v_north_m_s"] ** 2 + state["v_east_m_s"] ** 2
                          + state["v_down_m_s"] ** 2)
        if ideal:
            assert error_m < POSITION_TOLERANCE_M, f"row {row_index}: {error_m:.3f} m off"
            assert speed < SPEED_TOLERANCE_M_S, f"row {row_index}: moving at {speed:.3f} m/s"
        else:
            assert est_error_m < tolerance_m + LATENCY_SLACK_M, (
                f"row {row_index}: estimate {est_error_m:.3f} m off (tolerance {tolerance_m})")
            assert error_m < tolerance_m + ESTIMATE_SIGMAS * accuracy_m, (
                f"row {row_index}: {error_m:.3f} m off, estimator accuracy {accuracy_m:.2f}")
            assert speed < HOVER_SPEED_M_S, f"row {row_index}: moving at {speed:.3f} m/s"
        assert yaw_error < YAW_TOLERANCE_RAD, f"row {row_index}: {math.degrees(yaw_error):.2f} deg"
    last = states[-1]
    assert not last["armed"] and last["on_ground"], "the vehicle ends landed and disarmed"


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_dry_run_captures_every_image_at_the_planned_pose(tmp_path: Path, autopilot: str):
    done, log_dir = _fly(tmp_path, "--dry-run", "--speedup", str(SPEEDUP), "--autopilot",
                         autopilot, "--sim-arg=--state-log-rate=50", "--plot")
    assert done.returncode == 0, done.stderr
    _assert_captures_on_pose(log_dir)
    records = read_jsonl(log_dir / "flight.jsonl")
    assert records[0]["event"] == "session_start" and records[-1]["event"] == "session_end"
    assert (log_dir / "flight.tlog").stat().st_size > 10_000
    assert (log_dir / "flight.png").stat().st_size > 10_000


def test_malformed_csv_is_one_line_exit_2(tmp_path: Path):
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z,yaw,hold_s,capture\n1,2,3,0,1,1\n1,2,oops,0,1,1\n")
    done, log_dir = _fly(tmp_path, "--dry-run", path=bad, timeout_s=20)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("fly-mission: error:") and "line 3" in lines[0]
    assert not (log_dir / "flight.jsonl").exists(), "nothing flown, nothing logged"


def test_no_heartbeat_gives_up_at_the_deadline(tmp_path: Path):
    config = _vehicle_config(tmp_path, connect_timeout_s=1.0)
    port = free_udp_port()
    done, log_dir = _fly(tmp_path, "--link", f"udpin:127.0.0.1:{port}", config=config,
                         timeout_s=20)
    assert done.returncode == 1
    assert "no vehicle heartbeat" in done.stderr
    records = read_jsonl(log_dir / "flight.jsonl")
    assert records[-1]["event"] == "session_end" and records[-1]["outcome"] == "link_lost"


def test_vehicle_refusing_to_arm_reports_its_reasons(tmp_path: Path):
    config = _vehicle_config(tmp_path, arm_timeout_s=4.0)
    done, log_dir = _fly(tmp_path, "--dry-run", "--speedup", str(SPEEDUP),
                         "--sim-arg=--estimate-delay=100000", config=config, timeout_s=40)
    assert done.returncode == 1, done.stderr
    assert "ARM" in done.stderr and "position estimate not ready" in done.stderr
    sim = read_jsonl(log_dir / "sim_state.jsonl")
    assert not any(r.get("armed") for r in sim if r["kind"] == "state")
    records = read_jsonl(log_dir / "flight.jsonl")
    assert records[-1]["event"] == "session_end" and records[-1]["outcome"] == "refused"


def test_denied_commands_leave_the_vehicle_landed(tmp_path: Path):
    config = _vehicle_config(tmp_path, command_retries=1, arm_timeout_s=4.0)
    done, log_dir = _fly(tmp_path, "--dry-run", "--speedup", str(SPEEDUP),
                         "--sim-arg=--reject-commands=1.0", config=config, timeout_s=40)
    assert done.returncode == 1, done.stderr
    assert "refused" in done.stderr
    sim = read_jsonl(log_dir / "sim_state.jsonl")
    states = [r for r in sim if r["kind"] == "state"]
    assert states and all(r["on_ground"] for r in states)
    assert not states[-1]["armed"]
    records = read_jsonl(log_dir / "flight.jsonl")
    assert records[-1]["event"] == "session_end"


def test_link_outage_resumes_without_losing_or_repeating_a_capture(tmp_path: Path):
    # --ideal: the outage must fall between two captures at a known time. With hover
    # wander (the default) captures wait for their best moment and drift in time, and an
    # outage over a capture's confirmation is the race of docs/reliability.md; an outage
    # during the take-off (the wandering take-off ends at about 28 s) ends "incomplete".
    done, log_dir = _fly(tmp_path, "--dry-run", "--speedup", str(SPEEDUP), "--outage", "20:3",
                         "--sim-arg=--state-log-rate=50", "--sim-arg=--ideal")
    assert done.returncode == 0, done.stderr
    events = [r["event"] for r in read_jsonl(log_dir / "flight.jsonl")]
    assert "link_lost" in events and "control_regained" in events
    _assert_captures_on_pose(log_dir)  # exactly one image per capture row, on pose


def test_long_outage_ends_in_the_vehicles_own_landing(tmp_path: Path):
    config = _vehicle_config(tmp_path, link_loss_abort_s=20.0)
    done, log_dir = _fly(tmp_path, "--dry-run", "--speedup", str(SPEEDUP), "--outage",
                         "20:100", config=config)
    assert done.returncode == 1
    assert "failsafe has landed it" in done.stderr
    records = read_jsonl(log_dir / "flight.jsonl")
    assert records[-1]["event"] == "session_end" and records[-1]["outcome"] == "link_lost"
