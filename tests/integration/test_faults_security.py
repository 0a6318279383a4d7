"""Intruders (issue 6): with MAVLink 2 signing an attacker on the vehicle's port cannot
disturb the flight; and the client hears only the vehicle it connected to (its ids and,
on UDP, its address), so a rogue vehicle or a spoofer elsewhere changes nothing.

Judged on the simulator's state log (armed throughout, poses, its camera's images) and its
signing counters.
"""

from __future__ import annotations

import os
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.integration.faults_support import (
    ROOT,
    assert_each_capture_once,
    assert_landed_disarmed,
    assert_no_image_twice,
    flight_records,
    fly_cmd,
    free_udp_port,
    log_has,
    logged_captures,
    popen,
    sim_cmd,
    sim_log,
    states,
    stop,
    wait_until,
)

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 60
M = mavlink2
FORCE_DISARM = 21196  # MAV_CMD_COMPONENT_ARM_DISARM p2: disarm even in the air
SPEEDUP = 10


def _make_key(path: Path) -> Path:
    done = subprocess.run([sys.executable, "-m", "sim.cli", "--make-key", str(path)],
                          cwd=ROOT, capture_output=True, text=True, timeout=20)
    assert done.returncode == 0, done.stderr
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert len(path.read_bytes()) == 32
    return path


def _packer(src_system: int, src_component: int, key: bytes | None = None) -> M.MAVLink:
    mav = M.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 7
        mav.signing.timestamp = int((time.time() - 1420070400) * 100_000) + 10_000_000
    return mav


def _attacks(wrong_key: bytes) -> list[bytes]:
    """Unsigned and wrongly signed disarm / land / setpoints, as the GCS's own ids."""
    out = []
    for mav in (_packer(255, 190), _packer(255, 190, wrong_key)):
        out.append(mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0,
                                           FORCE_DISARM, 0, 0, 0, 0, 0).pack(mav))
        out.append(mav.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 6,
                                           0, 0, 0, 0).pack(mav))  # PX4 AUTO.LAND
        out.append(mav.set_position_target_local_ned_encode(
            0, 1, 1, M.MAV_FRAME_LOCAL_NED, 2552, 5.0, 5.0, -0.2, 0, 0, 0, 0, 0, 0, 0,
            0).pack(mav))
    return out


def _client_frames(tlog: Path) -> list[bytes]:
    """Signed frames the client sent (from its own tlog): the replay material."""
    log = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    frames = []
    while True:
        msg = log.recv_match()
        if msg is None:
            break
        if msg.get_srcSystem() == 255 and msg.get_type() in (
                "COMMAND_LONG", "SET_POSITION_TARGET_LOCAL_NED"):
            frames.append(bytes(msg.get_msgbuf()))
    log.close()
    return frames


def test_signed_link_shrugs_off_unsigned_forged_and_replayed_packets(tmp_path: Path):
    key_file = _make_key(tmp_path / "key.bin")
    wrong = os.urandom(32)
    sim_port = free_udp_port()
    log_dir = tmp_path / "log"
    log_dir.mkdir()
    state_log = tmp_path / "sim_state.jsonl"
    sim = popen(sim_cmd(sim_port, state_log, "--signing-key", str(key_file),
                        "--require-signing", speedup=SPEEDUP, listen=True))
    sent = [0]
    try:
        client = popen(fly_cmd(log_dir, "--link", f"udpout:127.0.0.1:{sim_port}",
                               "--signing-key", str(key_file)), stdout=tmp_path / "out")
        try:
            wait_until(lambda: log_has(log_dir, lambda r: r["event"] == "takeoff_done"), 30,
                       "the take-off")
            replay = _client_frames(log_dir / "flight.tlog")
            assert replay, "signed client frames to replay"
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                until = time.monotonic() + 2.0
                while time.monotonic() < until and client.poll() is None:
                    for frame in _attacks(wrong) + replay[:40]:
                        s.sendto(frame, ("127.0.0.1", sim_port))
                        sent[0] += 1
                    time.sleep(0.05)
            code = client.wait(timeout=40)
        finally:
            stop(client)
    finally:
        stop(sim)
    assert code == 0, (tmp_path / "out").read_text()
    assert sent[0] > 100
    sim_records = sim_log(state_log)
    counters = sim_records[-1]["signing"]
    assert counters["unsigned_rejected"] > 0
    assert counters["bad_signature"] > 0
    assert counters["replayed"] > 0
    # armed from take-off to touchdown: the disarm never got through
    armed = [r["armed"] for r in states(sim_records)]
    first, last = armed.index(True), len(armed) - 1 - armed[::-1].index(True)
    assert all(armed[first:last + 1]), "disarmed mid-flight"
    records = flight_records(log_dir)
    assert_each_capture_once(records)
    assert_no_image_twice(sim_records, records)
    assert_landed_disarmed(sim_records)


