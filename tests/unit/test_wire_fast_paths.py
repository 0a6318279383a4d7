"""The wire's fast paths change nothing a caller can see.

The reader unpacks the hot telemetry frames itself (``link.wire._FAST_KINDS``) and the
setpoint stream packs its frames itself (``Wire._send_payload``). Frames made by
pymavlink's own encode+pack, with random and edge values (zeros that MAVLink 2 trims,
NaN, extremes, extension fields sent or trimmed), must give the same events, tlog
frames, stats and pymavlink counters as pymavlink's path (the same Wire code with the
fast tables switched off); sent setpoints must be the bytes pymavlink packs.
"""

from __future__ import annotations

import math
import os
import random
import socket
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from link import wire  # noqa: E402

KINDS = sorted(wire._FAST_KINDS)
NAMES = {msgid: mav.mavlink_map[msgid].msgname for msgid in KINDS}
SOURCES = ((1, 1), (1, 154), (1, 100), (2, 1), (1, 42))  # ids seen, and two foreigners
FLOAT_EDGES = (0.0, -0.0, math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e-45, 1.0)


def _value(rng: random.Random, ctype: str, zero: bool) -> float | int:
    if zero:
        return 0.0 if ctype in ("float", "double") else 0
    if ctype in ("float", "double"):
        return rng.choice(FLOAT_EDGES) if rng.random() < 0.3 else rng.uniform(-1e4, 1e4)
    bits = int("".join(c for c in ctype if c.isdigit()))
    if ctype.startswith("u"):
        return rng.choice((0, 1, (1 << bits) - 1, rng.randrange(1 << bits)))
    low, high = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
    return rng.choice((low, -1, high, rng.randrange(low, high + 1)))


def _random_message(rng: random.Random, msgid: int, style: str):
    """A message of ``msgid`` with random fields (``style`` "random"), all zero ("zeros":
    the payload trims to one byte), the last few fields on the wire zero ("tail_zero":
    MAVLink 2 extension fields, which come last, trimmed, and the field before them
    cut short where its last bytes are zero), the first few zero ("head_zero"), or each
    field zero at random ("sparse")."""
    cls = mav.mavlink_map[msgid]
    wire_order = list(cls.ordered_fieldnames)
    array_of = dict(zip(wire_order, cls.array_lengths, strict=True))
    cut = rng.randrange(1, len(wire_order)) if len(wire_order) > 1 else 0
    zeros = {"random": set(), "zeros": set(wire_order), "tail_zero": set(wire_order[cut:]),
             "head_zero": set(wire_order[:cut]),
             "sparse": {name for name in wire_order if rng.random() < 0.5}}[style]
    args = []
    for name, ctype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        base, count = ctype.split("[")[0], array_of[name]
        args.append([_value(rng, base, name in zeros) for _ in range(count)] if count
                    else _value(rng, base, name in zeros))
    return cls(*args)


STYLES = ("zeros", "tail_zero", "head_zero", "sparse", "random")


def _frames(seed: int, per_kind: int) -> list[bytes]:
    """Whole unsigned frames of every fast kind, from pymavlink's encode+pack."""
    rng = random.Random(seed)
    frames = []
    for msgid in KINDS:
        for i in range(per_kind):
            system_id, comp = rng.choice(SOURCES)
            packer = mav.MAVLink(None, srcSystem=system_id, srcComponent=comp)
            packer.seq = rng.randrange(256)
            style = STYLES[i % len(STYLES)]
            frames.append(_random_message(rng, msgid, style).pack(packer))
    rng.shuffle(frames)
    return frames


def _with_crc(header_and_payload: bytes, msgid: int) -> bytes:
    crc = mav.x25crc(header_and_payload[1:])
    crc.accumulate(bytes([mav.mavlink_map[msgid].crc_extra]))
    return header_and_payload + crc.crc.to_bytes(2, "little")


