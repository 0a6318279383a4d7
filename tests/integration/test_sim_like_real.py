"""sim-vehicle's imitation of the real autopilots, without them (issue 9): the camera
answers each real SITL gave (docs/simulator.md, measured with the same probe; with the
real SITLs present test_sitl_vs_stub.py compares live), and ArduPilot's boot-time
disagreement of SYS_STATUS's GPS health and EKF_STATUS_REPORT."""

from __future__ import annotations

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