def test_rogue_vehicle_and_spoofer_elsewhere_change_nothing(tmp_path: Path):
    """Unsigned link. After the client bound to system 1, a rogue sends from another
    address: heartbeats of a second vehicle (system 42), and with system 1's own ids a
    disarmed LAND heartbeat, LOCAL_POSITION_NED 40 m away, COMMAND_ACKs and
    CAMERA_IMAGE_CAPTURED confirmations. The client believes none of it, sends the rogue
    nothing, and the mission completes with the camera's real images."""
    port = free_udp_port()
    log_dir = tmp_path / "log"
    log_dir.mkdir()
    state_log = tmp_path / "sim_state.jsonl"
    sim = popen(sim_cmd(port, state_log, speedup=SPEEDUP))
    stop_rogue = threading.Event()
    heard = [0]

    def rogue() -> None:
        other = _packer(42, 1)
        ap = _packer(1, 1)
        cam = _packer(1, 100)
        index = 0
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.setblocking(False)
            while not stop_rogue.is_set():
                frames = [
                    other.heartbeat_encode(2, 12, 1, 0, 4).pack(other),
                    ap.heartbeat_encode(2, 12, 1, (4 << 16) | (6 << 24), 4).pack(ap),
                    ap.local_position_ned_encode(int(time.time() * 1000) & 0xFFFFFFFF, 40.0,
                                                 40.0, -9.0, 3.0, 0, 0).pack(ap),
                    ap.command_ack_encode(M.MAV_CMD_DO_SET_MODE, 0, 0, 0, 255, 190).pack(ap),
                    cam.command_ack_encode(M.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 0, 255,
                                           190).pack(cam),
                    cam.camera_image_captured_encode(0, 0, 0, 0, 0, 0, 0, [1, 0, 0, 0],
                                                     index % 50, 1, b"").pack(cam),
                ]
                index += 1
                for frame in frames:
                    try:
                        s.sendto(frame, ("127.0.0.1", port))
                    except OSError:
                        pass
                try:
                    while True:
                        s.recvfrom(65535)
                        heard[0] += 1
                except (BlockingIOError, OSError):
                    pass
                stop_rogue.wait(0.01)

    thread = threading.Thread(target=rogue, daemon=True)
    try:
        client = popen(fly_cmd(log_dir, "--link", f"udpin:127.0.0.1:{port}"),
                       stdout=tmp_path / "out")
        try:
            wait_until(lambda: log_has(log_dir, lambda r: r["event"] == "connected"), 20,
                       "the connection")
            thread.start()
            code = client.wait(timeout=40)
        finally:
            stop(client)
    finally:
        stop_rogue.set()
        if thread.is_alive():
            thread.join(timeout=2)
        stop(sim)
    assert code == 0, (tmp_path / "out").read_text()
    records = flight_records(log_dir)
    sim_records = sim_log(state_log)
    assert records[-1]["wire"]["foreign"] > 100, "the rogue's datagrams were dropped"
    assert heard[0] == 0, "the client sent the rogue nothing"
    assert_each_capture_once(records)
    assert_no_image_twice(sim_records, records)  # no fake confirmation counted
    for capture in logged_captures(records):
        # the real vehicle's hover error (within the capture's tolerance), not 40 m
        assert capture["position_error_m"] <= capture["tolerance_m"], \
            "the spoofed position was not believed"
    assert_landed_disarmed(sim_records)
