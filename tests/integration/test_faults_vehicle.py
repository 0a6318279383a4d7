"""The vehicle refusing commands, and its battery running low (issue 6); judged on the
simulator's state log."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from tests.integration.faults_support import (
    assert_each_capture_once,
    assert_landed_disarmed,
    assert_no_image_twice,
    dry,
    final_state,
    flight_records,
    fly,
    logged_captures,
    sim_events,
    sim_log,
    states,
    vehicle_config,
)

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 60
TEMPORARILY_REJECTED = 1
DENIED = 2


def _assert_never_left_without_setpoints(sim: list[dict]) -> None:
    """The vehicle never fell into its own setpoint-loss failsafe while we flew it."""
    texts = [r.get("text", "") for r in sim_events(sim, "statustext")]
    assert not [t for t in texts if "offboard signal lost" in t.lower()], texts


@pytest.mark.parametrize("seed", [5, 2])
def test_rejected_commands_are_retried_then_refused_clearly_and_left_safe(
        tmp_path: Path, seed: int):
    """Half the commands TEMPORARILY_REJECTED or DENIED: rejected ones are retried with
    a growing pause; a final refusal ends with a one-line message naming the command;
    whatever happens, the vehicle ends landed and disarmed, never without setpoints."""
    done, log_dir = fly(tmp_path, *dry("--reject-commands", "0.5", seed=seed))
    sim = sim_log(log_dir)
    records = flight_records(log_dir)
    assert records[-1]["event"] == "session_end"
    faults = sim_events(sim, "command_rejected_fault")
    assert faults, "the fault was injected"
    # a TEMPORARILY_REJECTED command came again later (retried, not given up)
    run = sim_events(sim, "command") + faults
    retried = [f for f in faults if f["result"] == TEMPORARILY_REJECTED and any(
        r["command"] == f["command"] and r["t_s"] > f["t_s"] for r in run)]
    if done.returncode == 0:
        assert retried, "a temporarily rejected command was retried"
    else:
        assert done.returncode == 1
        line = done.stderr.strip().splitlines()[-1]
        assert line.startswith("fly-mission: error: ") and "vehicle refused " in line, line
        assert "DENIED" in line or "TEMPORARILY_REJECTED" in line
    assert_landed_disarmed(sim)
    _assert_never_left_without_setpoints(sim)
    assert_no_image_twice(sim, records)


def test_low_battery_stops_capturing_returns_to_start_and_lands(tmp_path: Path):
    """A fast-draining battery (--battery-sag) crosses battery_min_percent mid-mission:
    capturing stops, the vehicle returns to the start and lands; the captures taken so
    far are in the log, each once.

    An ideal vehicle (--ideal): "back at the start" is judged on the true landing point
    within 0.3 m, and the PX4 flavour's GNSS-like wander (0.2-0.4 m) alone exceeded that
    once in a fresh-clone CI run (0.33 m)."""
    config = vehicle_config(tmp_path, battery_min_percent=95.0)
    done, log_dir = fly(tmp_path, *dry("--battery-sag", seed=1, ideal=True), config=config)
    assert done.returncode == 1, done.stderr
    assert "battery low" in done.stderr
    records = flight_records(log_dir)
    sim = sim_log(log_dir)
    events = [r["event"] for r in records]
    assert "low_battery" in events and "landed" in events
    low_at = next(r for r in records if r["event"] == "low_battery")["time_s"]
    captured = logged_captures(records)
    assert 0 < len(captured) < 4, "some captures before, none after the low battery"
    assert all(c["time_s"] <= low_at for c in captured)
    shots = [r for r in sim if r["kind"] == "capture"]
    assert all(s["t_s"] <= low_at + 0.5 for s in shots), "no photo after the low battery"
    assert_each_capture_once(records, rows=[c["row"] for c in captured])
    assert_no_image_twice(sim, records)
    # back at the start (NED origin under the first row) and landed
    last = final_state(sim)
    assert math.hypot(last["north_m"], last["east_m"]) < 0.3, last
    assert_landed_disarmed(sim)
    assert min(r["battery_pct"] for r in states(sim)) < 95.0


def test_motors_stopping_in_flight_end_the_flight_at_once(tmp_path: Path):
    """The vehicle disarms itself in the air (sim-vehicle --motor-stop-at: a kill switch,
    a crash detector) and its mode stays OFFBOARD, so the mode watch sees nothing: the
    client must see the disarm, end the flight refused with one line, and stop commanding
    (before this, a landed vehicle was "flown" on for 250 vehicle s to "never within the
    tolerance" at every capture)."""
    stop_at_s = 25.0
    done, log_dir = fly(tmp_path, *dry(f"--sim-arg=--motor-stop-at={stop_at_s:g}", seed=1,
                                       ideal=True))
    assert done.returncode == 1, done.stderr
    line = done.stderr.strip().splitlines()[-1]
    assert "the vehicle disarmed during the flight" in line, line
    records = flight_records(log_dir)
    end = records[-1]
    assert end["event"] == "session_end" and end["outcome"] == "refused", end
    sim = sim_log(log_dir)
    stopped = [r for r in sim_events(sim, "armed") if r.get("reason") == "motor stop"]
    assert stopped, "the fault was injected in the air"
    modes = {s["mode"] for s in states(sim) if s["t_s"] >= stopped[0]["t_s"]}
    assert modes == {"OFFBOARD"}, f"the mode stayed as it was: {modes}"
    # no capture and no mode, arm or take-off command after it (3 vehicle s to notice)
    later = [c for c in logged_captures(records) if c["time_s"] > stopped[0]["t_s"]]
    assert not later, later
    commands = [r for r in sim_events(sim, "command")
                if r["t_s"] > stopped[0]["t_s"] + 3.0 and r["command"] in (176, 400, 22)]
    assert not commands, commands
    # the dry run stops the simulator when the client exits: within 2 vehicle s of it
    assert states(sim)[-1]["t_s"] < stopped[0]["t_s"] + 2.0, "noticed at once"
