"""Taking one photograph and knowing it was taken, exactly once.

PX4 (and any vehicle with a MAVLink camera component, compid 100-105): send
IMAGE_START_CAPTURE to the camera with p3 = 1 image and p4 = a sequence number, then wait
for CAMERA_IMAGE_CAPTURED with capture_result 1 and an ``image_index`` at or above the
index the new image must get (older indices are someone else's, or an earlier
session's, and never confirm this capture).

Idempotent across lost confirmations, lost acks and reconnects (issue 6):

- The sequence number belongs to the *capture*, not to the send: every retry of a
  capture whose outcome is unknown (no ack, no confirmation, link lost, the client
  resumed at the same row after an outage) sends the same number, so a camera that
  honours it (the spec; our simulator) answers with the confirmation of the photo it
  already took instead of taking a second one. Only a photo the camera *reported* as
  failed gets a new number.
- Before re-triggering, the image the camera would have taken is asked for by index
  (``REQUEST_MESSAGE(263, index)``); the index comes from CAMERA_CAPTURE_STATUS's
  ``image_count`` read when the camera is found, then from each confirmation.
- Each session starts its sequence numbers at a random base, so a new session (or
  ``--resume``) against a camera that still remembers an earlier session's numbers does
  not get an old photo's confirmation for a new capture.

ArduPilot (camera library inside the autopilot, compid 1): IMAGE_START_CAPTURE to the
autopilot, falling back to DO_DIGICAM_CONTROL when that is refused; the confirmation is
CAMERA_FEEDBACK (or CAMERA_IMAGE_CAPTURED). ArduPilot offers no re-request of a lost
CAMERA_FEEDBACK and is not known to honour the sequence number, so there a retry after a
lost feedback may take a second photo (ours are de-duplicated in the flight log; see
docs/reliability.md). A vehicle that acks but never confirms is reported as such, never
counted as a capture.
"""

from __future__ import annotations

import secrets
import threading
from collections.abc import Callable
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
    sequence: int  # the trigger's sequence number (p4 / p7)


@dataclass(frozen=True, slots=True)
class Missing:
    """An image that could not be confirmed after every attempt."""

    attempts: int
    reason: str
    unconfirmed: bool = False  # the last trigger's outcome is unknown: the image may exist


_SEQUENCE_SPAN = 2 ** 22
"""Sequence bases are drawn below this; p4 is a float32, exact up to 2**24."""
_STALE_MARGIN_S = 0.01
"""Vehicle s: a failure report shot this long before our trigger is an older attempt's."""
_FAILURE_GRACE_S = 0.5
"""Vehicle s to wait for a success after a failure report (see _wait_confirmation)."""
_STATUS_WAIT_S = 1.0
"""How long (vehicle s) to wait for CAMERA_CAPTURE_STATUS when the camera is found."""
_STATUS_TRIES = 3


@dataclass(slots=True)
class _Pending:
    """The capture in progress: kept across retries and reconnects until it is settled."""

    key: object
    sequence: int
    triggered: bool = False  # a trigger may have reached the camera


