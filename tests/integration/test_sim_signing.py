"""MAVLink 2 signing: an attacker on the vehicle's port cannot touch a signed flight.

The simulator runs with --require-signing; the ground station signs with the shared key.
A second sender on the same port tries unsigned commands, a forged signature, a replay of
a genuinely signed disarm, and a forged packet with a huge timestamp (the pymavlink check
would let that one lock the real client out, notes section 5).
"""

from __future__ import annotations

import math
import os
import socket
import time
from pathlib import Path

import pytest

from tests.integration.conftest import free_udp_port, read_jsonl, start_sim
from tests.integration.sim_client import PX4_OFFBOARD, Gcs, mavlink, px4_mode

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 40.0
SPEEDUP = 10.0
M = mavlink
FORCE = 21196


def _packet(key: bytes | None, msg, srcsys: int = 255, srccomp: int = 190,
            timestamp: int | None = None) -> bytes:
    mav = M.MAVLink(None, srcSystem=srcsys, srcComponent=srccomp)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 0
        mav.signing.timestamp = timestamp if timestamp is not None else 1
    return msg.pack(mav)


def _force_disarm() -> M.MAVLink_command_long_message:
    return M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, FORCE,
                                          0, 0, 0, 0, 0)


def test_unsigned_forged_and_replayed_packets_change_nothing(tmp_path: Path) -> None:
    port = free_udp_port()
    key_file = tmp_path / "key.bin"
    key = os.urandom(32)
    key_file.write_bytes(key)
    log = tmp_path / "state.jsonl"
    # --ideal: which setpoint the vehicle obeyed is told by its position to 0.3 m
    args = ["--link", f"udpin:127.0.0.1:{port}", "--speedup", str(SPEEDUP),
            "--estimate-delay", "1", "--state-log", str(log), "--signing-key", str(key_file),
            "--require-signing", "--ideal"]
    with start_sim(args):
        gcs = Gcs(port, speedup=SPEEDUP, mode="udpout")
        attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            gcs.m.setup_signing(key, sign_outgoing=True)
            gcs.start_gcs_heartbeat()
            assert gcs.wait_heartbeat(5.0) is not None, "signed client gets no telemetry"
            # A genuine, signed force-disarm while on the ground: harmless now, replayed later.
            with gcs.lock:
                genuine = _force_disarm().pack(gcs.m.mav)
                gcs.m.mav.signing.timestamp += 1
                gcs.m.write(genuine)
            assert gcs.ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 2.0).result == 0
            time.sleep(gcs.wall_s(1.0))
            assert gcs.command_ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
            nan = math.nan
            assert gcs.command_ack(M.MAV_CMD_NAV_TAKEOFF, *[nan] * 7).result == 0
            gcs.start_setpoints(2.0, 0.0, -2.5, 0.0)
            time.sleep(gcs.wall_s(1.5))
            assert gcs.set_mode_px4(*PX4_OFFBOARD).result == 0
            assert gcs.wait_position(2.0, 0.0, -2.5, 0.3, 5.0) is not None

            target = ("127.0.0.1", port)
            attacks = [
                _packet(None, _force_disarm()),  # unsigned, as the GCS
                _packet(None, _force_disarm(), srcsys=66),  # unsigned, other sender
                _packet(os.urandom(32), _force_disarm()),  # wrong key
                _packet(os.urandom(32), _force_disarm(), timestamp=2**47),  # forged, huge ts
                genuine,  # replay of a correctly signed packet
                _packet(None, M.MAVLink_set_position_target_local_ned_message(
                    0, 1, 1, 1, 2552, -5, -5, -1, 0, 0, 0, 0, 0, 0, 0, 0)),
            ]
            for _ in range(3):
                for pkt in attacks:
                    attacker.sendto(pkt, target)
                time.sleep(gcs.wall_s(0.3))
            time.sleep(gcs.wall_s(1.0))
            # Still flying where the real client says, and the real client is not locked out.
            assert gcs.wait_mode(px4_mode(6, 0), 2.0) is not None
            assert gcs.wait_armed(True, 2.0) is not None
            gcs.setpoint = (2.0, 2.0, -2.5, 0.0)
            assert gcs.wait_position(2.0, 2.0, -2.5, 0.3, 5.0) is not None
        finally:
            gcs.close()
            attacker.close()
    records = read_jsonl(log)
    stop = records[-1]
    assert stop["kind"] == "stop" and stop["armed"] is True and stop["mode"] == "OFFBOARD"
    sig = stop["signing"]
    assert sig["unsigned_rejected"] >= 9 and sig["bad_signature"] >= 6 and sig["replayed"] >= 3
    assert [r["armed"] for r in records if r.get("event") == "armed"] == [True]
    states = [r for r in records if r["kind"] == "state"]
    assert min(s["north_m"] for s in states) > -0.1  # never flew to the attacker's point
