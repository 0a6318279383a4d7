"""The mission protocol from the client's side: upload, download, compare, clear.

Upload (mavlink.io services/mission): MISSION_COUNT, then the vehicle asks for each item
with MISSION_REQUEST_INT and ends with MISSION_ACK. A silence longer than ``timeout_s``
(vehicle clock) resends what the vehicle last lacked (the COUNT, or the item it asked
for last), at most ``retries`` times in a row; a refusal (any MISSION_ACK result but
ACCEPTED) ends the upload with ``MissionRejected`` naming the result and the item.
Download is REQUEST_LIST -> COUNT, then REQUEST_INT per item, each retried the same way,
and a final ACK. ``upload_and_verify`` downloads what it uploaded and compares it
(1e-7 deg, 1 cm); whatever fails, it clears the vehicle's mission before raising, so a
half-uploaded or mismatched mission is never left to fly (ArduPilot's upload is not
atomic: a refused item leaves the ones before it stored).

ArduPilot keeps home in seq 0: ``vehicle_items`` puts a home item first for it, and the
comparison skips seq 0, which the vehicle overwrites with its own home.
"""

from __future__ import annotations

import collections
import math
import threading
from collections.abc import Sequence

from link import wire
from link.commands import LinkTimeout
from link.telemetry import VehicleClockEstimate
from mission.items import Command, Frame, MissionItem, MissionPlan

# What a download may differ from the upload by: MISSION_ITEM_INT carries degE7
# positions and float32 altitudes and params.
LATLON_TOLERANCE_DEG = 1e-7
ALTITUDE_TOLERANCE_M = 0.01
PARAM_RELATIVE_TOLERANCE = 1e-6


class MissionRejected(Exception):
    """The vehicle refused the mission; ``result`` says why, ``seq`` at which item."""

    def __init__(self, result: wire.MissionResult, seq: int | None, detail: str = "") -> None:
        self.result = result
        self.seq = seq
        where = f" at item {seq}" if seq is not None else ""
        extra = f": {detail}" if detail else ""
        super().__init__(f"vehicle refused the mission{where}: {result.name}{extra}")


def vehicle_items(plan: MissionPlan, autopilot: str) -> list[MissionItem]:
    """The items to upload: ``plan``'s, after a home item in seq 0 for ArduPilot."""
    items = list(plan.items)
    if autopilot == "ardupilot":
        lat, lon, alt = plan.home_lla
        items.insert(0, MissionItem(Command.NAV_WAYPOINT, Frame.GLOBAL,
                                    (0.0, 0.0, 0.0, 0.0, lat, lon, alt)))
    return items


