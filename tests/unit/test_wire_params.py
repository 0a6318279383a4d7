"""PARAM_VALUE decoding: PX4 packs integers byte-wise, ArduPilot casts them to float."""

from __future__ import annotations

import struct

from link import wire

INT32 = 6  # MAV_PARAM_TYPE_INT32
REAL32 = 9  # MAV_PARAM_TYPE_REAL32


def _bytewise(value: int) -> float:
    return struct.unpack("<f", struct.pack("<i", value))[0]


def test_px4_integer_is_read_from_its_bytes() -> None:
    # TRIG_MODE 4 as PX4 sends it: the int's bytes, a denormal float (5.6e-45)
    sent = _bytewise(4)
    assert sent != 4.0 and abs(sent) < 1e-40
    assert wire.decode_param(sent, INT32, bytewise=True) == 4.0
    assert wire.ParamValue(1, "TRIG_MODE", sent, INT32).value(bytewise=True) == 4.0


def test_ardupilot_integer_and_any_float_are_the_float() -> None:
    assert wire.decode_param(1.0, INT32, bytewise=False) == 1.0  # CAM1_TYPE 1
    assert wire.decode_param(0.25, REAL32, bytewise=True) == 0.25  # a real stays a real


def test_setpoint_masks() -> None:
    # MAVLink POSITION_TARGET_TYPEMASK ignore bits (notes section 1): 2552 position + yaw,
    # 2496 with velocity, 2048 with velocity and acceleration (yaw rate always ignored)
    assert (wire._MASK_POS_YAW, wire._MASK_POS_VEL_YAW, wire._MASK_POS_VEL_ACC_YAW) == (
        2552, 2496, 2048)
