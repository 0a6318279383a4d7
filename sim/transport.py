"""UDP socket I/O and the link faults injected on it (loss, latency, jitter, outages).

Connection strings as pymavlink writes them: `udpout:HOST:PORT` sends to a listener (PX4
SITL's default, the client runs `udpin`), `udpin:HOST:PORT` (or `udp:`) binds and replies
to every peer it has accepted a packet from. One MAVLink frame per datagram. Faults apply to
each datagram in both directions, on simulated time; delayed datagrams keep their order.
"""

from __future__ import annotations

import errno
import heapq
import itertools
import select
import socket
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.autopilot import Window

MAX_PEERS = 8
RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
"""Asked-for receive buffer of the socket (the kernel caps it at net.core.rmem_max)."""
Address = tuple[str, int]


class LinkSpecError(ValueError):
    """A connection string this simulator cannot use; str() is the one-line reason."""


@dataclass(frozen=True, slots=True)
class LinkSpec:
    """Where to talk: mode 'udpin' (bind) or 'udpout' (send to)."""

    mode: str
    host: str
    port: int


def parse_link(text: str) -> LinkSpec:
    """Parse `udpin:HOST:PORT`, `udp:HOST:PORT` or `udpout:HOST:PORT`."""
    parts = text.split(":")
    if len(parts) != 3 or parts[0] not in ("udpin", "udp", "udpout"):
        raise LinkSpecError(f"--link {text!r}: expected udpin:HOST:PORT or udpout:HOST:PORT")
    mode = "udpout" if parts[0] == "udpout" else "udpin"
    host = parts[1] or "127.0.0.1"
    try:
        port = int(parts[2])
    except ValueError:
        raise LinkSpecError(f"--link {text!r}: port {parts[2]!r} is not a number") from None
    if not 0 < port < 65536:
        raise LinkSpecError(f"--link {text!r}: port must be 1..65535")
    return LinkSpec(mode, host, port)


@dataclass(frozen=True, slots=True)
class LinkFaults:
    """Per-datagram faults, both directions (simulated time)."""

    loss: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    outages: tuple[Window, ...] = ()

    def active(self) -> bool:
        """True if any fault is configured."""
        return bool(self.loss or self.latency_s or self.jitter_s or self.outages)


class UdpTransport:
    """The simulator's one socket; pymavlink packers write to it like a file."""

    def __init__(self, spec: LinkSpec, faults: LinkFaults, rng: np.random.Generator,
                 now_s: Callable[[], float]) -> None:
        self.spec = spec
        self.faults = faults
        self.rng = rng
        self.now_s = now_s
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # a starved loop's default 208 KiB buffer overflows at 100x setpoints: lost as if
        # on the link (the kernel caps the size at net.core.rmem_max)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        self.peers: list[Address] = []
        try:
            if spec.mode == "udpin":
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self.sock.bind((spec.host, spec.port))
            else:
                local = "127.0.0.1" if spec.host.startswith("127.") else ""
                self.sock.bind((local, 0))
                self.peers = [(socket.gethostbyname(spec.host), spec.port)]
        except OSError as exc:
            self.sock.close()
            raise LinkSpecError(f"cannot open {spec.mode}:{spec.host}:{spec.port}: "
                                f"{exc.strerror or exc}") from None
        self.sock.setblocking(False)
        self._out: list[tuple[float, int, bytes]] = []
        self._in: list[tuple[float, int, bytes, Address]] = []
        self._order = itertools.count()
        self._last_out_due = 0.0
        self._last_in_due = 0.0
        self.sent = 0
        self.received = 0
        self.dropped_out = 0
        self.dropped_in = 0
        self._faulty = faults.active()  # LinkFaults is frozen: decided once, not per datagram

    # ----- faults ------------------------------------------------------------------------
    def _in_outage(self, now_s: float) -> bool:
        return any(w.contains(now_s) for w in self.faults.outages)

    def _lost(self, now_s: float) -> bool:
        if self._in_outage(now_s):
            return True
        return self.faults.loss > 0 and self.rng.random() < self.faults.loss

    def _delay_s(self) -> float:
        f = self.faults
        d = f.latency_s
        if f.jitter_s > 0:
            d += self.rng.uniform(-f.jitter_s, f.jitter_s)
        return max(0.0, d)

    # ----- outgoing ----------------------------------------------------------------------
    def write(self, data: bytes) -> None:
        """Called by pymavlink for each packed frame."""
        if self._faulty:
            now = self.now_s()
            if self._lost(now):
                self.dropped_out += 1
                return
            delay = self._delay_s()
            if delay > 0 or self._out:
                due = max(self._last_out_due, now + delay)
                self._last_out_due = due
                heapq.heappush(self._out, (due, next(self._order), bytes(data)))
                return
        self._send(data if type(data) is bytes else bytes(data))

    def _send(self, data: bytes) -> None:
        for peer in self.peers:
            try:
                self.sock.sendto(data, peer)
                self.sent += 1
            except OSError:
                pass  # nobody listening yet (ICMP refused) or buffer full: a lost datagram

    def flush(self, now_s: float) -> None:
        """Send delayed datagrams whose time has come."""
        while self._out and self._out[0][0] <= now_s:
            _, _, data = heapq.heappop(self._out)
            self._send(data)

    # ----- incoming ----------------------------------------------------------------------
    def wait(self, timeout_wall_s: float) -> None:
        """Block until the socket is readable or the timeout passes."""
        try:
            select.select([self.sock], [], [], max(0.0, timeout_wall_s))
        except InterruptedError:
            pass

    def receive(self) -> list[tuple[bytes, Address]]:
        """Datagrams that have arrived (after loss and delay)."""
        now = self.now_s()
        ready: list[tuple[bytes, Address]] = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                break
            except OSError as exc:
                if exc.errno in (errno.ECONNREFUSED, errno.ECONNRESET):
                    continue
                break
            self.received += 1
            if self._faulty:
                if self._lost(now):
                    self.dropped_in += 1
                    continue
                delay = self._delay_s()
                if delay > 0 or self._in:
                    due = max(self._last_in_due, now + delay)
                    self._last_in_due = due
                    heapq.heappush(self._in, (due, next(self._order), data, addr))
                    continue
            ready.append((data, addr))
        while self._in and self._in[0][0] <= now:
            _, _, data, addr = heapq.heappop(self._in)
            ready.append((data, addr))
        return ready

    def add_peer(self, addr: Address) -> None:
        """udpin: remember a sender we accepted a packet from, to reply to it."""
        if self.spec.mode != "udpin" or addr in self.peers:
            return
        self.peers.append(addr)
        del self.peers[:-MAX_PEERS]

    def next_due(self) -> float:
        """Earliest simulated time a delayed datagram is due (inf if none)."""
        t = float("inf")
        if self._out:
            t = self._out[0][0]
        if self._in:
            t = min(t, self._in[0][0])
        return t

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()
