"""The reader's whole-frame decode gives what pymavlink's byte-wise parser gives.

A datagram that is exactly one unsigned MAVLink 2 frame is decoded at once
(``link.wire._decode_whole_frame``); anything else (signed, MAVLink 1, two frames, a
fragment) goes through ``parse_char`` as before. Same messages, same BAD_DATA.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from link import wire  # noqa: E402


def _frames() -> list[bytes]:
    """Frames of the kinds a vehicle sends: floats, trimmed zero payloads, strings, arrays."""
    p = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    g = mav.MAVLink(None, srcSystem=1, srcComponent=154)
    return [
        p.local_position_ned_encode(1234, 1.5, -2.25, -3.0, 0.1, 0.0, 0.0).pack(p),
        p.attitude_encode(5678, 0.01, -0.02, 1.57, 0.0, 0.0, 0.0).pack(p),
        p.local_position_ned_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(p),  # all trimmed
        p.command_ack_encode(2000, 0).pack(p),
        p.param_value_encode(b"TRIG_MODE", 4.0, 6, 900, 12).pack(p),
        p.statustext_encode(6, b"Armed by external command").pack(p),
        g.gimbal_device_attitude_status_encode(0, 0, 99, 12, [1.0, 0.0, 0.0, 0.0], 0.0, 0.1,
                                               0.0, 0, 0.0, float("nan"), 0).pack(g),
    ]


def _parsed(data: bytes):
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    return parser.parse_char(data), parser


def _fast(data: bytes):
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    assert wire._whole_frame_len(data) == len(data)
    return wire._decode_whole_frame(parser, data), parser


def _same(a, b) -> None:
    assert a.get_type() == b.get_type()
    assert a.get_type() == "BAD_DATA" or (
        (a.get_srcSystem(), a.get_srcComponent(), a.get_seq())
        == (b.get_srcSystem(), b.get_srcComponent(), b.get_seq()))
    assert str(a.to_dict()) == str(b.to_dict())  # str: NaN == NaN
    assert bytes(a.get_msgbuf()) == bytes(b.get_msgbuf())


def test_every_kind_of_frame_decodes_as_the_byte_wise_parser_does() -> None:
    for frame in _frames():
        (slow, slow_parser), (fast, fast_parser) = _parsed(frame), _fast(frame)
        _same(fast, slow)
        assert fast_parser.total_packets_received == slow_parser.total_packets_received == 1


def test_a_corrupt_frame_is_bad_data_on_both_paths() -> None:
    frame = bytearray(_frames()[0])
    frame[12] ^= 0x40  # a payload bit flipped: the CRC no longer matches
    (slow, slow_parser), (fast, fast_parser) = _parsed(bytes(frame)), _fast(bytes(frame))
    assert slow.get_type() == fast.get_type() == "BAD_DATA"
    assert fast_parser.total_receive_errors == slow_parser.total_receive_errors == 1


def test_what_is_not_one_unsigned_frame_goes_byte_wise() -> None:
    frame = _frames()[0]
    signer = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    signer.signing.secret_key = bytes(32)
    signer.signing.sign_outgoing = True
    signed = signer.local_position_ned_encode(1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0).pack(signer)
    v1 = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    mav1 = mav.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(v1, force_mavlink1=True)
    for data in (b"", signed, mav1, frame + frame, frame[:-1], frame[:5]):
        assert wire._whole_frame_len(data) != len(data), data
