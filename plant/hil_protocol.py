"""Packet format of the hardware-in-the-loop link (UDP, one datagram per packet), version 1.

Every packet is a 36-byte header, a 16-byte payload and a trailer, all big-endian::

    offset size field
    0      4    magic          b"PMPC"
    4      1    version        1 (VERSION)
    5      1    kind           1 HELLO, 2 COMMAND, 3 MEASUREMENT, 4 BYE
    6      1    flags          bit 0: authenticated (HMAC trailer instead of CRC)
    7      1    reserved       0
    8      8    sequence       uint64, strictly increasing per sender
    16     8    timestamp_ns   uint64, the sender's monotonic clock (time.monotonic_ns)
    24     8    index          uint64, sample number (MEASUREMENT: the sample measured;
                               COMMAND: the measurement answered; HELLO/BYE: 0)
    32     4    payload_len    uint32, 16 in version 1
    36     8    value          float64 (MEASUREMENT: position in mm; COMMAND: command in V)
    44     8    aux            float64 (reserved for version 1, sent as 0.0)
    52     4|32 trailer        CRC32 of bytes 0..51 (no key), or HMAC-SHA256 of bytes
                               0..51 under the shared key

A receiver rejects, and counts by reason (:class:`DropCounters`), a datagram that is too
short or too long (``length``), has another magic (``magic``) or version (``version``), an
unknown kind (``kind``), a bad CRC (``crc``), a missing or wrong HMAC (``auth``: a keyed
receiver accepts no CRC packet, an unkeyed one no HMAC packet), and, through
:class:`SequenceFilter`, a sequence number not above the last accepted one from that sender
(``stale``: duplicates and replays). Values are decoded as they are; whether a NaN may
reach a valve or a controller is the receiver's decision.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
import time
import zlib
from collections import Counter
from dataclasses import dataclass
from enum import IntEnum

from .errors import PlantTypeError, PlantValueError

__all__ = ["MAGIC", "VERSION", "Kind", "Packet", "PacketError", "PacketCodec", "SequenceFilter",
           "DropCounters"]

MAGIC = b"PMPC"
VERSION = 1
_HEADER = struct.Struct("!4sBBBBQQQI")
_PAYLOAD = struct.Struct("!dd")
_BODY_LEN = _HEADER.size + _PAYLOAD.size
_CRC = struct.Struct("!I")
_MAC_LEN = hashlib.sha256().digest_size
_FLAG_AUTH = 0x01


class Kind(IntEnum):
    """Packet kinds of version 1."""

    HELLO = 1
    COMMAND = 2
    MEASUREMENT = 3
    BYE = 4


@dataclass(frozen=True)
class Packet:
    """One decoded packet.

    Attributes
    ----------
    kind : Kind
        What the packet carries.
    sequence : int
        Sender's sequence number.
    timestamp_ns : int
        Sender's monotonic clock at encoding (ns).
    index : int
        Sample number (see the module docstring).
    value : float
        Position (mm) or command (V); may be NaN or infinite.
    authenticated : bool
        Whether the packet carried a valid HMAC.
    """

    kind: Kind
    sequence: int
    timestamp_ns: int
    index: int
    value: float
    authenticated: bool = False


class PacketError(PlantValueError):
    """A datagram that is not a valid packet; ``reason`` is the drop-counter key.

    Parameters
    ----------
    reason : str
        One of ``length, magic, version, kind, crc, auth``.
    message : str
        Human-readable detail.
    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class DropCounters:
    """Dropped packets counted by reason (``Counter`` semantics: a missing reason is 0)."""

    def __init__(self) -> None:
        self._c: Counter[str] = Counter()

    def add(self, reason: str, n: int = 1) -> None:
        """Count ``n`` drops for ``reason``.

        Parameters
        ----------
        reason : str
            Drop reason, e.g. ``"crc"`` or ``"foreign"``.
        n : int, optional
            How many. Default 1.
        """
        self._c[reason] += n

    def __getitem__(self, reason: str) -> int:
        return self._c[reason]

    @property
    def total(self) -> int:
        """All drops."""
        return sum(self._c.values())

    def as_dict(self) -> dict[str, int]:
        """The counts as a plain, sorted dict."""
        return dict(sorted(self._c.items()))