class CameraClient:
    """Triggers and confirms single images on the bound vehicle's camera."""

    def __init__(self, link: wire.Wire, commander: Commander, clock: VehicleClockEstimate, *,
                 component_id: int, on_autopilot: bool, timeout_s: float,
                 retries: int, sequence_base: int | None = None) -> None:
        self._commander = commander
        self._clock = clock
        self.component_id = component_id
        self._on_autopilot = on_autopilot
        self._use_digicam = False
        self.timeout_s = timeout_s
        self.retries = retries
        self.sequence_base = (secrets.randbelow(_SEQUENCE_SPAN) if sequence_base is None
                              else sequence_base)
        self._sequence = self.sequence_base
        self._pending: _Pending | None = None
        self._cond = threading.Condition()
        self._confirmed: list[wire.ImageCaptured] = []
        self._seen_indices: set[tuple[str, int]] = set()
        self._next_index: int | None = None  # the index the camera's next image gets
        self._image_count: int | None = None
        self.recovered = 0  # confirmations obtained by re-request or same-number resend
        self._poll: Callable[[], None] | None = None
        link.listen(self._on_event)

    # ------------------------------------------------------------ reader thread

    def _on_event(self, event: wire.Event) -> None:
        if isinstance(event, wire.CaptureStatus):
            if event.component_id == self.component_id:
                with self._cond:
                    self._image_count = event.image_count
                    self._cond.notify_all()
            return
        if not isinstance(event, wire.ImageCaptured):
            return
        with self._cond:
            if event.ok:
                key = (event.source, event.index)
                if key in self._seen_indices:
                    return  # a repeated confirmation of an image we already have
                self._seen_indices.add(key)
            self._confirmed.append(event)
            self._cond.notify_all()

    # ------------------------------------------------------------ set-up

    def discover(self) -> int | None:
        """Read the camera's image count (the next image's index); None if it won't say.

        Called at connect and again before every new capture: an earlier capture's image
        whose confirmation was lost (and which was then given up as missing) must not be
        taken for the next capture's when that one's confirmation is re-requested by index.
        """
        if self._on_autopilot:
            return None
        with self._cond:
            self._image_count = None  # only a fresh answer counts
        for _ in range(_STATUS_TRIES):  # the answer itself may be lost
            try:
                self._commander.send(wire.Command.REQUEST_MESSAGE,
                                     params(float(wire.Stream.CAMERA_CAPTURE_STATUS)),
                                     component_id=self.component_id)
            except (CommandDenied, LinkTimeout):
                continue
            deadline = self._clock.deadline(_STATUS_WAIT_S)
            with self._cond:
                while self._image_count is None and not deadline.expired():
                    self._cond.wait(timeout=0.02)
                if self._image_count is not None:
                    self._next_index = max(self._next_index or 0, self._image_count)
                    return self._image_count
        return None

    # ------------------------------------------------------------ one image

    def _trigger(self, sequence: int) -> None:
        if self._use_digicam:
            # p5 shoot = 1, p7 shot id; everything else 0 (ArduPilot traps NaN)
            self._commander.send(wire.Command.DO_DIGICAM_CONTROL,
                                 params(0, 0, 0, 0, 1, 0, sequence), poll=self._poll)
            return
        values = params(0, 0, 1, sequence)  # all cameras, 1 image, sequence number
        try:
            self._commander.send(wire.Command.IMAGE_START_CAPTURE, values,
                                 component_id=self.component_id, poll=self._poll)
        except CommandDenied as error:
            if not self._on_autopilot or error.result is wire.Result.TEMPORARILY_REJECTED:
                raise
            self._use_digicam = True  # ArduPilot without a MAVLink camera: the old command
            self._trigger(sequence)

    def _answers(self, event: wire.ImageCaptured, expected: int | None,
                 sent_s: float | None) -> bool:
        """Whether ``event`` is about the image this attempt is waiting for."""
        if not event.ok:
            # the camera says a shot failed: this attempt's, unless it was shot before
            # this attempt's trigger went out (a late report of an earlier attempt)
            return (sent_s is None or event.time_boot_s is None
                    or event.time_boot_s >= sent_s - _STALE_MARGIN_S)
        if expected is not None and event.source == "camera_image_captured":
            return event.index >= expected  # lower indices are older images
        return True

    def _wait_confirmation(self, after: int, expected: int | None, timeout_s: float,
                           sent_s: float | None = None) -> wire.ImageCaptured | None:
        """The confirmation for this capture arriving after position ``after``.

        A success wins over a failure report: a resent trigger (its ack was lost) can
        make the camera shoot again after a failed shot, and acting on the failure
        first would take one more image under a new number. So a failure is returned
        only once ``_FAILURE_GRACE_S`` has passed without a success.
        """
        deadline = self._clock.deadline(timeout_s)
        failure_deadline = None
        while True:
            with self._cond:
                answers = [e for e in self._confirmed[after:]
                           if self._answers(e, expected, sent_s)]
                success = next((e for e in answers if e.ok), None)
                if success is not None:
                    return success
                if answers and failure_deadline is None:
                    failure_deadline = self._clock.deadline(_FAILURE_GRACE_S)
                if failure_deadline is not None and failure_deadline.expired():
                    return answers[0]
                if deadline.expired():
                    return answers[0] if answers else None
                self._cond.wait(timeout=min(0.02, max(0.001, self._clock.wall_for(
                    deadline.remaining_s()))))
            if self._poll is not None:
                self._poll()

    def _can_request(self, expected: int | None) -> bool:
        return expected is not None and not self._use_digicam and not self._on_autopilot

    def _request_lost(self, expected_index: int) -> None:
        try:
            self._commander.send(wire.Command.REQUEST_MESSAGE,
                                 params(_IMAGE_CAPTURED_MESSAGE_ID, expected_index),
                                 component_id=self.component_id, retries=1, poll=self._poll)
        except (CommandDenied, LinkTimeout):
            pass  # the camera cannot resend it: the same-number trigger follows

    def _mark(self) -> tuple[int, int | None]:
        with self._cond:
            return len(self._confirmed), self._next_index

    def _done(self, event: wire.ImageCaptured, attempt: int) -> Confirmation:
        sequence = self._pending.sequence if self._pending is not None else self._sequence
        with self._cond:
            if event.source == "camera_image_captured":
                self._next_index = max(event.index + 1, self._next_index or 0)
        self._pending = None
        return Confirmation(image_index=event.index, time_s=self._clock.now_s(),
                            attempts=attempt, source=event.source, sequence=sequence)

    def capture(self, key: object = None, poll: Callable[[], None] | None = None
                ) -> Confirmation | Missing:
        """Take one image for capture ``key``; retry at the same pose up to ``retries`` times.

        Calling it again with the same ``key`` (after an exception from ``poll``, e.g. a
        link loss, or after a Missing) continues the same capture: the same sequence
        number, and first a re-request of the image that may already exist. ``poll`` runs
        between steps and may raise to interrupt the capture.
        """
        self._poll = poll
        try:
            return self._capture(key)
        finally:
            self._poll = None

    def _capture(self, key: object) -> Confirmation | Missing:
        poll = self._poll
        pending = self._pending
        if pending is None or pending.key != key:
            if self._can_request(self._next_index):
                self.discover()
            self._sequence += 1
            pending = self._pending = _Pending(key, self._sequence)
        reasons: list[str] = []
        for attempt in range(1, self.retries + 2):
            if poll is not None:
                poll()
            mark, expected = self._mark()
            if pending.triggered and self._can_request(expected):
                # the outcome of an earlier trigger is unknown: the image may exist
                self._request_lost(expected)
                event = self._wait_confirmation(mark, expected, self.timeout_s / 2)
                if event is not None and event.ok:
                    self.recovered += 1
                    return self._done(event, attempt)
                mark, expected = self._mark()
            sent_s = self._clock.now_s()
            try:
                pending.triggered = True
                self._trigger(pending.sequence)
            except CommandDenied as error:
                reasons.append(str(error))
                continue
            except LinkTimeout as error:
                reasons.append(str(error))
                continue
            event = self._wait_confirmation(mark, expected, self.timeout_s, sent_s)
            if event is None and self._can_request(expected):
                self._request_lost(expected)
                event = self._wait_confirmation(mark, expected, self.timeout_s, sent_s)
                if event is not None and event.ok:
                    self.recovered += 1
            if event is None:
                reasons.append("acknowledged, but no confirmation within "
                               f"{self.timeout_s:g} s")
                continue
            if not event.ok:
                reasons.append(f"camera reported image {event.index} failed")
                self._sequence += 1  # a failed photo: the next one is a new image
                pending.sequence = self._sequence
                pending.triggered = False
                continue
            return self._done(event, attempt)
        if pending.triggered and self._can_request(self._next_index):
            # the last photo's fate is unknown: ask for it once more before calling it
            # missing (a photo taken but unlogged would be retaken on --resume)
            mark, expected = self._mark()
            self._request_lost(expected)
            event = self._wait_confirmation(mark, expected, self.timeout_s)
            if event is not None and event.ok:
                self.recovered += 1
                return self._done(event, self.retries + 1)
        return Missing(attempts=self.retries + 1, reason="; ".join(reasons[-2:]),
                       unconfirmed=pending.triggered)

    def abandon(self) -> None:
        """Forget the capture in progress (it was recorded as missing)."""
        self._pending = None

    def unsettled(self) -> tuple[object, int] | None:
        """(key, sequence) of a capture triggered whose outcome never became known.

        The camera may hold that image; the flight log says so (``capture_unconfirmed``)
        rather than count it as taken or as not taken.
        """
        pending = self._pending
        if pending is None or not pending.triggered:
            return None
        return pending.key, pending.sequence
