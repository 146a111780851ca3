"""Packet format of the hardware-in-the-loop link (UDP, one datagram per packet), version 2.

Every packet is a 36-byte header, a 32-byte payload and a trailer, all big-endian::

    offset size field
    0      4    magic          b"PMPC"
    4      1    version        2 (VERSION)
    5      1    kind           1 HELLO, 2 COMMAND, 3 MEASUREMENT, 4 BYE
    6      1    flags          bit 0: authenticated (HMAC trailer instead of CRC)
    7      1    reserved       0
    8      8    sequence       uint64, strictly increasing per sender
    16     8    timestamp_ns   uint64, the sender's monotonic clock (time.monotonic_ns)
    24     8    index          uint64, sample number (MEASUREMENT: the sample measured;
                               COMMAND: the measurement answered; HELLO/BYE: 0)
    32     4    payload_len    uint32, 32 in version 2
    36     8    value          float64 (MEASUREMENT: position in mm; COMMAND: command in V)
    44     8    aux            float64 (MEASUREMENT: the command in force at the bench when
                               it measured, V; COMMAND: the *basis*, the command in force
                               the move was computed from, V; HELLO/BYE: 0.0)
    52     8    ref            uint64 (MEASUREMENT: sequence number of the COMMAND packet
                               the command in force came from, 0 when it is the bench's own
                               neutral; COMMAND: the sequence number the sender believes
                               the basis came from, informative; HELLO/BYE: 0)
    60     4    status         uint32 bit field (:class:`Status`): HELD (no command took
                               effect during the sample just measured), NEUTRAL (the
                               command in force is the bench's neutral: before the first
                               command, watchdog, BYE), SAFE (COMMAND: the sender's safe
                               neutral, applied whatever its basis)
    64     4    reserved       0
    68     4|32 trailer        CRC32 of bytes 0..67 (no key), or HMAC-SHA256 of bytes
                               0..67 under the shared key

Pairing (authenticated links). A keyed bench does not pair with the first valid ``HELLO``:
it answers it with a challenge, a ``HELLO`` whose ``ref`` is a random 64-bit nonce drawn at
the start of the run, and pairs with the sender of a ``HELLO`` that carries that nonce and is
authenticated under the *session key* HMAC-SHA256(key, ``b"PMPC session"`` + nonce)
(:func:`session_key`). From then on both ends sign every packet with the session key. So a
packet captured in an earlier run (an old ``HELLO``, a whole old session of commands)
fails authentication in this one: an intruder who speaks first cannot pair without the
key, and cannot replay its way in. An unkeyed bench (``insecure``) pairs with the first
valid ``HELLO``, as before.

Version 2 replaced version 1 (the same header with a 16-byte payload without the echo),
which nothing speaks any more: a version-1 datagram is dropped as ``version`` like any other.

A receiver rejects, and counts by reason (:class:`DropCounters`), a datagram that is too
short or too long (``length``), has another magic (``magic``) or version (``version``), an
unknown kind (``kind``), a bad CRC (``crc``), a missing or wrong HMAC (``auth``: a keyed
receiver accepts no CRC packet, an unkeyed one no HMAC packet), and, through
:class:`SequenceFilter`, a sequence number not above the last accepted one from that sender
(``stale``: replays and copies overtaken; ``duplicate``: the last accepted one again).
Values are decoded as they are; whether a NaN may reach a valve or a controller is the
receiver's decision.

Redundant sending. Either end sends every datagram ``copies`` times (default
:data:`DEFAULT_COPIES`), the same bytes, so the same sequence number: the receiver takes
the first copy that arrives and drops the others as ``duplicate``. On a link that loses
packets independently at a rate ``q`` a sample's measurement or command is then lost at
``q**copies``, and the first of the copies' delays counts. A lost command costs more than a
late one: the valve holds the previous command for the whole sample and, under a slew
limit, the move is never caught up (``docs/hil.md``).
"""

from __future__ import annotations

import hashlib
import hmac
import math
import secrets
import struct
import time
import zlib
from collections import Counter
from dataclasses import dataclass
from enum import IntEnum, IntFlag

from ..errors import LinkTypeError, LinkValueError

__all__ = ["MAGIC", "VERSION", "Kind", "Status", "Packet", "PacketError", "PacketCodec", "SequenceFilter",
           "DropCounters", "new_key", "session_key", "TS_RANGE", "MAX_SAMPLES", "check_link_period",
           "check_link_samples", "DEFAULT_COPIES", "MAX_COPIES", "check_copies", "MIN_SPLIT", "check_actuation_offset"]

