"""fly-mission over a bad link: loss and latency, random bytes and corrupt frames on its
port (issue 6). Judged on the simulator's state log and its camera's own records."""

from __future__ import annotations

import os
import random
import socket
import struct
import threading
from pathlib import Path

import pytest

from tests.integration.faults_support import (
    assert_each_capture_once,
    assert_landed_disarmed,
    assert_no_image_twice,
    dry,
    flight_records,
    fly,
    fly_cmd,
    free_udp_port,
    popen,
    sim_cmd,
    sim_log,
    stop,
)

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 45


def test_lossy_slow_link_completes_with_every_capture_once(tmp_path: Path):
    """20 % loss each way and 50 ms latency: complete, confirmed, no photo taken twice."""
    done, log_dir = fly(tmp_path, *dry("--loss", "0.2", "--latency", "50", seed=7))
    assert done.returncode == 0, done.stderr
    records = flight_records(log_dir)
    sim = sim_log(log_dir)
    stop_record = sim[-1]
    assert stop_record["kind"] == "stop"
    assert stop_record["datagrams_received"] > 0
    assert_each_capture_once(records)
    assert_no_image_twice(sim, records)
    assert_landed_disarmed(sim)
    assert records[-1]["event"] == "session_end" and records[-1]["outcome"] == "completed"


def _garbage(rng: random.Random) -> bytes:
    """Random bytes, a truncated frame, a frame with a bad CRC, or a valid frame from
    a stranger (another system id)."""
    mav = mavlink2.MAVLink(None, srcSystem=rng.randint(2, 250), srcComponent=1)
    mav.robust_parsing = True
    good = mav.heartbeat_encode(2, 12, 0, 0, 4).pack(mav)
    kind = rng.randrange(5)
    if kind == 0:
        return rng.randbytes(rng.randint(1, 300))
    if kind == 1:
        return good[:rng.randint(1, len(good) - 1)]  # truncated
    if kind == 2:
        bad = bytearray(good)
        bad[-1] ^= 0xFF  # bad CRC
        return bytes(bad)
    if kind == 3:  # a header that promises 255 bytes of payload, then stops
        return bytes([0xFD, 255, 0, 0, 0, 1, 1, 0, 0, 0]) + rng.randbytes(20)
    return good  # a well-formed heartbeat of an unknown "vehicle"


def test_random_bytes_and_corrupt_frames_do_not_disturb_the_client(tmp_path: Path):
    """Garbage on the client's port from the first moment (before the vehicle is found,
    so it reaches the parser) to the end: the mission completes unchanged."""
    port = free_udp_port()
    log_dir = tmp_path / "log"
    log_dir.mkdir()
    sim = popen(sim_cmd(port, log_dir / "sim_state.jsonl", "--seed", "3"))
    stop_spray = threading.Event()
    sent = [0]

    def spray() -> None:
        rng = random.Random(11)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            while not stop_spray.is_set():
                try:
                    s.sendto(_garbage(rng), ("127.0.0.1", port))
                    sent[0] += 1
                except OSError:
                    pass
                stop_spray.wait(0.002)

    sprayer = threading.Thread(target=spray, daemon=True)
    sprayer.start()
    try:
        client = popen(fly_cmd(log_dir, "--link", f"udpin:127.0.0.1:{port}", "--system-id", "1"),
                       stdout=tmp_path / "client.out")
        try:
            code = client.wait(timeout=35)
        finally:
            stop(client)
    finally:
        stop_spray.set()
        sprayer.join(timeout=2)
        stop(sim)
    out = (tmp_path / "client.out").read_text()
    assert code == 0, out
    assert sent[0] > 1000
    records = flight_records(log_dir)
    end = records[-1]
    assert end["event"] == "session_end" and end["outcome"] == "completed"
    assert end["wire"]["foreign"] > 0 or end["wire"]["bad_data"] > 0
    connected = next(r for r in records if r["event"] == "connected")
    assert connected["system_id"] == 1, "bound to the real vehicle, not a stranger"
    assert "Traceback" not in out
    sim_records = sim_log(log_dir / "sim_state.jsonl")
    assert_each_capture_once(records)
    assert_no_image_twice(sim_records, records)
    assert_landed_disarmed(sim_records)


def test_frames_are_packed_like_the_real_thing():
    """The garbage generator's 'good' frame is a valid MAVLink 2 frame (guards the test)."""
    rng = random.Random(1)
    mav = mavlink2.MAVLink(None, srcSystem=9, srcComponent=1)
    frame = mav.heartbeat_encode(2, 12, 0, 0, 4).pack(mav)
    parser = mavlink2.MAVLink(None)
    msg = parser.parse_char(frame)
    assert msg is not None and msg.get_type() == "HEARTBEAT"
    assert struct.unpack("B", frame[:1])[0] == 0xFD
    assert _garbage(rng)
