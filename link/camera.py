"""Taking one photograph and knowing it was taken, exactly once.

PX4 (and any vehicle with a MAVLink camera component, compid 100-105): send
IMAGE_START_CAPTURE to the camera with p3 = 1 image and p4 = a sequence number, then wait
for CAMERA_IMAGE_CAPTURED with capture_result 1 and an ``image_index`` at or above the
index the new image must get (older indices are someone else's, or an earlier
session's, and never confirm this capture).

Idempotent across lost confirmations, lost acks and reconnects (issues 6 and 9):

- The sequence number belongs to the *capture*, not to the send: every retry of a
  capture whose outcome is unknown (no ack, no confirmation, link lost, the client
  resumed at the same row after an outage) sends the same number, so a camera that
  honours it (the spec; our simulator) answers with the confirmation of the photo it
  already took instead of taking a second one.
- A trigger without a confirmation is *settled* before anything else is decided: the
  commander may have resent it just before its ack came, so the client waits one
  command timeout after the last possible send, then reads the camera's image count
  again (CAMERA_CAPTURE_STATUS ``image_count``; the request goes out after every send
  of the trigger). A grown count is this capture's image, whose confirmation is asked
  for again (REQUEST_MESSAGE 263 by index; ArduPilot: 180, its last CAMERA_FEEDBACK)
  and else taken on the count's word; an unchanged count after a failure report means
  nothing was taken: only then a new number (``next_step``). This closes the race in
  which a resend of a failed shot's trigger took an image nobody logged while the
  next number took another (docs/reliability.md).
- Each session starts its sequence numbers at a random base, so a new session (or
  ``--resume``) against a camera that still remembers an earlier session's numbers does
  not get an old photo's confirmation for a new capture.

ArduPilot (camera library inside the autopilot, compid 1): IMAGE_START_CAPTURE to the
autopilot, falling back to DO_DIGICAM_CONTROL when that is refused; the confirmation is
CAMERA_FEEDBACK (img_idx from 1). ArduPilot 4.7 answers REQUEST_MESSAGE for
CAMERA_CAPTURE_STATUS and CAMERA_FEEDBACK (not 263), so it is counted like a camera
component. PX4's camera trigger on the autopilot refuses both: there a capture whose
confirmation is lost stays unknown (``Missing.unconfirmed``) and is not retaken. A
vehicle that acks but never confirms is reported as such, never counted as a capture.
"""

from __future__ import annotations

import enum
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
    shot_time_s: float | None = None  # vehicle clock at the shot, where the camera said


@dataclass(frozen=True, slots=True)
class Missing:
    """An image that could not be confirmed after every attempt."""

    attempts: int
    reason: str
    unconfirmed: bool = False  # the last trigger's outcome is unknown: the image may exist
    sequence: int | None = None  # unconfirmed: the number that image would carry


_SEQUENCE_SPAN = 2 ** 22
"""Sequence bases are drawn below this; p4 is a float32, exact up to 2**24."""
_STATUS_WAIT_S = 1.0
"""How long (vehicle s) to wait for CAMERA_CAPTURE_STATUS after asking for it."""
_STATUS_TRIES = 3
_NO_CAPTURE = object()
"""No capture's image count has been asked for ahead of time."""
_CAMERA_FEEDBACK_MESSAGE_ID = 180.0
"""MAVLINK_MSG_ID_CAMERA_FEEDBACK: ArduPilot resends its last one when asked (4.7 SITL)."""


class Next(enum.Enum):
    """What to do once a trigger without a confirmation has settled (``next_step``)."""

    TAKEN = "taken"  # the camera's count grew: its newest image is this capture's
    NEW_NUMBER = "new number"  # a reported failure and no image: trigger under a new number
    SAME_NUMBER = "same number"  # no failure known, or the camera can't count: same number


@dataclass(frozen=True, slots=True)
class Settled:
    """What a settled trigger left behind: no confirmation came, and then this."""

    failure_reported: bool  # the camera reported a failed shot for this capture
    count_before: int | None  # the camera's image count when the capture started
    count_after: int | None  # its count read after the trigger settled (None: won't say)

    @property
    def counted(self) -> bool:
        """Both counts are known: whether an image was taken is a fact, not a guess."""
        return self.count_before is not None and self.count_after is not None


