"""sim-vehicle's imitation of the real autopilots, without them (issue 9): the camera
answers each real SITL gave (docs/simulator.md, measured with the same probe; with the
real SITLs present test_sitl_vs_stub.py compares live), ArduPilot's boot-time
disagreement of SYS_STATUS's GPS health and EKF_STATUS_REPORT, and the default hover,
which wanders as the real autopilot's does (and does not with --ideal)."""

from __future__ import annotations

import math
import statistics

import pytest

from tests.integration.sitl import running_stub
from tests.integration.sitl_probe import Probe, camera_answers

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 60

REAL_ANSWERS = {  # what the real SITLs answered (benchmarks/measure_sitl.py, 2026-12-15)
    ("ardupilot", ()): {"CAM1_TYPE": 1.0, "IMAGE_START_CAPTURE": 0, "DO_DIGICAM_CONTROL": 0,
                        "confirmations": ["CAMERA_FEEDBACK"]},
    ("ardupilot", ("--no-camera",)): {"CAM1_TYPE": 0.0, "IMAGE_START_CAPTURE": 4,
                                      "DO_DIGICAM_CONTROL": 0, "confirmations": []},
    ("px4", ("--px4-camera", "trigger")): {"TRIG_MODE": 4, "TRIG_INTERFACE": 3,
                                           "IMAGE_START_CAPTURE": 3, "DO_DIGICAM_CONTROL": 0,
                                           "confirmations": ["CAMERA_IMAGE_CAPTURED"]},
    ("px4", ("--no-camera",)): {"TRIG_MODE": 0, "TRIG_INTERFACE": 3, "IMAGE_START_CAPTURE": 3,
                                "DO_DIGICAM_CONTROL": None, "confirmations": []},
}


@pytest.mark.parametrize(("autopilot", "args"), list(REAL_ANSWERS),
                         ids=[f"{a}{''.join(x)}" for a, x in REAL_ANSWERS])
def test_camera_answers_are_the_real_autopilots(autopilot: str, args: tuple[str, ...]):
    with running_stub(autopilot, *args) as stub:
        probe = Probe(stub)
        try:
            probe.start()
            got = camera_answers(probe)
        finally:
            probe.m.close()
    assert got == REAL_ANSWERS[autopilot, args]


def test_ardupilot_gps_health_comes_before_the_ekf_position():
    """--gps-early: SYS_STATUS says GPS healthy while EKF_STATUS_REPORT has no absolute
    position (constant-position flags 0xA7), then both agree (0x33F)."""
    with running_stub("ardupilot", "--estimate-delay", "8", "--gps-early", "4") as stub:
        probe = Probe(stub)
        try:
            probe.start()
            probe.interval(1, 5.0)  # SYS_STATUS
            probe.interval(193, 5.0)  # EKF_STATUS_REPORT
            probe.sim_wait(9.0)
        finally:
            probe.m.close()
    gps = [(t, bool(m.onboard_control_sensors_health & 32)) for t, m in probe.log
           if m.get_type() == "SYS_STATUS"]
    ekf = [(t, m.flags) for t, m in probe.log if m.get_type() == "EKF_STATUS_REPORT"]
    first_gps = min(t for t, ok in gps if ok)
    first_ekf = min(t for t, flags in ekf if flags == 0x33F)
    assert any(not ok for _, ok in gps), "GPS unhealthy at first"
    assert 3.9 <= first_gps <= 4.6 and 7.9 <= first_ekf <= 8.6, (first_gps, first_ekf)
    assert any(flags == 0xA7 and t > first_gps + 0.5 for t, flags in ekf), "they disagree"


HOVER_S = 20.0
REAL_HOVER_STD_M = {  # per horizontal axis, the estimate in hold (benchmarks/measure_sitl.py)
    ("px4", ()): (0.1, 0.6),  # PX4 SIH: 0.14-0.43 m
    ("ardupilot", ()): (0.001, 0.02),  # ArduPilot SITL: 2-3 mm
    ("px4", ("--ideal",)): (0.0, 1e-3),  # still: below a millimetre (either flavour)
}


def _hover_std_m(probe: Probe, autopilot: str) -> float:
    """Take off to 2 m, hold HOVER_S; the mean of the estimate's north and east std."""
    probe.interval(32, 10.0)  # LOCAL_POSITION_NED
    probe.sim_wait(6.0)  # the estimate is ready at 5 s
    hover = (0.0, 0.0, -2.0)
    if autopilot == "ardupilot":
        assert probe.command(176, 1, 4) == 0  # GUIDED
        assert probe.command(400, 1) == 0
        assert probe.command(22, 0, 0, 0, 0, 0, 0, 2.0) == 0
        probe.sim_wait(6.0)
        probe.setpoint = hover
    else:
        probe.setpoint = hover
        probe.sim_wait(1.0)
        assert probe.command(176, 1, 6) == 0  # OFFBOARD
        assert probe.command(400, 1) == 0
    probe.sim_wait(8.0)
    t0 = probe.boot_ms / 1000.0
    probe.sim_wait(HOVER_S)
    est = probe.since(t0, "LOCAL_POSITION_NED")
    assert len(est) > 8 * HOVER_S, "10 Hz"
    assert all(math.dist((m.x, m.y, m.z), hover) < 3.0 for _, m in est), "in the air, near"
    return statistics.mean(statistics.pstdev(getattr(m, a) for _, m in est) for a in "xy")


@pytest.mark.parametrize(("autopilot", "args"), list(REAL_HOVER_STD_M),
                         ids=[f"{a}{''.join(x) or '-default'}" for a, x in REAL_HOVER_STD_M])
def test_default_hover_wanders_as_the_real_autopilot(autopilot: str, args: tuple[str, ...]):
    with running_stub(autopilot, *args, speedup=20.0) as stub:
        probe = Probe(stub)
        try:
            probe.start()
            std = _hover_std_m(probe, autopilot)
        finally:
            probe.m.close()
    lo, hi = REAL_HOVER_STD_M[autopilot, args]
    assert lo <= std <= hi, f"estimate std {std:.4f} m per axis, real: {lo}-{hi}"