def _same(a: float, b: float, abs_tol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= max(abs_tol, PARAM_RELATIVE_TOLERANCE * max(abs(a), abs(b)))


_SAME_FRAME = {5: 0, 6: 3}  # the *_INT frames are the same frames


def _flown_params(item: MissionItem) -> dict[int, float]:
    """The params (0-based) that decide how the vehicle flies ``item``: what a download
    is compared on. Autopilots store others quantized or not at all (ArduPilot keeps a
    waypoint's hold in whole seconds and drops its acceptance radius)."""
    command = int(item.command)
    if command in (Command.NAV_WAYPOINT, Command.NAV_TAKEOFF, Command.NAV_LAND):
        return {0: item.params[0]} if command == Command.NAV_WAYPOINT else {}
    if command == Command.CONDITION_YAW:
        return {0: item.params[0], 3: item.params[3]}
    if command == Command.IMAGE_START_CAPTURE:
        return {2: item.params[2]}
    if command == Command.DO_GIMBAL_MANAGER_PITCHYAW:
        return {0: item.params[0], 4: item.params[4]}
    if command == Command.DO_MOUNT_CONTROL:
        return {0: item.params[0]}  # ArduPilot keeps pitch, roll, yaw (not the mode)
    return {}


def differences(sent: Sequence[MissionItem], got: Sequence[MissionItem],
                autopilot: str) -> list[str]:
    """How ``got`` (downloaded) differs from ``sent`` (uploaded) in what the vehicle will
    fly: commands, positions (1e-7 deg, 1 cm), holds, yaws, image counts. Empty if not."""
    if len(sent) != len(got):
        return [f"{len(got)} items on the vehicle, {len(sent)} uploaded"]
    out = []
    first = 1 if autopilot == "ardupilot" else 0  # seq 0: the vehicle's own home
    for seq in range(first, len(sent)):
        a, b = sent[seq], got[seq]
        if int(a.command) != int(b.command):
            out.append(f"item {seq}: command {int(b.command)}, uploaded {int(a.command)}")
            continue
        if int(a.command) in (Command.NAV_WAYPOINT, Command.NAV_TAKEOFF, Command.NAV_LAND):
            frame_a, frame_b = (_SAME_FRAME.get(int(f), int(f)) for f in (a.frame, b.frame))
            if frame_a != frame_b:
                out.append(f"item {seq}: frame {int(b.frame)}, uploaded {int(a.frame)}")
            for k in (4, 5):
                if not abs(a.params[k] - b.params[k]) <= LATLON_TOLERANCE_DEG:
                    out.append(f"item {seq}: param{k + 1} {b.params[k]!r}, uploaded "
                               f"{a.params[k]!r}")
            if not _same(a.params[6], b.params[6], ALTITUDE_TOLERANCE_M):
                out.append(f"item {seq}: altitude {b.params[6]!r}, uploaded {a.params[6]!r}")
        for k, want in _flown_params(a).items():
            if not _same(want, b.params[k], 0.01):
                out.append(f"item {seq}: param{k + 1} {b.params[k]!r}, uploaded {want!r}")
    return out


class MissionTransfer:
    """Mission upload and download with the bound vehicle."""

    def __init__(self, link: wire.Wire, clock: VehicleClockEstimate, timeout_s: float,
                 retries: int, autopilot: str) -> None:
        self._link = link
        self._clock = clock
        self.timeout_s = timeout_s
        self.retries = retries
        self.autopilot = autopilot
        self._cond = threading.Condition()
        self._events: collections.deque[wire.Event] = collections.deque(maxlen=256)
        self.resends = 0
        link.listen(self._on_event, (wire.MissionRequest, wire.MissionAck, wire.MissionCount,
                                     wire.MissionItemIn))

    def _on_event(self, event: wire.Event) -> None:
        if isinstance(event, wire.MissionRequest | wire.MissionAck | wire.MissionCount
                      | wire.MissionItemIn):
            if getattr(event, "mission_type", 0) != 0:
                return
            with self._cond:
                self._events.append(event)
                self._cond.notify_all()

    def _drain(self) -> None:
        with self._cond:
            self._events.clear()

    def _next(self, kinds: tuple[type, ...]) -> wire.Event | None:
        """The next event of ``kinds`` within ``timeout_s`` on the vehicle's clock."""
        deadline = self._clock.deadline(self.timeout_s)
        with self._cond:
            while True:
                while self._events:
                    event = self._events.popleft()
                    if isinstance(event, kinds):
                        return event
                if deadline.expired():
                    return None
                self._cond.wait(timeout=min(0.02, max(0.001, self._clock.wall_for(
                    deadline.remaining_s()))))

    def _silence(self, tries: int, what: str) -> int:
        if tries >= self.retries:
            raise LinkTimeout(f"mission {what}: no answer after {tries + 1} tries")
        self.resends += 1
        return tries + 1

    def upload(self, items: Sequence[MissionItem]) -> None:
        """Upload ``items`` (seq = index); raises ``MissionRejected`` or ``LinkTimeout``."""
        self._drain()
        count = len(items)
        self._link.send_mission_count(count)
        last: int | None = None
        tries = 0
        while True:
            event = self._next((wire.MissionRequest, wire.MissionAck))
            if event is None:
                tries = self._silence(tries, "upload")
                if last is None:
                    self._link.send_mission_count(count)
                else:
                    self._send_item(items, last)
                continue
            tries = 0
            if isinstance(event, wire.MissionRequest):
                if not 0 <= event.seq < count:
                    raise MissionRejected(wire.MissionResult.INVALID_SEQUENCE, event.seq,
                                          f"the vehicle asked for item {event.seq} of "
                                          f"{count}")
                last = event.seq
                self._send_item(items, last)
            elif event.result is wire.MissionResult.ACCEPTED:
                if count == 0 or last == count - 1:
                    return
            else:
                raise MissionRejected(event.result, last)

    def _send_item(self, items: Sequence[MissionItem], seq: int) -> None:
        it = items[seq]
        self._link.send_mission_item(seq, int(it.frame), int(it.command), it.params,
                                     it.autocontinue)

    def download(self) -> list[MissionItem]:
        """The vehicle's mission, seq 0 first."""
        self._drain()
        tries = 0
        self._link.send_mission_request_list()
        while True:
            event = self._next((wire.MissionCount,))
            if event is not None:
                break
            tries = self._silence(tries, "download")
            self._link.send_mission_request_list()
        items: list[MissionItem] = []
        for seq in range(event.count):
            tries = 0
            self._link.send_mission_request(seq)
            while True:
                got = self._next((wire.MissionItemIn,))
                if got is not None and got.seq == seq:
                    break
                if got is None:
                    tries = self._silence(tries, f"download of item {seq}")
                    self._link.send_mission_request(seq)
            items.append(MissionItem(got.command, got.frame, got.params, got.autocontinue))
        self._link.send_mission_ack()
        return items

    def clear(self) -> None:
        """MISSION_CLEAR_ALL until acknowledged; raises ``MissionRejected`` if refused."""
        self._drain()
        tries = 0
        self._link.send_mission_clear()
        while True:
            event = self._next((wire.MissionAck,))
            if event is None:
                tries = self._silence(tries, "clear")
                self._link.send_mission_clear()
                continue
            if event.result is not wire.MissionResult.ACCEPTED:
                raise MissionRejected(event.result, None, "clearing the mission")
            return

    def upload_and_verify(self, items: Sequence[MissionItem]) -> list[MissionItem]:
        """Upload, download, compare; on any failure clear the vehicle's mission and raise."""
        try:
            self.upload(items)
            got = self.download()
            problems = differences(items, got, self.autopilot)
            if problems:
                raise MissionRejected(wire.MissionResult.INVALID, None,
                                      "downloaded mission differs: " + "; ".join(problems[:3]))
            return got
        except (MissionRejected, LinkTimeout):
            try:
                self.clear()
            except (MissionRejected, LinkTimeout):
                pass  # the first failure is the one to report
            raise