def next_step(settled: Settled) -> Next:
    """Decide after a trigger that brought no confirmation, once no resend of it can still
    reach the camera.

    A grown count means an image was taken whose confirmation was lost: it is this
    capture's (nothing else triggers the camera), so it is never taken again. An unchanged
    count after a reported failure means nothing was taken: a new number. A camera that
    cannot count gets the same number: a camera that honours it never takes a second image
    under one number (the spec), and a new number could double a photo whose confirmation
    was lost (docs/reliability.md, the double-photo race).
    """
    if settled.counted:
        assert settled.count_before is not None and settled.count_after is not None
        if settled.count_after > settled.count_before:
            return Next.TAKEN
        if settled.failure_reported:
            return Next.NEW_NUMBER
    return Next.SAME_NUMBER


@dataclass(slots=True)
class _Pending:
    """The capture in progress: kept across retries and reconnects until it is settled."""

    key: object
    sequence: int
    count_before: int | None = None  # the camera's image count before this capture
    open: bool = False  # a trigger may have reached the camera; its outcome is not settled
    mark: int = 0  # position in the confirmations when the open trigger went out
    failed: bool = False  # the camera reported this sequence's shot failed
    settle_s: float = 0.0  # vehicle s after which no send of the trigger can still arrive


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
        self._image_count: int | None = None
        self.counts = False  # the camera answers CAMERA_CAPTURE_STATUS (set by discover)
        self._prefetched: object = _NO_CAPTURE  # the capture whose count was asked ahead
        self.recovered = 0  # confirmations obtained by re-request or by the camera's count
        self._poll: Callable[[], None] | None = None
        link.listen(self._on_event, (wire.CaptureStatus, wire.ImageCaptured))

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

        Called at connect, before every new capture and after a trigger that brought no
        confirmation: the count tells whether an image was taken (``next_step``). PX4's
        camera components and ArduPilot (4.5 on: REQUEST_MESSAGE 262 to the autopilot)
        answer; PX4's camera trigger refuses it (DENIED), and then nothing is counted.
        """
        with self._cond:
            self._image_count = None  # only a fresh answer counts
        for _ in range(_STATUS_TRIES):  # the answer itself may be lost
            try:
                self._commander.send(wire.Command.REQUEST_MESSAGE,
                                     params(float(wire.Stream.CAMERA_CAPTURE_STATUS)),
                                     component_id=self.component_id, poll=self._poll)
            except CommandDenied:
                return None  # this camera cannot count
            except LinkTimeout:
                continue
            deadline = self._clock.deadline(_STATUS_WAIT_S)
            with self._cond:
                while self._image_count is None and not deadline.expired():
                    self._cond.wait(timeout=0.02)
                if self._image_count is not None:
                    self.counts = True
                    return self._image_count
        return None

    def prefetch_count(self, key: object) -> None:
        """Ask for the image count now, for capture ``key`` about to begin, without
        waiting for the answer: the vehicle hovers before every capture, and the count
        read at the trigger was a round trip on the critical path (at 100x each wall
        millisecond is 0.1 s of the vehicle's clock). ``capture(key)`` uses the answer
        if it came, and reads the count itself if not. Nothing to ask for a camera that
        cannot count, or when ``key`` continues a capture already begun (its count is
        the one from before its first trigger)."""
        if not self.counts or (self._pending is not None and self._pending.key == key):
            return
        with self._cond:
            self._image_count = None  # only an answer from now on counts
            self._prefetched = key
        self._commander.send_once(wire.Command.REQUEST_MESSAGE,
                                  params(float(wire.Stream.CAMERA_CAPTURE_STATUS)),
                                  component_id=self.component_id)

    def _count_before(self, key: object) -> int | None:
        """The image count before capture ``key``'s first trigger: the answer asked for
        ahead of time if it came (``prefetch_count``), else read now."""
        with self._cond:
            prefetched, self._prefetched = self._prefetched, _NO_CAPTURE
            if prefetched == key and self._image_count is not None:
                return self._image_count
        return self.discover() if self.counts else None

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

    def _first_index(self) -> int:
        """The index the image after ``count`` images gets, minus ``count``: ArduPilot's
        CAMERA_FEEDBACK img_idx counts from 1, CAMERA_IMAGE_CAPTURED from 0."""
        return 1 if self._on_autopilot else 0

    def _answers(self, event: wire.ImageCaptured, count_before: int | None) -> bool:
        """Whether ``event`` (arrived since the trigger went out) is about this capture.

        A failure report always is: before this capture moved to a new number, every
        send of the old one had settled, so no earlier attempt can report any more.
        (Judging by the report's shot time failed at 20x: the client's estimate of the
        vehicle clock was ahead by more than the time from trigger to shot.)
        """
        if not event.ok or count_before is None:
            return True
        if event.source == "camera_image_captured" and not self._on_autopilot:
            return event.index >= count_before  # lower indices are older images
        if event.source == "camera_feedback":
            return event.index > count_before  # img_idx counts from 1
        return True

    def _wait(self, after: int, count_before: int | None, until: Callable[[], bool],
              success_only: bool = False) -> wire.ImageCaptured | None:
        """The first answer for this capture after position ``after`` (a success wins over
        a failure report seen at the same time), or None once ``until()`` holds."""
        while True:
            with self._cond:
                answers = [e for e in self._confirmed[after:] if self._answers(e, count_before)]
                success = next((e for e in answers if e.ok), None)
                if success is not None:
                    return success
                if answers and not success_only:
                    return answers[0]
                if until():
                    return None
                self._cond.wait(timeout=0.02)
            if self._poll is not None:
                self._poll()

    def _mark(self) -> int:
        with self._cond:
            return len(self._confirmed)

    def _done(self, pending: _Pending, index: int, source: str, attempt: int,
              shot_time_s: float | None = None) -> Confirmation:
        self._pending = None
        return Confirmation(image_index=index, time_s=self._clock.now_s(), attempts=attempt,
                            source=source, sequence=pending.sequence, shot_time_s=shot_time_s)

    def _confirmed_by(self, pending: _Pending, event: wire.ImageCaptured, attempt: int
                      ) -> Confirmation:
        """The capture confirmed by ``event``: its image, source and shot time."""
        return self._done(pending, event.index, event.source, attempt, event.time_boot_s)

    def capture(self, key: object = None, poll: Callable[[], None] | None = None
                ) -> Confirmation | Missing:
        """Take one image for capture ``key``; retry at the same pose up to ``retries`` times.

        Calling it again with the same ``key`` (after an exception from ``poll``, e.g. a
        link loss, or after a Missing) continues the same capture: the same sequence
        number, and first the settling of the trigger whose outcome is open. ``poll`` runs
        between steps and may raise to interrupt the capture.
        """
        self._poll = poll
        try:
            return self._capture(key)
        finally:
            self._poll = None

    def _capture(self, key: object) -> Confirmation | Missing:
        pending = self._pending
        if pending is None or pending.key != key:
            count = self._count_before(key)
            self._sequence += 1
            pending = self._pending = _Pending(key, self._sequence, count_before=count)
        reasons: list[str] = []
        for attempt in range(1, self.retries + 2):
            if self._poll is not None:
                self._poll()
            if pending.open:  # an earlier trigger (a link loss cut its wait short)
                done = self._settle(pending, attempt)
                if done is not None:
                    return done
            mark = pending.mark = self._mark()
            pending.open = True
            pending.failed = False
            try:
                self._trigger(pending.sequence)
            except (CommandDenied, LinkTimeout) as error:
                # a resend may still have been carried out: settled before the next try
                pending.settle_s = self._clock.now_s() + self._commander.timeout_s
                reasons.append(str(error))
                continue
            # an ack may answer an earlier send while the last resend is still on its way
            pending.settle_s = self._clock.now_s() + self._commander.timeout_s
            deadline = self._clock.deadline(self.timeout_s)
            event = self._wait(mark, pending.count_before, deadline.expired)
            if event is not None and event.ok:
                return self._confirmed_by(pending, event, attempt)
            if event is not None:
                pending.failed = True
                reasons.append(f"camera reported image {event.index} failed")
            else:
                reasons.append(f"acknowledged, but no confirmation within {self.timeout_s:g} s")
            done = self._settle(pending, attempt)
            if done is not None:
                return done
        if pending.open:  # the last trigger went unanswered: did it take an image?
            done = self._settle(pending, self.retries + 1)
            if done is not None:
                return done
        return Missing(attempts=self.retries + 1, reason="; ".join(reasons[-2:]),
                       unconfirmed=pending.open,
                       sequence=pending.sequence if pending.open else None)

    def _settle(self, pending: _Pending, attempt: int) -> Confirmation | None:
        """Let the open trigger settle, then find out whether it took an image.

        Waits until no resend of it can still reach the camera (a success confirmation
        arriving meanwhile ends the capture), then reads the camera's count: grown, the
        image is this capture's (its confirmation asked for again, else the count's word);
        unchanged, nothing was taken. Updates ``pending`` for the next trigger.
        """
        mark = pending.mark
        settle = self._clock.deadline(max(0.0, pending.settle_s - self._clock.now_s()))
        event = self._wait(mark, pending.count_before, settle.expired, success_only=True)
        if event is not None:
            return self._confirmed_by(pending, event, attempt)
        count_after = self.discover() if self.counts else None
        step = next_step(Settled(pending.failed, pending.count_before, count_after))
        if step is Next.TAKEN:
            assert pending.count_before is not None
            return self._fetch(pending, attempt, mark)
        if step is Next.NEW_NUMBER:
            self._sequence += 1
            pending.sequence = self._sequence
        if count_after is not None:
            pending.open = False  # counted: nothing was taken
            return None
        found = self._request_lost(pending, mark)  # can't count: ask for the image itself
        return None if found is None else self._confirmed_by(pending, found, attempt)

    def _fetch(self, pending: _Pending, attempt: int, mark: int) -> Confirmation:
        """The camera counted this capture's image: ask for its confirmation (pose, time);
        if that is lost too, the count's word is enough for the index."""
        assert pending.count_before is not None
        found = self._request_lost(pending, mark)
        self.recovered += 1
        if found is not None:
            return self._confirmed_by(pending, found, attempt)
        return self._done(pending, pending.count_before + self._first_index(),
                          "camera_capture_status", attempt)

    def _request_lost(self, pending: _Pending, mark: int) -> wire.ImageCaptured | None:
        """Ask for a lost confirmation: by index from a camera component, ArduPilot's last
        CAMERA_FEEDBACK from the autopilot; None when nothing came."""
        if self._on_autopilot:
            if not self.counts:
                return None  # PX4's camera trigger: no re-request at all
            request = params(_CAMERA_FEEDBACK_MESSAGE_ID)
        elif pending.count_before is None:
            return None
        else:
            request = params(_IMAGE_CAPTURED_MESSAGE_ID, pending.count_before)
        try:
            self._commander.send(wire.Command.REQUEST_MESSAGE, request,
                                 component_id=self.component_id, retries=1, poll=self._poll)
        except (CommandDenied, LinkTimeout):
            return None
        deadline = self._clock.deadline(self.timeout_s / 2)
        event = self._wait(mark, pending.count_before, deadline.expired, success_only=True)
        if event is not None:
            self.recovered += 1
        return event

    def abandon(self) -> None:
        """Forget the capture in progress (it was recorded as missing)."""
        self._pending = None

    def unsettled(self) -> tuple[object, int] | None:
        """(key, sequence) of a capture triggered whose outcome never became known.

        The camera may hold that image; the flight log says so (``capture_unconfirmed``)
        rather than count it as taken or as not taken.
        """
        pending = self._pending
        if pending is None or not pending.open:
            return None
        return pending.key, pending.sequence
