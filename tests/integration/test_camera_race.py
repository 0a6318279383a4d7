"""The double-photo race of docs/reliability.md, staged exactly over loopback UDP.

A plain pymavlink peer plays a PX4 vehicle with a camera component. The first trigger
of a capture gets no ack and its shot fails (the failure is reported); the resend of the
same sequence number is acked and takes image 0, whose confirmation is lost, and a
re-request of it by index gets nothing. The real ``CameraClient`` (with the real
``Commander`` and ``Wire``) must log image 0 for the capture and trigger nothing more:
before the fix it acted on the failure report and took image 1 under a new number.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator

import pytest

from link import wire
from link.camera import CameraClient, Confirmation
from link.commands import Commander
from link.telemetry import Telemetry
from tests.integration.conftest import free_udp_port

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

pytestmark = pytest.mark.integration
TEST_TIMEOUT_S = 30
M = mavutil.mavlink
CAMERA = 100


class RaceCamera(threading.Thread):
    """The vehicle side: heartbeats and attitude (the clock), and the camera's answers."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                               source_component=1, dialect="ardupilotmega")
        self.t0 = time.monotonic()
        self.images = 0
        self.shots: list[tuple[int, int]] = []  # (sequence, result)
        self.first_seq: int | None = None
        self.first_sends = 0
        self.done = threading.Event()

    def _ms(self) -> int:
        return int((time.monotonic() - self.t0) * 1000)

    def _as(self, component: int) -> M.MAVLink:
        self.conn.mav.srcComponent = component
        return self.conn.mav

    def _shoot(self, seq: int, ok: bool, confirm: bool) -> None:
        self.shots.append((seq, int(ok)))
        index = self.images if ok else -1
        self.images += int(ok)
        if confirm or not ok:  # a failure is always reported
            self._as(CAMERA).camera_image_captured_send(
                self._ms(), 0, 0, 0, 0, 0, 0, [1.0, 0.0, 0.0, 0.0], index, int(ok), b"")

    def _command(self, msg) -> None:
        ack = self._as(CAMERA).command_ack_send
        if msg.command == M.MAV_CMD_IMAGE_START_CAPTURE:
            seq = int(msg.param4)
            if self.first_seq is None:
                self.first_seq = seq
            if seq == self.first_seq:
                self.first_sends += 1
                if self.first_sends == 1:  # its ack is lost; the shot fails
                    self._shoot(seq, ok=False, confirm=False)
                elif self.first_sends == 2:  # the resend: acked, image 0, confirmation lost
                    ack(msg.command, M.MAV_RESULT_ACCEPTED)
                    self._shoot(seq, ok=True, confirm=False)
                else:  # later resends of the same number: the photo exists, no new one
                    ack(msg.command, M.MAV_RESULT_ACCEPTED)
                return
            ack(msg.command, M.MAV_RESULT_ACCEPTED)
            self._shoot(seq, ok=True, confirm=True)
        elif msg.command == M.MAV_CMD_REQUEST_MESSAGE:
            ack(msg.command, M.MAV_RESULT_ACCEPTED)
            if int(msg.param1) == M.MAVLINK_MSG_ID_CAMERA_CAPTURE_STATUS:
                self._as(CAMERA).camera_capture_status_send(self._ms(), 0, 0, 0.0, 0, 1e4,
                                                            self.images)
            # CAMERA_IMAGE_CAPTURED by index: lost as well (nothing sent)
        else:
            ack(msg.command, M.MAV_RESULT_UNSUPPORTED)

    def run(self) -> None:
        next_beat = next_attitude = 0.0
        while not self.done.is_set():
            now = time.monotonic()
            if now >= next_beat:
                self._as(1).heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 4)
                self._as(CAMERA).heartbeat_send(M.MAV_TYPE_CAMERA, M.MAV_AUTOPILOT_INVALID,
                                                0, 0, 4)
                next_beat = now + 1.0
            if now >= next_attitude:
                self._as(1).attitude_send(self._ms(), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                next_attitude = now + 0.05
            msg = self.conn.recv_match(type="COMMAND_LONG", blocking=True, timeout=0.01)
            if msg is not None and msg.target_component in (0, CAMERA):
                self._command(msg)
        self.conn.close()


@contextlib.contextmanager
def _client_and(peer_class: type[RaceCamera]) -> Iterator[tuple[CameraClient, RaceCamera]]:
    """The real CameraClient (real Commander, Telemetry and Wire) bound to a staged peer
    that has been heard; both stopped on the way out."""
    port = free_udp_port()
    link = wire.Wire(f"udpin:127.0.0.1:{port}", None)
    telemetry = Telemetry(link)
    commander = Commander(link, telemetry.clock, timeout_s=0.5, retries=5)
    camera = CameraClient(link, commander, telemetry.clock, component_id=CAMERA,
                          on_autopilot=False, timeout_s=2.0, retries=2, sequence_base=1000)
    peer = peer_class(port)
    link.start()
    peer.start()
    try:
        deadline = time.monotonic() + 10
        while telemetry.state().heartbeat_s is None or telemetry.state().time_boot_s is None:
            assert time.monotonic() < deadline, "the peer was not heard"
            time.sleep(0.02)
        link.bind(1, frozenset({1, CAMERA}))
        yield camera, peer
    finally:
        peer.done.set()
        peer.join(timeout=2)
        link.close()


def test_resent_trigger_of_a_failed_shot_takes_the_image_and_nothing_more():
    with _client_and(RaceCamera) as (camera, peer):
        assert camera.discover() == 0
        result = camera.capture(key=0)
    assert peer.shots[:2] == [(1001, 0), (1001, 1)], "the race was staged"
    assert isinstance(result, Confirmation), result
    assert result.image_index == 0 and result.sequence == 1001
    assert peer.images == 1, f"the camera took {peer.images} images for one capture"
    assert len(peer.shots) == 2, peer.shots


class CountingCamera(RaceCamera):
    """A camera that answers everything (but the next count request once told to
    ignore it) and counts the count requests it gets."""

    def __init__(self, port: int) -> None:
        super().__init__(port)
        self.count_requests = 0
        self.ignore_next_count = False

    def _command(self, msg) -> None:
        ack = self._as(CAMERA).command_ack_send
        if msg.command == M.MAV_CMD_IMAGE_START_CAPTURE:
            ack(msg.command, M.MAV_RESULT_ACCEPTED)
            self._shoot(int(msg.param4), ok=True, confirm=True)
        elif (msg.command == M.MAV_CMD_REQUEST_MESSAGE
              and int(msg.param1) == M.MAVLINK_MSG_ID_CAMERA_CAPTURE_STATUS):
            self.count_requests += 1
            ack(msg.command, M.MAV_RESULT_ACCEPTED)
            if self.ignore_next_count:
                self.ignore_next_count = False
            else:
                self._as(CAMERA).camera_capture_status_send(self._ms(), 0, 0, 0.0, 0, 1e4,
                                                            self.images)
        else:
            ack(msg.command, M.MAV_RESULT_UNSUPPORTED)


@pytest.mark.parametrize("answered", [True, False])
def test_the_count_asked_for_ahead_is_used_or_asked_again(answered: bool) -> None:
    """prefetch_count: the trigger follows without a round trip for the count when its
    answer came while the vehicle held; when it did not, the capture reads the count
    itself (never triggers on no count), and the image is confirmed either way."""
    with _client_and(CountingCamera) as (camera, peer):
        assert camera.discover() == 0 and peer.count_requests == 1
        peer.count_requests = 0
        first = camera.capture(key=0)  # image 0, counted at the trigger
        peer.ignore_next_count = not answered
        camera.prefetch_count(1)
        time.sleep(0.3)  # the hold
        requests_before_trigger = peer.count_requests
        second = camera.capture(key=1)
    assert isinstance(first, Confirmation) and isinstance(second, Confirmation)
    assert (first.image_index, second.image_index) == (0, 1)
    assert requests_before_trigger == 2  # capture 0's own read, then the one ahead
    assert peer.count_requests == (2 if answered else 3)
    assert peer.images == 2
