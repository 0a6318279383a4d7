"""``--resume`` finds the vehicle flying far from the planned path (issue 9): the client
died in the air, and meanwhile someone flew the vehicle aside with a ground station. The
resumed client refuses to take it over (the straight join back to the path is not proven
clear), leaves it holding in its own mode and exits 1 with one line. Judged on the
simulator's state log."""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.integration.faults_support import (
    ROOT,
    flight_records,
    fly_cmd,
    free_udp_port,
    log_has,
    popen,
    sim_cmd,
    sim_events,
    sim_log,
    states,
    stop,
    wait_until,
)
from tests.integration.sim_client import PX4_OFFBOARD, Gcs

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 60
SPEEDUP = 10
ASIDE_NORTH_M = -4.0
"""Where the ground station parks the vehicle: every row of small_path.csv is at north
-1.5..0 m (cloud y 8..9.5, the NED origin below row 0 at y 9.5), so 2.5 m off the path."""
PARKED_M = 1.5
"""The vehicle stays this close to where it was parked: its hover wanders (PX4 SIH-like,
peaks near 0.7 m) about the point its Hold caught, within 0.6 m of the target; a client
that took it over would fly it back to the path, 2.5 m away."""
EXIT_REFUSED = 1
WATCH_AFTER_S = 10.0
"""Simulated seconds the vehicle is watched after the refusing client has gone."""
MODE_COMMANDS = (176, 400, 21, 22, 20)
"""DO_SET_MODE, ARM/DISARM, NAV_LAND, NAV_TAKEOFF, RETURN_TO_LAUNCH: none may come from
the refusing client."""


def _fly_aside(port: int) -> tuple[float, float, float]:
    """Take the link as a ground station, fly the vehicle to ASIDE_NORTH_M in OFFBOARD and
    let go there (the vehicle's offboard-loss failsafe holds it); returns the target."""
    gcs = Gcs(port, speedup=SPEEDUP)
    try:
        gcs.start_gcs_heartbeat()
        assert gcs.wait_heartbeat(5) is not None
        here = gcs.recv("LOCAL_POSITION_NED", 5)
        assert here is not None
        target = (ASIDE_NORTH_M, here.y, here.z)
        gcs.start_setpoints(*target, yaw_rad=0.0)
        time.sleep(gcs.wall_s(1.0))  # setpoints flow before OFFBOARD is asked
        ack = gcs.set_mode_px4(1, *PX4_OFFBOARD[1:])
        assert ack is not None and ack.result == 0, ack
        assert gcs.wait_position(*target, tol_m=0.6, timeout_s=10) is not None, (
            "the ground station did not get the vehicle aside")
    finally:
        gcs.close()  # setpoints stop: the vehicle's failsafe holds it where it is
    return target


def test_resume_refuses_a_vehicle_flying_far_off_the_path(tmp_path: Path):
    """Refused with one line naming the distance and the limit, exit 1; the vehicle is left
    as it was (in the air, holding in its own mode where it was parked), nothing commanded;
    the log's second session ends "refused" with where the vehicle was left."""
    port = free_udp_port()
    log_dir = tmp_path / "log"
    log_dir.mkdir()
    state_log = tmp_path / "sim_state.jsonl"
    sim = popen(sim_cmd(port, state_log, "--seed", "6", "--failsafe-land-after", "300",
                        speedup=SPEEDUP))
    link = f"udpin:127.0.0.1:{port}"
    try:
        client = popen(fly_cmd(log_dir, "--link", link), stdout=tmp_path / "first.out")
        try:
            wait_until(lambda: log_has(log_dir, lambda r: r["event"] == "capture"), 25,
                       "the first capture")
            os.kill(client.pid, signal.SIGKILL)  # dies in the air, as a crash would
            client.wait(timeout=5)
        finally:
            stop(client)
        target = _fly_aside(port)
        wait_until(lambda: (lambda s: bool(s) and s[-1]["mode"] == "LOITER")(
            states(sim_log(state_log))), 10, "the vehicle's failsafe Hold")
        resumed_at = states(sim_log(state_log))[-1]["t_s"]
        resumed = subprocess.run(fly_cmd(log_dir, "--link", link, "--resume", str(log_dir)),
                                 cwd=ROOT, capture_output=True, text=True, timeout=40)
        ended_at = states(sim_log(state_log))[-1]["t_s"]
        wait_until(lambda: states(sim_log(state_log))[-1]["t_s"] > ended_at + WATCH_AFTER_S,
                   10, "the simulator running on after the refusal")
    finally:
        stop(sim)
    out = resumed.stdout + resumed.stderr
    assert resumed.returncode == EXIT_REFUSED, out
    refusal = [line for line in out.splitlines() if line.startswith("refused:")]
    assert len(refusal) == 1, out
    got = re.fullmatch(r"refused: the vehicle is flying (\d+\.\d\d) m from the planned path "
                       r"\(more than max_cross_track_m = 0\.45 m\): not taking it over; bring"
                       r" it back near the path or land it, then --resume", refusal[0])
    assert got is not None, refusal[0]
    assert float(got.group(1)) >= 2.5 - PARKED_M, "the distance it names is the real one"

    records = flight_records(log_dir)
    second = records[[i for i, r in enumerate(records) if r["event"] == "session_start"][1]:]
    events = [r["event"] for r in second]
    assert "flying_on_connect" in events and "taken_over" not in events
    end = second[-1]
    assert end["event"] == "session_end" and end["outcome"] == "refused"
    assert end["vehicle_left"] == "in the air, in its own hold mode (not taken over)"

    sim_records = sim_log(state_log)
    after = [s for s in states(sim_records) if s["t_s"] > resumed_at]
    assert after and all(s["mode"] == "LOITER" and s["armed"] and not s["on_ground"]
                         for s in after), "left holding in the air, in its own Hold"
    worst = max(math.dist((s["north_m"], s["east_m"], s["down_m"]), target) for s in after)
    assert worst < PARKED_M, f"left where it was parked (moved {worst:.2f} m)"
    commanded = [r for r in sim_events(sim_records, "command")
                 if r["t_s"] > resumed_at and r["command"] in MODE_COMMANDS]
    assert not commanded, f"the refusing client commanded the vehicle: {commanded}"