MAGIC = b"PMPC"
VERSION = 2
_HEADER = struct.Struct("!4sBBBBQQQI")
_PAYLOAD = struct.Struct("!ddQI4x")
_BODY_LEN = _HEADER.size + _PAYLOAD.size
_CRC = struct.Struct("!I")
_MAC_LEN = hashlib.sha256().digest_size
_FLAG_AUTH = 0x01
_STATUS_MASK = 0x07
_SESSION_LABEL = b"PMPC session"

#: Sampling periods either end of the link accepts [s]: a bench sample needs a plant step,
#: a packet each way and a controller step, which a host does not do in much less than a
#: millisecond (``hil serve --Ts 1e-9`` never ended); longer than a second is no real time.
TS_RANGE = (1e-3, 1.0)

#: Most samples one run of either end logs (about 28 h at 10 ms; the logs grow with it).
MAX_SAMPLES = 10_000_000


#: The bench never advances its plant by less than this (s): a command arriving later than
#: the sample's end minus ``MIN_SPLIT`` acts over its last ``MIN_SPLIT``.
MIN_SPLIT = 1e-4


def check_actuation_offset(offset: object, Ts: float, error: type = LinkValueError) -> float:
    """Return the actuation offset as a float, 0 or in ``(MIN_SPLIT, Ts − MIN_SPLIT]``, or
    raise ``error`` naming it.

    Parameters
    ----------
    offset : object
        The actuation offset ``D`` (s): a command answering measurement ``k`` acts at
        ``k·Ts + D`` (:mod:`link.udp.session`).
    Ts : float
        Sampling period (s).
    error : type, optional
        The ``ValueError`` subclass to raise (the caller's package's). Default
        :class:`~link.errors.LinkValueError`.
    """
    ok = not isinstance(offset, bool) and isinstance(offset, (int, float)) and math.isfinite(offset)
    if not ok or not (float(offset) == 0.0 or MIN_SPLIT < float(offset) <= Ts - MIN_SPLIT):
        raise error(f"actuation_offset must be 0 or a number of seconds in ({MIN_SPLIT:g}, Ts - {MIN_SPLIT:g} = "
                    f"{Ts - MIN_SPLIT:g}], got {offset!r}")
    return float(offset)


def check_link_period(Ts: object, error: type = LinkValueError) -> float:
    """Return ``Ts`` as a float in :data:`TS_RANGE`, or raise ``error`` naming it.

    Parameters
    ----------
    Ts : object
        Sampling period of the link [s].
    error : type, optional
        The ``ValueError`` subclass to raise (the caller's package's). Default
        :class:`~link.errors.LinkValueError`.
    """
    lo, hi = TS_RANGE
    if isinstance(Ts, bool) or not isinstance(Ts, (int, float)) or not lo <= float(Ts) <= hi:
        raise error(f"Ts must be a sampling period in [{lo:g}, {hi:g}] s, got {Ts!r}")
    return float(Ts)


def check_link_samples(name: str, n: object, error: type = LinkValueError) -> int:
    """Return ``n`` as an int in [1, :data:`MAX_SAMPLES`], or raise ``error`` naming ``name``.

    Parameters
    ----------
    name : str
        Argument name for the message.
    n : object
        A number of samples.
    error : type, optional
        The ``ValueError`` subclass to raise. Default :class:`~link.errors.LinkValueError`.
    """
    if isinstance(n, bool) or not isinstance(n, (int, float)) or not math.isfinite(n) or not 1 <= n <= MAX_SAMPLES:
        raise error(f"{name} must be a number of samples in [1, {MAX_SAMPLES}], got {n!r}")
    return int(n)


def new_key() -> bytes:
    """A fresh random shared key: 64 hexadecimal characters (256 bits), as a key file holds it."""
    return secrets.token_hex(32).encode("ascii")


def session_key(key: bytes, nonce: int) -> bytes:
    """The key both ends sign with once paired: HMAC-SHA256(``key``, label + ``nonce``).

    Parameters
    ----------
    key : bytes
        The shared key.
    nonce : int
        The bench's challenge of this run (64-bit, ``ref`` of its ``HELLO``).
    """
    return hmac.new(bytes(key), _SESSION_LABEL + int(nonce).to_bytes(8, "big"), hashlib.sha256).digest()


