"""link/mission_transfer.py against the real sim-vehicle: the round trip and the refusals.

path.csv -> .plan -> upload (MISSION_ITEM_INT) -> download -> compare within 1e-7 deg and
1 cm, on both flavours and on a lossy link; a mission the vehicle refuses ends with the
vehicle holding no mission at all.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest

from link import wire
from link.commands import LinkTimeout
from link.mission_transfer import MissionRejected, MissionTransfer, differences, vehicle_items
from link.telemetry import Telemetry
from mission.config import load_mission_config
from mission.export import export_text
from mission.frames import wrap_pi
from mission.georef import Georef
from mission.items import Command, Frame, MissionItem, MissionPlan, mission_path
from mission.path import read_path_csv
from mission.qgc_plan import parse_plan
from tests.integration.conftest import ROOT, free_udp_port, start_sim

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 90.0
DEMO = ROOT / "configs/demo.yaml"
SMALL_PATH = ROOT / "tests/integration/data/small_path.csv"


class _Session:
    """A bound link to the simulator with a transfer on it (closed by the caller)."""

    def __init__(self, port: int, autopilot: str) -> None:
        self.link = wire.Wire(f"udpin:127.0.0.1:{port}")
        self.telemetry = Telemetry(self.link)
        heard: list[wire.Heartbeat] = []
        self.link.listen(lambda e: heard.append(e) if isinstance(e, wire.Heartbeat)
                         and e.is_vehicle else None)
        self.link.start()
        deadline = time.monotonic() + 10.0
        while not heard and time.monotonic() < deadline:
            self.link.send_heartbeat()
            time.sleep(0.05)
        assert heard, "no vehicle heartbeat"
        self.link.bind(heard[0].system_id, frozenset({1}))
        self.transfer = MissionTransfer(self.link, self.telemetry.clock, 0.5, 8, autopilot)


def _sim(port: int, autopilot: str, *extra: str):
    return start_sim(["--link", f"udpout:127.0.0.1:{port}", "--autopilot", autopilot,
                      "--speedup", "2", *extra])


def _plan(tmp_path: Path, autopilot: str) -> tuple[MissionPlan, Georef]:
    config = load_mission_config(DEMO)
    georef = Georef.from_config(config.georef, "demo")
    plan_file = tmp_path / "mission.plan"
    plan_file.write_text(export_text("plan", read_path_csv(SMALL_PATH), config.vehicle, georef,
                                     autopilot, None))
    return parse_plan(plan_file.read_text(), str(plan_file))[0], georef


@pytest.mark.parametrize(("autopilot", "loss"), [("px4", "0"), ("ardupilot", "0"),
                                                 ("px4", "0.2")])
def test_path_to_plan_to_vehicle_and_back(tmp_path: Path, autopilot: str, loss: str) -> None:
    plan, georef = _plan(tmp_path, autopilot)
    items = vehicle_items(plan, autopilot)
    port = free_udp_port()
    with _sim(port, autopilot, "--loss", loss, "--seed", "5"):
        session = _Session(port, autopilot)
        try:
            got = session.transfer.upload_and_verify(items)
        finally:
            session.link.close()
    assert differences(items, got, autopilot) == []
    first = 1 if autopilot == "ardupilot" else 0
    for sent, back in zip(items[first:], got[first:], strict=True):
        if int(sent.command) in (16, 21, 22):
            assert abs(sent.params[4] - back.params[4]) <= 1e-7
            assert abs(sent.params[5] - back.params[5]) <= 1e-7
            assert abs(sent.params[6] - back.params[6]) <= 0.01
    # ... and the downloaded mission is the path again, to the centimetre.
    back_plan = MissionPlan(plan.home_lla, tuple(got[first:]), autopilot)
    path, again = read_path_csv(SMALL_PATH), mission_path(back_plan, georef, "vehicle")
    assert len(again.rows) == len(path.rows)
    for a, b in zip(path.rows, again.rows, strict=True):
        assert math.dist(a.position_m, b.position_m) < 0.01
        assert abs(wrap_pi(a.yaw_rad - b.yaw_rad)) < 1e-5
        assert (a.hold_s, a.capture) == (b.hold_s, b.capture)
    if loss != "0":
        assert session.transfer.resends > 0, "the lossy link made the client resend"


def test_px4_refuses_an_ardupilot_item_and_keeps_no_mission(tmp_path: Path) -> None:
    plan, _ = _plan(tmp_path, "ardupilot")  # CONDITION_YAW: not run by PX4's missions
    port = free_udp_port()
    with _sim(port, "px4"):
        session = _Session(port, "px4")
        try:
            good, _ = _plan(tmp_path, "px4")
            session.transfer.upload_and_verify(vehicle_items(good, "px4"))
            with pytest.raises(MissionRejected) as error:
                session.transfer.upload_and_verify(vehicle_items(plan, "px4"))
            assert error.value.result is wire.MissionResult.UNSUPPORTED
            assert error.value.seq == 1  # the first CONDITION_YAW
            assert session.transfer.download() == []  # cleared: nothing left to fly
        finally:
            session.link.close()


def test_ardupilot_partial_upload_is_cleared(tmp_path: Path) -> None:
    plan, _ = _plan(tmp_path, "ardupilot")
    items = vehicle_items(plan, "ardupilot")
    local = MissionItem(Command.NAV_WAYPOINT, 1, (0, 0, 0, 0, 1.0, 2.0, 3.0))  # MAV_FRAME_LOCAL_NED
    bad = items[:5] + [local] + items[5:]
    port = free_udp_port()
    with _sim(port, "ardupilot"):
        session = _Session(port, "ardupilot")
        try:
            with pytest.raises(MissionRejected) as error:
                session.transfer.upload_and_verify(bad)
            assert error.value.result is wire.MissionResult.UNSUPPORTED_FRAME
            assert error.value.seq == 5
            left = session.transfer.download()
            assert len(left) == 1 and int(left[0].frame) == Frame.GLOBAL  # home only
        finally:
            session.link.close()


def test_a_silent_vehicle_is_a_timeout_not_a_hang(tmp_path: Path) -> None:
    plan, _ = _plan(tmp_path, "px4")
    port = free_udp_port()
    with _sim(port, "px4", "--outage", "3:60"):
        session = _Session(port, "px4")
        try:
            time.sleep(2.0)  # into the outage (3 s simulated at 2x)
            start = time.monotonic()
            with pytest.raises(LinkTimeout):
                session.transfer.upload(vehicle_items(plan, "px4"))
            assert time.monotonic() - start < 15.0
        finally:
            session.link.close()