def _odd_frames() -> list[bytes]:
    """Frames on the edges of the fast path: corrupt CRC, a payload longer than the
    message (pymavlink accepts it, cut), a short datagram, one with a byte too many,
    two frames in one datagram, MAVLink 1, a message not on the fast path."""
    p = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    good = p.local_position_ned_encode(1234, 1.5, -2.25, -3.0, 0.1, 0.2, 0.3).pack(p)
    corrupt = bytearray(good)
    corrupt[14] ^= 0x01
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    body = bytearray(good[:-2])
    body[1] += 3  # three payload bytes past the message's 28
    longer = _with_crc(bytes(body) + b"\x07\x08\x09", 32)
    ack = p.command_ack_encode(400, 4, 0, 0, 0, 0).pack(p)
    v1 = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    mav1 = mav.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(v1, force_mavlink1=True)
    text = p.statustext_encode(6, b"Takeoff detected").pack(p)
    return [good, bytes(corrupt), bytes(bad_crc), longer, ack, good[:-1], good + b"\x00",
            ack + good, mav1, text, bytes(range(20))]


class _Heard:
    """Everything one Wire made of the datagrams sent to it."""

    def __init__(self, link: wire.Wire) -> None:
        self.link = link
        self.events: list[str] = []
        self.idle_at: list[int] = []  # total_bytes_received at each idle callback
        self.decoded = 0  # calls of pymavlink's MAVLink.decode
        link.listen(lambda event: self.events.append(repr(event)))  # repr: NaN == NaN
        link.listen_idle(lambda: self.idle_at.append(link._conn.mav.total_bytes_received))
        original = link._conn.mav.decode

        def counted(msgbuf):
            self.decoded += 1
            return original(msgbuf)

        link._conn.mav.decode = counted

    def wait_through(self, total_bytes: int) -> None:
        """Until the reader has taken ``total_bytes`` and then found nothing more."""
        deadline = time.monotonic() + 20.0
        while total_bytes not in self.idle_at:
            if time.monotonic() > deadline:
                raise TimeoutError(f"the reader stopped at {self.idle_at[-1:]} bytes of "
                                   f"{total_bytes}")
            time.sleep(0.002)

    def summary(self) -> tuple:
        m = self.link._conn.mav
        stats = self.link.stats
        return (self.events, (stats.received, stats.bad_data, stats.foreign, stats.sent),
                (m.total_packets_received, m.total_bytes_received, m.total_receive_errors),
                dict(self.link._addr_of_system))


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tlog_frames(path: Path) -> list[bytes]:
    """The frames of a tlog (each after its 8-byte stamp), in order."""
    data = path.read_bytes()
    frames, at = [], 0
    while at < len(data):
        at += 8
        if data[at] == 253:
            length = data[at + 1] + 12 + (13 if data[at + 2] & 1 else 0)
        else:
            length = data[at + 1] + 8
        frames.append(data[at:at + length])
        at += length
    return frames


Batch = tuple[tuple[int, int, int] | None, list[bytes]]


