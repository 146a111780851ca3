"""Key files of the authenticated link (:mod:`link.udp.protocol`): the bench's shared key,
generated at first start and kept in a file only its owner can read.

A key file holds the key as it is used (the bytes of the file, surrounding whitespace
stripped; a generated key is 64 hexadecimal characters). The default file is
``$XDG_CONFIG_HOME/pneumatic-mpc/hil.key`` (``~/.config/...`` without the variable): the bench
server creates it at its first start, mode 0600 in a folder of mode 0700, and the client on
the same account reads it from there. A key file that its group or others may read is
refused (as ssh refuses a private key others can read): anyone who can read it can drive
the bench.
"""

from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path

from ..errors import LinkValueError
from .protocol import PacketCodec, new_key

__all__ = ["default_key_path", "read_key_file", "create_key_file", "load_or_create_key", "fingerprint"]


class _KeyFileExists(LinkValueError):
    """The key file to create exists already."""


def default_key_path() -> Path:
    """``$XDG_CONFIG_HOME/pneumatic-mpc/hil.key``, or ``~/.config/pneumatic-mpc/hil.key``."""
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "pneumatic-mpc" / "hil.key"


def fingerprint(key: bytes) -> str:
    """A short, non-secret name of a key (first 12 hex digits of its SHA-256), to check that
    both ends use the same one.

    Parameters
    ----------
    key : bytes
        The key.
    """
    return hashlib.sha256(bytes(key)).hexdigest()[:12]


def read_key_file(path: str | os.PathLike[str]) -> bytes:
    """The key in ``path``, checked (at least 16 bytes; not readable by group or others).

    Parameters
    ----------
    path : str or os.PathLike
        The key file.

    Raises
    ------
    LinkValueError
        Missing or unreadable file, permissions too open, or a key too short (the message
        names ``key_file``).
    """
    p = Path(path)
    try:
        mode = p.stat().st_mode
        key = p.read_bytes().strip()
    except OSError as exc:
        raise LinkValueError(f"key_file: cannot read {p}: {exc.strerror or exc}") from None
    if os.name == "posix" and mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise LinkValueError(f"key_file: {p} may be read by its group or others (mode {stat.S_IMODE(mode):o}); "
                              f"anyone who reads it can drive the bench: chmod 600 {p}")
    try:
        PacketCodec(key)
    except LinkValueError as exc:
        raise LinkValueError(f"key_file: {p}: {exc}") from None
    return key


def create_key_file(path: str | os.PathLike[str]) -> bytes:
    """Generate a key (:func:`link.udp.protocol.new_key`) into a new file of mode 0600
    (its folder created with mode 0700); an existing file is never overwritten.

    Parameters
    ----------
    path : str or os.PathLike
        Where to write it.

    Raises
    ------
    LinkValueError
        The file exists already, or cannot be created.
    """
    p = Path(path)
    key = new_key()
    try:
        p.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise _KeyFileExists(f"key_file: {p} exists already; it is not overwritten") from None
    except OSError as exc:
        raise LinkValueError(f"key_file: cannot create {p}: {exc.strerror or exc}") from None
    with os.fdopen(fd, "wb") as fh:
        fh.write(key + b"\n")
    return key


def load_or_create_key(path: str | os.PathLike[str]) -> tuple[bytes, bool]:
    """``(key, created)``: the key of ``path``, generated into it first if it does not exist.

    Parameters
    ----------
    path : str or os.PathLike
        The key file.
    """
    try:
        return create_key_file(path), True
    except _KeyFileExists:              # also when another process created it just now
        return read_key_file(path), False
