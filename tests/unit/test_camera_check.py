"""The pre-flight camera check's decisions, per autopilot."""

from __future__ import annotations

from link.camera_check import judge


def test_a_camera_component_is_enough() -> None:
    verdict = judge("px4", (100,), {})
    assert verdict.ok and "100" in verdict.how


def test_px4_trigger_parameters() -> None:
    assert judge("px4", (), {"TRIG_MODE": 4.0, "TRIG_INTERFACE": 3.0}).ok
    off = judge("px4", (), {"TRIG_MODE": 0.0, "TRIG_INTERFACE": 3.0})
    assert not off.ok
    assert "TRIG_MODE 4" in off.fix and "reboot" in off.fix and "\n" not in off.fix
    unanswered = judge("px4", (), {"TRIG_MODE": None})
    assert not unanswered.ok and "unreadable" in unanswered.fix


def test_ardupilot_cam_type() -> None:
    assert judge("ardupilot", (), {"CAM1_TYPE": 1.0, "CAM2_TYPE": 0.0}).ok
    assert judge("ardupilot", (), {"CAM1_TYPE": 0.0, "CAM2_TYPE": 5.0}).ok
    none = judge("ardupilot", (), {"CAM1_TYPE": 0.0, "CAM2_TYPE": 0.0})
    assert not none.ok and "CAM1_TYPE 0" in none.fix and "reboot" in none.fix
    assert not judge("ardupilot", (), {"CAM1_TYPE": None, "CAM2_TYPE": None}).ok