@pytest.fixture
def sender():
    """The one socket both Wires of a comparison hear from (so they learn one address)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    yield sock
    sock.close()


def _hear(monkeypatch: pytest.MonkeyPatch, tmp_path: Path, sender: socket.socket, fast: bool,
          batches: list[Batch], signing_key: bytes | None = None
          ) -> tuple[tuple, list[bytes], int]:
    """Send ``batches`` of datagrams from ``sender`` to a real udpin Wire with its fast
    path on or off; before a batch, bind to its (system, component, component) when
    given. Returns what the Wire heard, its tlog's frames and how often pymavlink
    decoded a frame."""
    with monkeypatch.context() as patch:
        if not fast:
            patch.setattr(wire, "_FAST_KINDS", {})
        port = _free_port()
        tlog = tmp_path / f"{'fast' if fast else 'slow'}.tlog"
        link = wire.Wire(f"udpin:127.0.0.1:{port}", tlog, signing_key=signing_key)
        heard = _Heard(link)
        link.start()
        heard.wait_through(0)
    try:
        total = 0
        for bind_to, datagrams in batches:
            if bind_to is not None:
                link.bind(bind_to[0], frozenset(bind_to[1:]))
            for start in range(0, len(datagrams), 40):  # within the socket's buffer
                for datagram in datagrams[start:start + 40]:
                    sender.sendto(datagram, ("127.0.0.1", port))
                    total += len(datagram)
                heard.wait_through(total)
        summary = heard.summary()
    finally:
        link.close()
    return summary, _tlog_frames(tlog), heard.decoded


# ------------------------------------------------------------------ reading


def _slow_events(frame: bytes) -> tuple[str, tuple]:
    """What pymavlink's path makes of one frame: ``Wire._handle`` after
    ``_decode_whole_frame`` (a Wire that is never started: nothing else runs)."""
    link = wire.Wire(f"udpin:127.0.0.1:{_free_port()}")
    try:
        events: list = []
        link.listen(events.append)
        link._handle(wire._decode_whole_frame(link._conn.mav, frame))
        return repr(events), _counters(link)
    finally:
        link.close()


def _counters(link: wire.Wire) -> tuple:
    m, stats = link._conn.mav, link.stats
    return (stats.received, stats.bad_data, stats.foreign, m.total_packets_received,
            m.total_bytes_received, m.total_receive_errors)


@pytest.mark.parametrize("msgid", KINDS, ids=lambda msgid: NAMES[msgid])
def test_each_fast_kind_gives_pymavlinks_events(msgid: int) -> None:
    # the handlers the reader calls, frame by frame: random values, edges, trimmed
    # payloads, on the fast path and on pymavlink's, in one Wire each
    fast_link = wire.Wire(f"udpin:127.0.0.1:{_free_port()}")
    slow_link = wire.Wire(f"udpin:127.0.0.1:{_free_port()}")
    try:
        fast_events: list = []
        slow_events: list = []
        fast_link.listen(fast_events.append)
        slow_link.listen(slow_events.append)
        rng = random.Random(msgid)
        kind = wire._FAST_KINDS[msgid]
        lengths = set()
        for i in range(400):
            packer = mav.MAVLink(None, srcSystem=1, srcComponent=rng.choice((1, 154, 100)))
            style = STYLES[i % len(STYLES)]
            frame = _random_message(rng, msgid, style).pack(packer)
            lengths.add(len(frame))
            fast_link._handle_fast(kind, frame,
                                   wire._decode_fast_frame(fast_link._conn.mav, kind, frame))
            slow_link._handle(wire._decode_whole_frame(slow_link._conn.mav, frame))
            assert repr(fast_events) == repr(slow_events), frame.hex()
        assert _counters(fast_link) == _counters(slow_link)
        assert min(lengths) == 13 and max(lengths) == 12 + kind.size  # trimmed and full
    finally:
        fast_link.close()
        slow_link.close()


def test_odd_frames_come_out_as_on_pymavlinks_path() -> None:
    # a corrupt payload and a corrupt CRC are bad data, a longer payload is cut as
    # pymavlink cuts it; each through the fast handler against pymavlink's
    p = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    good = p.local_position_ned_encode(1234, 1.5, -2.25, -3.0, 0.1, 0.2, 0.3).pack(p)
    corrupt = bytearray(good)
    corrupt[14] ^= 0x01
    body = bytearray(good[:-2])
    body[1] += 3
    longer = _with_crc(bytes(body) + b"\x07\x08\x09", 32)
    kind = wire._FAST_KINDS[32]
    for frame, bad in ((bytes(corrupt), 1), (longer, 0), (good, 0)):
        link = wire.Wire(f"udpin:127.0.0.1:{_free_port()}")
        try:
            events: list = []
            link.listen(events.append)
            link._handle_fast(kind, frame, wire._decode_fast_frame(link._conn.mav, kind, frame))
            assert (repr(events), _counters(link)) == _slow_events(frame)
            assert link.stats.bad_data == bad
        finally:
            link.close()


def test_the_reader_hears_the_same_with_and_without_the_fast_path(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path, sender: socket.socket) -> None:
    # real datagrams into the real reader thread: every fast kind from five sources
    # (addresses learnt, ids filtered once bound), odd frames, bound mid-stream
    frames = _frames(seed=5, per_kind=60)
    odd = _odd_frames()
    batches: list[Batch] = [(None, frames[:300] + odd), ((1, 1, 154), frames[300:] + odd)]
    fast, fast_tlog, fast_decoded = _hear(monkeypatch, tmp_path, sender, True, batches)
    slow, slow_tlog, slow_decoded = _hear(monkeypatch, tmp_path, sender, False, batches)
    assert fast == slow
    assert fast_tlog == slow_tlog
    events, stats = fast[0], fast[1]
    assert len(events) > len(frames) // 2 and stats[2] > 0 and stats[1] >= 4  # foreign, bad
    # pymavlink decoded only what is not a whole fast-kind frame (odd frames, twice)
    assert slow_decoded >= len(frames) and fast_decoded < 2 * len(odd)


def test_a_signed_link_takes_pymavlinks_path(monkeypatch: pytest.MonkeyPatch,
                                             tmp_path: Path, sender: socket.socket) -> None:
    # unsigned frames on a signed link are refused (BAD_DATA) as before; signed ones
    # are checked by pymavlink whichever the table says
    key = bytes(range(32))
    signer = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    signer.signing.secret_key = key
    signer.signing.sign_outgoing = True
    signer.signing.link_id = 3
    signer.signing.timestamp = int((time.time() - 1420070400) * 1e5)  # 10 us since 2015
    signed = []
    for i in range(30):
        signed.append(signer.attitude_encode(i, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(signer))
        signer.seq = (signer.seq + 1) % 256
    unsigned = _frames(seed=9, per_kind=3)
    batches: list[Batch] = [(None, unsigned + signed)]
    fast, fast_tlog, fast_decoded = _hear(monkeypatch, tmp_path, sender, True, batches, key)
    slow, slow_tlog, slow_decoded = _hear(monkeypatch, tmp_path, sender, False, batches, key)
    assert fast == slow and fast_tlog == slow_tlog
    assert fast[1][:2] == (len(signed), len(unsigned))  # received, bad_data
    assert fast_decoded == slow_decoded == len(signed) + len(unsigned)


# ------------------------------------------------------------------ sending


def _setpoints(seed: int, count: int) -> list[tuple]:
    """send_position_target arguments: each mask, random and edge values."""
    rng = random.Random(seed)

    def number() -> float:
        if rng.random() < 0.25:
            return rng.choice((0.0, -0.0, math.nan, math.inf, -math.inf, 3.4e38, 1e-45))
        return rng.uniform(-500.0, 500.0)

    calls = []
    for i in range(count):
        boot_s = rng.choice((0.0, -1.0, 4294967.295, 1e7, rng.uniform(0.0, 3600.0)))
        position = (number(), number(), number(), number())
        velocity = (number(), number(), number()) if i % 3 else None
        accel = (number(), number(), number()) if i % 3 == 2 else None
        if i % 7 == 0:
            position, velocity, accel = (0.0, 0.0, 0.0, 0.0), None, None
        calls.append((boot_s, *position, velocity, accel))
    return calls


def _pymavlink_setpoint(link: wire.Wire, seq: int, call: tuple) -> bytes:
    """The frame pymavlink's encode+pack makes of ``call`` at sequence number ``seq``."""
    boot_s, north, east, down, yaw, velocity, accel = call
    mask = 2552 if velocity is None else 2496 if accel is None else 2048
    packer = mav.MAVLink(None, srcSystem=wire.GCS_SYSTEM_ID, srcComponent=wire.GCS_COMPONENT_ID)
    packer.seq = seq
    return packer.set_position_target_local_ned_encode(
        int(max(0.0, boot_s) * 1000) & 0xFFFFFFFF, link.bound_system or 0, 1, 1, mask,
        north, east, down, *(velocity or (0.0, 0.0, 0.0)), *(accel or (0.0, 0.0, 0.0)),
        yaw, 0.0).pack(packer)


