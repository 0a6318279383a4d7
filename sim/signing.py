"""MAVLink 2 message signing: key files, outgoing signatures, incoming checks.

Incoming checks are our own and follow the spec order (notes section 5): the signature is
verified first and only a correctly signed packet may advance a stream's timestamp.
pymavlink's check stores the timestamp before comparing the hash, which would let a forged
packet with a huge timestamp lock the real client out; hence this module.
"""

from __future__ import annotations

import hashlib
import os
import struct
import time
from dataclasses import dataclass
from pathlib import Path

from sim.wire import mavlink

KEY_LEN = 32
SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01
NEW_STREAM_MAX_BEHIND = 6_000_000  # 1 minute in 10 us units
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})


class KeyFileError(ValueError):
    """A key file that cannot be used; str() is the one-line reason."""


def signing_timestamp_now() -> int:
    """Local signing time: 10 us units since 2015-01-01 (wall clock, not simulated)."""
    return int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)


def read_key(path: Path) -> bytes:
    """32 raw bytes, or 64 hex characters (one line)."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise KeyFileError(f"{path}: cannot read key: {exc.strerror or exc}") from None
    if len(raw) == KEY_LEN:
        return raw
    text = raw.strip()
    if len(text) == 2 * KEY_LEN:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (ValueError, UnicodeDecodeError):
            pass
    raise KeyFileError(f"{path}: a signing key is 32 bytes (raw) or 64 hex characters")


def make_key(path: Path) -> None:
    """Write a fresh random 32-byte key readable by the owner only (0600)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.write(fd, os.urandom(KEY_LEN))
    finally:
        os.close(fd)
    os.chmod(path, 0o600)


def setup_outgoing(mav: mavlink.MAVLink, key: bytes, link_id: int) -> None:
    """Sign everything `mav` sends."""
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = signing_timestamp_now()


def refresh_outgoing(mav: mavlink.MAVLink) -> None:
    """Keep outgoing timestamps at least at wall-clock time (pymavlink only adds 1 per packet)."""
    if mav.signing.sign_outgoing:
        mav.signing.timestamp = max(mav.signing.timestamp, signing_timestamp_now())


def split_frames(data: bytes) -> list[bytes]:
    """Cut a datagram into MAVLink v1/v2 frames; garbage between frames is skipped."""
    frames: list[bytes] = []
    i, n = 0, len(data)
    while i < n:
        stx = data[i]
        if stx == mavlink.PROTOCOL_MARKER_V2 and i + 3 <= n:
            size = 12 + data[i + 1] + (13 if data[i + 2] & mavlink.MAVLINK_IFLAG_SIGNED else 0)
        elif stx == mavlink.PROTOCOL_MARKER_V1 and i + 2 <= n:
            size = 8 + data[i + 1]
        else:
            i += 1
            continue
        if i + size > n:
            break
        frames.append(data[i:i + size])
        i += size
    return frames


@dataclass(slots=True)
class SigningStats:
    """Counters for the state log and tests."""

    accepted: int = 0
    unsigned_rejected: int = 0
    bad_signature: int = 0
    replayed: int = 0
    stale_stream: int = 0


class SignatureChecker:
    """Accepts or rejects each incoming frame by the signing rules."""

    def __init__(self, key: bytes | None, require: bool) -> None:
        self.key = key
        self.require = require and key is not None
        self.streams: dict[tuple[int, int, int], int] = {}
        self.local_ts = signing_timestamp_now()
        self.stats = SigningStats()

    def accept(self, frame: bytes) -> tuple[bool, str]:
        """(accepted, reason if not)."""
        if self.key is None:
            return True, ""
        signed = frame[0] == mavlink.PROTOCOL_MARKER_V2 and frame[2] & mavlink.MAVLINK_IFLAG_SIGNED
        if not signed:
            if not self.require:
                return True, ""
            msg_id = (frame[7] | frame[8] << 8 | frame[9] << 16) if frame[0] == 0xFD else frame[5]
            if msg_id in UNSIGNED_ALLOWED:
                return True, ""
            self.stats.unsigned_rejected += 1
            return False, "unsigned"
        expected = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
        if expected != frame[-6:]:
            self.stats.bad_signature += 1
            return False, "bad signature"
        link_id = frame[-13]
        tlow, thigh = struct.unpack("<IH", frame[-12:-6])
        timestamp = tlow | (thigh << 32)
        stream = (frame[5], frame[6], link_id)
        self.local_ts = max(self.local_ts, signing_timestamp_now())
        last = self.streams.get(stream)
        if last is not None:
            if timestamp <= last:
                self.stats.replayed += 1
                return False, "replayed"
        elif timestamp + NEW_STREAM_MAX_BEHIND < self.local_ts:
            self.stats.stale_stream += 1
            return False, "stale new stream"
        self.streams[stream] = timestamp
        self.local_ts = max(self.local_ts, timestamp)
        self.stats.accepted += 1
        return True, ""
