"""The bench over OPC UA: server, client and the information model they share.

* :mod:`link.opcua.model`: the address space (``Objects/Bench/Axis1/...``), units, ranges,
  statuses, node ids;
* :mod:`link.opcua.bench`: which command the valve gets (watchdog, slew limit, refusals),
  sample by sample;
* :mod:`link.opcua.pki`, :mod:`link.opcua.access`: certificates and trust, users and roles;
* :mod:`link.opcua.nodes`: the axis in an asyncua address space, written at each sample;
* :mod:`link.opcua.server`: :class:`OpcUaBenchServer` (asyncua), SignAndEncrypt by default;
* :mod:`link.opcua.samples`: the client's buffer of measurements and what a fresh one is;
* :mod:`link.opcua.client`: :class:`OpcUaLink`, the controller's end (plant protocol and the
  link interface of :func:`mpc.loop.remote.run_link`).

``docs/opcua.md`` describes the information model, the security setup and how to connect a
client such as UaExpert.
"""

from .access import Credentials, read_password_file
from .bench import Bench, BenchSettings, CommandRefused, Snapshot
from .client import POLICIES, ClientSettings, OpcUaLink
from .model import NAMESPACE_URI, BenchStatus, node_id
from .pki import Pki
from .server import SECURE_POLICIES, OpcUaBenchServer, ServerReport, ServerSettings

__all__ = ["Bench", "BenchSettings", "BenchStatus", "ClientSettings", "CommandRefused", "Credentials",
           "NAMESPACE_URI", "OpcUaBenchServer", "OpcUaLink", "POLICIES", "Pki", "SECURE_POLICIES", "ServerReport",
           "ServerSettings", "Snapshot", "node_id", "read_password_file"]
