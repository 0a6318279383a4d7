"""sim-vehicle answers camera questions exactly as the real autopilots do (issue 9).

The same plain probe (tests/integration/sitl_probe.py) asks a real SITL and sim-vehicle
for the camera parameters (ArduPilot CAM1_TYPE, PX4 TRIG_MODE / TRIG_INTERFACE), sends
IMAGE_START_CAPTURE and DO_DIGICAM_CONTROL, and records each ack (None: no ack at all) and
which confirmation came. With and without a camera, the answers must be identical, so a
pre-flight camera check behaves against the stub as against the real vehicle. Skips,
saying so, when ../shared/sitl is absent.
"""

from __future__ import annotations

import pytest

from tests.integration.sitl import running_sitl, running_stub, skip_without_sitl
from tests.integration.sitl_probe import Probe, camera_answers

pytestmark = [pytest.mark.integration, skip_without_sitl()]
TEST_TIMEOUT_S = 90

STUB_ARGS = {  # the stub's flags for the real SITL's default (camera) and --no-camera
    ("ardupilot", True): [],
    ("ardupilot", False): ["--no-camera"],
    ("px4", True): ["--px4-camera", "trigger"],
    ("px4", False): ["--no-camera"],
}
SLOT = {("ardupilot", True): 4, ("ardupilot", False): 5, ("px4", True): 6, ("px4", False): 7}


def _answers(vehicle) -> dict[str, object]:
    probe = Probe(vehicle)
    try:
        probe.start()
        return camera_answers(probe)
    finally:
        probe.m.close()


@pytest.mark.parametrize(("autopilot", "camera"), list(STUB_ARGS),
                         ids=[f"{a}-{'camera' if c else 'no-camera'}" for a, c in STUB_ARGS])
def test_camera_answers_of_the_stub_are_the_real_ones(autopilot: str, camera: bool):
    # Asked at boot, except PX4 with its trigger: before its estimate is ready it acks
    # DO_DIGICAM_CONTROL but confirms nothing (seen on the real SITL).
    ready = autopilot == "px4" and camera
    with running_sitl(autopilot, SLOT[autopilot, camera], camera=camera, ready=ready) as sitl:
        real = _answers(sitl)
    with running_stub(autopilot, *STUB_ARGS[autopilot, camera]) as stub:
        simulated = _answers(stub)
    assert real == simulated
    assert bool(real["confirmations"]) == camera, real  # and the real one is as documented
