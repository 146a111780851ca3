"""The bench behind a UDP link: packet format, bench server, fault proxy, keys.

* :mod:`link.udp.protocol`: the packet format (version 2), the codec, the pairing challenge,
  the sequence filter and drop counters: the one module both ends import (the controller's
  end is :mod:`mpc.loop.remote`);
* :mod:`link.udp.valve`: which command the valve gets (:class:`CommandRule`), apart from
  sockets and clocks;
* :mod:`link.udp.session`: what each datagram does and what each sample sends
  (:class:`BenchSession`);
* :mod:`link.udp.server`: :class:`BenchServer`, the simulated bench on a socket, paced by
  the clock;
* :mod:`link.udp.proxy`: :class:`FaultProxy`, loss, delay, jitter, reordering, corruption
  and NaN between the two ends, seeded;
* :mod:`link.udp.key`: the shared key's file (mode 0600) and fingerprint.

``docs/hil.md`` describes the packet format, the pairing and the faults. These modules were
``plant/hil_*.py`` before issue 27; the old paths are deprecated aliases for one release.
"""

from .key import create_key_file, default_key_path, fingerprint, load_or_create_key, read_key_file
from .protocol import MAX_SAMPLES, Kind, Packet, PacketCodec, PacketError, Status, new_key
from .proxy import FaultProxy, Faults
from .server import WATCHDOG_MAX, BenchServer, ServerReport
from .session import BenchSession
from .valve import CommandRule

__all__ = ["BenchServer", "BenchSession", "CommandRule", "FaultProxy", "Faults", "Kind", "MAX_SAMPLES", "Packet",
           "PacketCodec", "PacketError", "ServerReport", "Status", "WATCHDOG_MAX", "create_key_file",
           "default_key_path", "fingerprint", "load_or_create_key", "new_key", "read_key_file"]