class Kind(IntEnum):
    """Packet kinds of version 2 (as in version 1)."""

    HELLO = 1
    COMMAND = 2
    MEASUREMENT = 3
    BYE = 4


class Status(IntFlag):
    """The ``status`` bits of a packet (module docstring)."""

    NONE = 0
    HELD = 1
    NEUTRAL = 2
    SAFE = 4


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
    aux : float
        MEASUREMENT: the command in force at the bench (V); COMMAND: the basis (V).
    ref : int
        MEASUREMENT: sequence number of the command in force (0: the bench's neutral);
        COMMAND: the sequence number the basis is believed to come from.
    status : Status
        Status bits.
    """

    kind: Kind
    sequence: int
    timestamp_ns: int
    index: int
    value: float
    authenticated: bool = False
    aux: float = 0.0
    ref: int = 0
    status: Status = Status.NONE


class PacketError(LinkValueError):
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


#: Copies of every datagram an end sends by default (redundant sending, module docstring),
#: and the most accepted.
DEFAULT_COPIES = 2
MAX_COPIES = 8


def check_copies(copies: object, error: type[ValueError] = LinkValueError) -> int:
    """``copies`` as an int in [1, :data:`MAX_COPIES`], or raise ``error``.

    Parameters
    ----------
    copies : int
        Copies of every datagram to send.
    error : type, optional
        The ``ValueError`` subclass to raise. Default :class:`~link.errors.LinkValueError`.
    """
    if isinstance(copies, bool) or not isinstance(copies, int) or not 1 <= copies <= MAX_COPIES:
        raise error(f"copies must be an integer in [1, {MAX_COPIES}], got {copies!r}")
    return copies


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
        return self.rejection(sequence) is None

    def rejection(self, sequence: int) -> str | None:
        """:meth:`accept` with the drop-counter reason: None (fresh, now the last accepted),
        ``"duplicate"`` (the last accepted one again: a redundant copy, or a replay of it)
        or ``"stale"`` (older: a replay or a copy overtaken).

        Parameters
        ----------
        sequence : int
            Sequence number of a decoded packet.
        """
        if self.last is not None and sequence <= self.last:
            return "duplicate" if sequence == self.last else "stale"
        self.last = sequence
        return None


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
                raise LinkTypeError(f"key must be bytes or None, got {type(key).__name__}")
            if len(key) < 16:
                raise LinkValueError(f"key must hold at least 16 bytes, got {len(key)}")
            key = bytes(key)
        self._key = key
        self._seq = 0

    @property
    def authenticated(self) -> bool:
        """Whether this codec signs and requires HMACs."""
        return self._key is not None

    def for_session(self, nonce: int) -> "PacketCodec":
        """The codec of the session the bench's challenge ``nonce`` opens: signing with
        :func:`session_key`, numbering on from this codec's last sequence number.

        Parameters
        ----------
        nonce : int
            The bench's challenge.
        """
        if self._key is None:
            raise LinkValueError("an unkeyed codec has no session (pass a key)")
        codec = PacketCodec(session_key(self._key, nonce))
        codec._seq = self._seq
        return codec

    @property
    def last_sequence(self) -> int:
        """Sequence number of the last packet this codec numbered (0 before the first)."""
        return self._seq

    def encode(self, kind: Kind, index: int = 0, value: float = 0.0, *, aux: float = 0.0, ref: int = 0,
               status: int = 0, sequence: int | None = None, timestamp_ns: int | None = None) -> bytes:
        """One datagram.

        Parameters
        ----------
        kind : Kind
            Packet kind.
        index : int, optional
            Sample number, ``>= 0``. Default 0.
        value : float, optional
            Position (mm) or command (V). Default 0.0. NaN is encoded as given.
        aux : float, optional
            Echoed command in force (MEASUREMENT) or basis (COMMAND), V. Default 0.0.
        ref : int, optional
            Sequence-number reference (module docstring), ``>= 0``. Default 0.
        status : int, optional
            :class:`Status` bits. Default 0.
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
                + _PAYLOAD.pack(float(value), float(aux), int(ref), int(status)))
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
        value, aux, ref, status = _PAYLOAD.unpack_from(data, _HEADER.size)
        return Packet(kind=k, sequence=seq, timestamp_ns=ts, index=index, value=value, authenticated=auth,
                      aux=aux, ref=ref, status=Status(status & _STATUS_MASK))