def _sender(receiver: socket.socket, tmp_path: Path, name: str) -> wire.Wire:
    port = receiver.getsockname()[1]
    return wire.Wire(f"udpout:127.0.0.1:{port}", tmp_path / f"{name}.tlog")


def test_setpoints_are_the_bytes_pymavlink_packs(receiver: socket.socket,
                                                 tmp_path: Path) -> None:
    link = _sender(receiver, tmp_path, "fast")
    try:
        link.bind(7, frozenset({1}))
        masks = set()
        for i, call in enumerate(_setpoints(seed=1, count=600)):
            link.send_position_target(*call)
            got = receiver.recv(300)
            assert got == _pymavlink_setpoint(link, i % 256, call), (i, call)
            masks.add(int.from_bytes(got[10 + 48:10 + 50], "little"))
        assert masks == {2552, 2496, 2048}
        assert link._conn.mav.seq == 600 % 256
    finally:
        link.close()


def test_setpoints_interleave_with_other_messages(receiver: socket.socket,
                                                  tmp_path: Path) -> None:
    # every send takes the next sequence number, whichever path packs it
    link = _sender(receiver, tmp_path, "mixed")
    try:
        seqs, kinds = [], set()
        for i in range(300):
            link.send_position_target(float(i), 1.0, 2.0, -3.0, 0.5)
            if i % 4 == 0:
                link.send_heartbeat()
            if i % 9 == 0:
                link.send_command(1, wire.Command.ARM_DISARM, (1.0, 0, 0, 0, 0, 0, 0))
            while len(seqs) < i + 1 + i // 4 + 1 + i // 9 + 1:  # all sent so far
                frame = receiver.recv(300)
                seqs.append(frame[4])
                kinds.add(frame[7])
        assert seqs == [n % 256 for n in range(300 + 75 + 34)]
        assert kinds == {84, 0, 76}  # setpoints, heartbeats, commands
    finally:
        link.close()


