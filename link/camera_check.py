"""Before arming: can this vehicle take and confirm a photograph?

A vehicle without a configured camera acks the trigger commands and never confirms a
shot (ArduPilot with CAM1_TYPE 0 acks DO_DIGICAM_CONTROL ACCEPTED; PX4 with TRIG_MODE 0
answers nothing), so without this check the whole mission is flown for "0 of 32
captures confirmed". What each autopilot offers:

- **A MAVLink camera component** (heartbeat of MAV_TYPE_CAMERA or compid 100-105):
  it takes and confirms images itself (PX4 with a camera manager, our simulator's PX4).
- **PX4's camera trigger**: ``TRIG_MODE`` > 0 starts ``camera_trigger`` and
  ``camera_feedback`` at boot; with ``TRIG_INTERFACE`` 3 (MAVLink) each shot is
  confirmed by CAMERA_IMAGE_CAPTURED from the autopilot. ``TRIG_MODE`` 0 (the factory
  value): no photograph at all.
- **ArduPilot's camera library**: backends are created at boot from ``CAM1_TYPE``
  (``CAM2_TYPE``); 0 (the factory value) is none.

Either autopilot reads these parameters at boot only: the fix is to set them *and
reboot*. Pure: the flight reads the parameters and heartbeats, this decides.
"""

from __future__ import annotations

from dataclasses import dataclass

PARAMS = {"px4": ("TRIG_MODE", "TRIG_INTERFACE"), "ardupilot": ("CAM1_TYPE", "CAM2_TYPE")}
"""The parameters read per autopilot (a camera component makes them unnecessary)."""


@dataclass(frozen=True, slots=True)
class CameraVerdict:
    """``ok``; ``how`` says which camera will be used, ``fix`` what to do when not ok."""

    ok: bool
    how: str
    fix: str = ""


def judge(autopilot: str, camera_components: tuple[int, ...],
          params: dict[str, float | None]) -> CameraVerdict:
    """Decide from the camera components heard and ``params`` (None: not answered)."""
    if camera_components:
        return CameraVerdict(True, f"camera component {camera_components[0]}")
    if autopilot == "px4":
        mode = params.get("TRIG_MODE")
        if mode is None:
            return CameraVerdict(False, "no camera component and no answer for TRIG_MODE",
                                 "PX4: no camera component heard and TRIG_MODE unreadable; "
                                 "connect a MAVLink camera, or set TRIG_MODE 4 and "
                                 "TRIG_INTERFACE 3 and reboot (or --no-camera-check)")
        if mode <= 0:
            return CameraVerdict(False, "no camera component, TRIG_MODE 0",
                                 "PX4 has no camera (no camera component, TRIG_MODE 0): set "
                                 "TRIG_MODE 4 and TRIG_INTERFACE 3 and reboot, or connect "
                                 "a MAVLink camera (or --no-camera-check)")
        interface = params.get("TRIG_INTERFACE")
        shown = "?" if interface is None else f"{interface:g}"
        return CameraVerdict(True, f"PX4 camera trigger (TRIG_MODE {mode:g}, "
                                   f"TRIG_INTERFACE {shown})")
    types = {name: params.get(name) for name in PARAMS["ardupilot"]}
    configured = [name for name, value in types.items() if value is not None and value > 0]
    if configured:
        name = configured[0]
        return CameraVerdict(True, f"ArduPilot camera ({name} {types[name]:g})")
    if types["CAM1_TYPE"] is None:
        return CameraVerdict(False, "no answer for CAM1_TYPE",
                             "ArduPilot did not answer CAM1_TYPE; set CAM1_TYPE (1 servo, "
                             "2 relay, 5 MAVLink...) and reboot (or --no-camera-check)")
    return CameraVerdict(False, "CAM1_TYPE 0",
                         "ArduPilot has no camera configured (CAM1_TYPE 0): set CAM1_TYPE "
                         "(1 servo, 2 relay, 5 MAVLink...) and reboot (or --no-camera-check)")
