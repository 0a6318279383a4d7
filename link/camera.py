"""Taking one photograph and knowing it was taken.

PX4 (and any vehicle with a MAVLink camera component, compid 100-105): send
IMAGE_START_CAPTURE to the camera with p3 = 1 image and p4 = a sequence number that
rises with every new image (a resent command keeps its number, so the camera does not
take a second photo), then wait for CAMERA_IMAGE_CAPTURED with capture_result 1. A lost
confirmation is asked for again with REQUEST_MESSAGE(263, index) before a new image is
taken, so a flaky link does not double a photograph.

ArduPilot (camera library inside the autopilot, compid 1): IMAGE_START_CAPTURE to the
autopilot, falling back to DO_DIGICAM_CONTROL when that is refused; the confirmation is
CAMERA_FEEDBACK (or CAMERA_IMAGE_CAPTURED). A vehicle that acks but never confirms is
reported as such, never counted as a capture.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

from link import wire
from link.commands import CommandDenied, Commander, LinkTimeout, params
from link.telemetry import VehicleClockEstimate

_IMAGE_CAPTURED_MESSAGE_ID = float(wire.Stream.CAMERA_IMAGE_CAPTURED)


@dataclass(frozen=True, slots=True)
class Confirmation:
    """One confirmed image."""

    image_index: int
    time_s: float  # vehicle clock when the confirmation arrived
    attempts: int  # triggers it took (1 = first time)
    source: str  # which message confirmed it


@dataclass(frozen=True, slots=True)
class Missing:
    """An image that could not be confirmed after every attempt."""

    attempts: int
    reason: str


class CameraClient:
    """Triggers and confirms single images on the bound vehicle's camera."""

    def __init__(self, link: wire.Wire, commander: Commander, clock: VehicleClockEstimate, *,
                 component_id: int, on_autopilot: bool, timeout_s: float,
                 retries: int) -> None:
        self._commander = commander
        self._clock = clock
        self.component_id = component_id
        self._on_autopilot = on_autopilot
        self._use_digicam = False
        self.timeout_s = timeout_s
        self.retries = retries
        self._sequence = 0
        self._cond = threading.Condition()
        self._confirmed: list[wire.ImageCaptured] = []
        self._seen_indices: set[tuple[str, int]] = set()
        self._highest_index: int | None = None
        link.listen(self._on_event)

    def _on_event(self, event: wire.Event) -> None:
        if not isinstance(event, wire.ImageCaptured):
            return
        with self._cond:
            key = (event.source, event.index)
            if key in self._seen_indices:
                return  # a repeated confirmation of an image we already have
            self._seen_indices.add(key)
            if event.ok:
                self._highest_index = max(event.index, self._highest_index or event.index)
            self._confirmed.append(event)
            self._cond.notify_all()

    def _trigger(self) -> None:
        self._sequence += 1
        if self._use_digicam:
            # p5 shoot = 1, p7 shot id; everything else 0 (ArduPilot traps NaN)
            self._commander.send(wire.Command.DO_DIGICAM_CONTROL,
                                 params(0, 0, 0, 0, 1, 0, self._sequence))
            return
        values = params(0, 0, 1, self._sequence)  # all cameras, 1 image, sequence number
        try:
            self._commander.send(wire.Command.IMAGE_START_CAPTURE, values,
                                 component_id=self.component_id)
        except CommandDenied as error:
            if not self._on_autopilot or error.result is wire.Result.TEMPORARILY_REJECTED:
                raise
            self._use_digicam = True  # ArduPilot without a MAVLink camera: the old command
            self._trigger()

    def _wait_confirmation(self, after: int, timeout_s: float) -> wire.ImageCaptured | None:
        """The first confirmation arriving after position ``after`` of the list."""
        deadline = self._clock.deadline(timeout_s)
        with self._cond:
            while True:
                for event in self._confirmed[after:]:
                    return event
                if deadline.expired():
                    return None
                self._cond.wait(timeout=min(0.02, max(0.001, self._clock.wall_for(
                    deadline.remaining_s()))))

    def _request_lost(self, expected_index: int) -> None:
        try:
            self._commander.send(wire.Command.REQUEST_MESSAGE,
                                 params(_IMAGE_CAPTURED_MESSAGE_ID, expected_index),
                                 component_id=self.component_id, retries=0)
        except (CommandDenied, LinkTimeout):
            pass  # the camera cannot resend it: a new image will be taken

    def capture(self) -> Confirmation | Missing:
        """Take one image; retry at the same pose up to ``retries`` extra times."""
        reasons: list[str] = []
        for attempt in range(1, self.retries + 2):
            with self._cond:
                mark = len(self._confirmed)
                expected = None if self._highest_index is None else self._highest_index + 1
            try:
                self._trigger()
            except CommandDenied as error:
                reasons.append(str(error))
                continue
            except LinkTimeout as error:
                reasons.append(str(error))
                continue
            event = self._wait_confirmation(mark, self.timeout_s)
            if (event is None and expected is not None
                    and not self._use_digicam and not self._on_autopilot):
                self._request_lost(expected)
                event = self._wait_confirmation(mark, self.timeout_s)
            if event is None:
                reasons.append("acknowledged, but no confirmation within "
                               f"{self.timeout_s:g} s")
                continue
            if not event.ok:
                reasons.append(f"camera reported image {event.index} failed")
                continue
            return Confirmation(image_index=event.index, time_s=self._clock.now_s(),
                                attempts=attempt, source=event.source)
        return Missing(attempts=self.retries + 1, reason="; ".join(reasons[-2:]))