def test_the_fast_and_the_pymavlink_send_agree(monkeypatch: pytest.MonkeyPatch,
                                               receiver: socket.socket, tmp_path: Path) -> None:
    # same wire bytes, counters and tlog frames as the path through pymavlink's send;
    # a number too large for a float32 fails the same way on both, using no seq
    calls = _setpoints(seed=2, count=200)
    results = []
    for fast in (True, False):
        with monkeypatch.context() as patch:
            if not fast:
                patch.setattr(wire, "_SETPOINT", None)
            link = _sender(receiver, tmp_path, f"send-{fast}")
            try:
                wire_bytes = []
                for i, call in enumerate(calls):
                    link.send_position_target(*call)
                    wire_bytes.append(receiver.recv(300))
                    if i % 50 == 0:
                        link.send_heartbeat()
                        wire_bytes.append(receiver.recv(300))
                        with pytest.raises(OverflowError):
                            link.send_position_target(1.0, 1e39, 0.0, 0.0, 0.0)
                m = link._conn.mav
                counters = (link.stats.sent, m.seq, m.total_packets_sent, m.total_bytes_sent)
            finally:
                link.close()
            results.append((wire_bytes, counters, _tlog_frames(tmp_path / f"send-{fast}.tlog")))
    assert results[0] == results[1]
    assert results[0][2] == results[0][0]  # the tlog holds what went out


def test_a_signing_link_signs_its_setpoints(receiver: socket.socket) -> None:
    key = bytes(range(32))
    link = wire.Wire(f"udpout:127.0.0.1:{receiver.getsockname()[1]}", signing_key=key)
    try:
        link.send_position_target(12.5, 1.0, 2.0, -3.0, 0.5)
        frame = receiver.recv(300)
    finally:
        link.close()
    checker = mav.MAVLink(None)
    checker.signing.secret_key = key
    msg = checker.decode(bytearray(frame))
    assert frame[2] & mav.MAVLINK_IFLAG_SIGNED and msg.get_signed()
    assert (msg.get_type(), msg.x, msg.time_boot_ms) == ("SET_POSITION_TARGET_LOCAL_NED", 1.0,
                                                         12500)


def test_trailing_zeros_are_trimmed_as_pymavlink_trims_them(receiver: socket.socket,
                                                            tmp_path: Path) -> None:
    # send_position_target always ends its payload with the frame (LOCAL_NED, 1), so
    # the trim is tried here with payloads of the same message that end in zeros
    link = _sender(receiver, tmp_path, "trim")
    packer = mav.MAVLink(None, srcSystem=wire.GCS_SYSTEM_ID, srcComponent=wire.GCS_COMPONENT_ID)
    cls = mav.MAVLink_set_position_target_local_ned_message
    try:
        lengths = set()
        for i, last in enumerate((0, 1, 2, 5, 11, 15, 16)):
            fields = [0] * 5 + [0.0] * 11  # encode order: time .. type_mask, x .. yaw_rate
            for name in cls.ordered_fieldnames[:last]:
                at = cls.fieldnames.index(name)
                fields[at] = 7 if at < 5 else -1.25
            msg = cls(*fields)
            packer.seq = i
            expected = msg.pack(packer)
            link._send_payload(wire._SETPOINT, msg.unpacker.pack(
                *(getattr(msg, name) for name in cls.ordered_fieldnames)))
            assert receiver.recv(300) == expected
            lengths.add(len(expected))
        assert lengths == {13, 20, 32, 56, 64, 65}  # time 7 trims to one byte: 13
    finally:
        link.close()