class SequenceFilter:
    """Accept a sequence number only if it is above the last accepted one (replay and
    duplicate rejection, per sender)."""

    def __init__(self) -> None:
        self.last: int | None = None

    def accept(self, sequence: int) -> bool:
        """Whether ``sequence`` is fresh; a fresh one becomes the last accepted.

        Parameters
        ----------
        sequence : int
            Sequence number of a decoded packet.
        """
        if self.last is not None and sequence <= self.last:
            return False
        self.last = sequence
        return True


class PacketCodec:
    """Encode and decode packets; with ``key`` every packet is HMAC-SHA256 authenticated.

    Parameters
    ----------
    key : bytes or None, optional
        Shared secret (at least 16 bytes). ``None`` (default): CRC32 trailers, no
        authentication.

    Notes
    -----
    The codec numbers the packets it encodes (``sequence`` starts at 1 and increases by 1).
    """

    def __init__(self, key: bytes | None = None) -> None:
        if key is not None:
            if not isinstance(key, (bytes, bytearray)):
                raise PlantTypeError(f"key must be bytes or None, got {type(key).__name__}")
            if len(key) < 16:
                raise PlantValueError(f"key must hold at least 16 bytes, got {len(key)}")
            key = bytes(key)
        self._key = key
        self._seq = 0

    @property
    def authenticated(self) -> bool:
        """Whether this codec signs and requires HMACs."""
        return self._key is not None

    def encode(self, kind: Kind, index: int = 0, value: float = 0.0, *,
               sequence: int | None = None, timestamp_ns: int | None = None) -> bytes:
        """One datagram.

        Parameters
        ----------
        kind : Kind
            Packet kind.
        index : int, optional
            Sample number, ``>= 0``. Default 0.
        value : float, optional
            Position (mm) or command (V). Default 0.0. NaN is encoded as given.
        sequence : int or None, optional
            Override the codec's own numbering (tests and the fault proxy); default next.
        timestamp_ns : int or None, optional
            Default ``time.monotonic_ns()``.
        """
        if sequence is None:
            self._seq += 1
            sequence = self._seq
        ts = time.monotonic_ns() if timestamp_ns is None else int(timestamp_ns)
        flags = _FLAG_AUTH if self._key is not None else 0
        body = (_HEADER.pack(MAGIC, VERSION, int(Kind(kind)), flags, 0, int(sequence), ts, int(index),
                             _PAYLOAD.size)
                + _PAYLOAD.pack(float(value), 0.0))
        if self._key is not None:
            return body + hmac.new(self._key, body, hashlib.sha256).digest()
        return body + _CRC.pack(zlib.crc32(body))

    def decode(self, data: bytes) -> Packet:
        """Parse and verify a datagram, or raise :class:`PacketError` with the drop reason.

        Parameters
        ----------
        data : bytes
            The datagram as received.
        """
        if len(data) < _HEADER.size:
            raise PacketError("length", f"datagram of {len(data)} bytes is shorter than the header")
        magic, version, kind, flags, _, seq, ts, index, plen = _HEADER.unpack_from(data)
        if magic != MAGIC:
            raise PacketError("magic", f"bad magic {magic!r}")
        if version != VERSION:
            raise PacketError("version", f"unknown version {version} (this codec speaks {VERSION})")
        auth = bool(flags & _FLAG_AUTH)
        trailer = _MAC_LEN if auth else _CRC.size
        if plen != _PAYLOAD.size or len(data) != _BODY_LEN + trailer:
            raise PacketError("length", f"datagram of {len(data)} bytes, payload_len {plen}")
        body, tail = data[:_BODY_LEN], data[_BODY_LEN:]
        if self._key is not None:
            if not auth or not hmac.compare_digest(tail, hmac.new(self._key, body, hashlib.sha256).digest()):
                raise PacketError("auth", "missing or wrong HMAC")
        elif auth:
            raise PacketError("auth", "authenticated packet but no key configured")
        elif _CRC.unpack(tail)[0] != zlib.crc32(body):
            raise PacketError("crc", "CRC32 mismatch")
        try:
            k = Kind(kind)
        except ValueError:
            raise PacketError("kind", f"unknown kind {kind}") from None
        value, _aux = _PAYLOAD.unpack_from(data, _HEADER.size)
        return Packet(kind=k, sequence=seq, timestamp_ns=ts, index=index, value=value, authenticated=auth)

