"""The bench behind real-time links, the protocol shared by both ends.

:mod:`link.opcua` serves the simulated bench (:class:`plant.PneumaticCylinder`) as an OPC UA
server, signed and encrypted by default, and connects to it as a client that satisfies the
plant protocol (``step(u, Ts) -> mm``). The package depends on :mod:`plant` only; the
controllers (:mod:`mpc`) use it, never the other way round. :mod:`link.udp` serves it over
UDP (bench server, fault proxy), with the packet format both ends import from
:mod:`link.udp.protocol`.
"""

from .errors import LinkTimeoutError, LinkTypeError, LinkValueError

__all__ = ["LinkTimeoutError", "LinkTypeError", "LinkValueError"]
