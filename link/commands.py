"""COMMAND_LONG with its COMMAND_ACK: matching, resending, backing off, deadlines.

The ack is matched on its ``command`` field and the component it came from (acks of
different commands interleave: notes section 9). An unanswered command is resent after
``timeout_s`` with ``confirmation`` counting up, at most ``retries`` times; a command
the vehicle is too busy for (TEMPORARILY_REJECTED) is retried after a growing pause;
DENIED, UNSUPPORTED and FAILED are final. IN_PROGRESS extends the wait. Every wait is
on the vehicle's clock. Unused parameters are 0, never NaN: ArduPilot's SITL traps
floating-point exceptions.

A try is over when its time is up on the vehicle's clock *and* the vehicle has since
said a later time (an ack it sent before would have come first), or, silent, after
``STALL_WALL_S`` more of wall time. The clock estimate runs on while a loaded host
starves the vehicle or this client: at 20x a 0.5 s try is 25 ms of wall time, and
with tries ending on the estimate alone, 9 of 1,500 commands needed more than 6 tries
on a 20 %-loss link beside busy loops, one 17 (0.2 % expected from the loss alone).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from link import wire
from link.telemetry import VehicleClockEstimate

Params = tuple[float, float, float, float, float, float, float]
# After IN_PROGRESS, wait this many times the normal ack timeout (MAVSDK: 0.5 s -> 3 s).
_IN_PROGRESS_FACTOR = 6.0
STALL_WALL_S = 0.1
"""Wall seconds a try outlasts its deadline while the vehicle has said no later time (a
silent vehicle, or a host stall: as sim-vehicle's HOST_STALL_WALL_S)."""
_IN_PROGRESS_ROUNDS = 5.0
"""IN_PROGRESS acks extend the wait for the final answer to at most this many times
``timeout_s * _IN_PROGRESS_FACTOR`` in all (a vehicle repeating IN_PROGRESS for ever
must not hang the flight); then it is a LinkTimeout."""


def params(*values: float) -> Params:
    """Seven command parameters: the given ones, then zeros."""
    if len(values) > 7:
        raise ValueError(f"a command takes at most 7 parameters, got {len(values)}")
    return tuple(float(v) for v in values) + (0.0,) * (7 - len(values))  # type: ignore[return-value]


class CommandDenied(Exception):
    """The vehicle answered a command with a refusal; carries the command and result."""

    def __init__(self, command: wire.Command, result: wire.Result, detail: str = "") -> None:
        self.command = command
        self.result = result
        self.detail = detail
        extra = f" ({detail})" if detail else ""
        super().__init__(f"vehicle refused {command.name}: {result.name}{extra}")


class LinkTimeout(TimeoutError):
    """No answer in time; ``command`` is None when it was not a command that went unanswered."""

    def __init__(self, what: str, command: wire.Command | None = None,
                 result: wire.Result | None = None) -> None:
        self.command = command
        self.result = result
        super().__init__(what)


class Commander:
    """Sends commands to the bound vehicle and waits for their acks."""

    def __init__(self, link: wire.Wire, clock: VehicleClockEstimate, timeout_s: float,
                 retries: int) -> None:
        self._link = link
        self._clock = clock
        self.timeout_s = timeout_s
        self.retries = retries
        self._cond = threading.Condition()
        self._acks: list[wire.CommandAck] = []
        self.log: list[tuple[float, wire.Command, str]] = []  # (vehicle s, command, outcome)
        link.listen(self._on_event, (wire.CommandAck,))

    def _on_event(self, event: wire.Event) -> None:
        if isinstance(event, wire.CommandAck):
            with self._cond:
                self._acks.append(event)
                del self._acks[:-64]
                self._cond.notify_all()

    def _take_ack(self, command: wire.Command, component_id: int, timeout_s: float,
                  poll: Callable[[], None] | None = None) -> wire.CommandAck | None:
        deadline = self._clock.deadline(timeout_s)
        expired_wall_s: float | None = None
        while True:
            with self._cond:
                for i, ack in enumerate(self._acks):
                    if ack.command == int(command) and (component_id == 0
                                                         or ack.component_id == component_id):
                        del self._acks[i]
                        return ack
                if deadline.expired():
                    if self._clock.heard_s >= deadline.at_s:
                        return None  # the vehicle has moved on past it: no answer came
                    wall_s = time.monotonic()
                    expired_wall_s = wall_s if expired_wall_s is None else expired_wall_s
                    if wall_s - expired_wall_s >= STALL_WALL_S:
                        return None
                self._cond.wait(timeout=0.01 if expired_wall_s is not None else min(
                    0.02, max(0.001, self._clock.wall_for(deadline.remaining_s()))))
            if poll is not None:
                poll()  # outside the lock: it may raise to end the wait

    def _forget(self, command: wire.Command) -> None:
        with self._cond:
            self._acks = [a for a in self._acks if a.command != int(command)]

    def send_once(self, command: wire.Command, values: Params, *,
                  component_id: int = wire.AUTOPILOT_COMPONENT_ID) -> None:
        """Send ``command`` once and do not wait for its ack: for a request whose answer
        is a message, asked for ahead of time so that the answer is already there when
        it is needed (whoever needs it and finds none asks again with ``send``). Its
        ack is left for ``send`` to forget, as any stale ack."""
        self._link.send_command(component_id, command, values, 0)
        self.log.append((self._clock.now_s(), command, "sent"))

    def send(self, command: wire.Command, values: Params, *,
             component_id: int = wire.AUTOPILOT_COMPONENT_ID, timeout_s: float | None = None,
             retries: int | None = None, retry_rejected: bool = True,
             poll: Callable[[], None] | None = None) -> wire.CommandAck:
        """Send ``command`` until it is accepted; return the accepting ack.

        Raises ``CommandDenied`` for a refusal (after the retries, for
        TEMPORARILY_REJECTED) and ``LinkTimeout`` when no ack came. ``poll`` runs while
        waiting and may raise to abandon the command (a lost link, Ctrl-C).
        """
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        retries = self.retries if retries is None else retries
        self._forget(command)  # a stale ack of an earlier send must not answer this one
        confirmation = 0
        attempt = 0
        rejected_pause_s = timeout_s
        while True:
            self._link.send_command(component_id, command, values, confirmation)
            ack = self._take_ack(command, component_id, timeout_s, poll)
            if ack is not None and ack.result is wire.Result.IN_PROGRESS:
                # a vehicle may report progress for ever: the whole wait has a deadline
                overall = self._clock.deadline(timeout_s * _IN_PROGRESS_FACTOR
                                               * _IN_PROGRESS_ROUNDS)
                while ack is not None and ack.result is wire.Result.IN_PROGRESS:
                    if overall.expired():
                        self.log.append((self._clock.now_s(), command, "in_progress"))
                        raise LinkTimeout(f"{command.name} still in progress after "
                                          f"{overall.timeout_s:g} s", command)
                    ack = self._take_ack(command, component_id,
                                         timeout_s * _IN_PROGRESS_FACTOR, poll)
            if ack is None:
                if attempt >= retries:
                    self.log.append((self._clock.now_s(), command, "timeout"))
                    raise LinkTimeout(f"no answer to {command.name} after {attempt + 1} "
                                      f"tries", command)
                attempt += 1
                confirmation += 1
                continue
            if ack.result is wire.Result.ACCEPTED:
                self.log.append((self._clock.now_s(), command, "accepted"))
                return ack
            if (ack.result is wire.Result.TEMPORARILY_REJECTED and retry_rejected
                    and attempt < retries):
                attempt += 1
                confirmation = 0  # a new attempt, not a resend of the same one
                self._clock.sleep(rejected_pause_s)
                rejected_pause_s *= 2  # back off
                continue
            self.log.append((self._clock.now_s(), command, ack.result.name))
            raise CommandDenied(command, ack.result)
