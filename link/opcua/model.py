"""The information model of the OPC UA bench, shared by the server and the client.

Address space (namespace :data:`NAMESPACE_URI`; node ids are strings, ``ns=<index>;s=<id>``,
where the index is the one the server gives the namespace, see :func:`node_id`)::

    Objects/
      Bench/                       object         s=Bench
        Axis1/                     object         s=Bench.Axis1
          Position                 Double, mm     s=Bench.Axis1.Position        read
          Velocity                 Double, mm/s   s=Bench.Axis1.Velocity        read
          PressureA                Double, Pa     s=Bench.Axis1.PressureA       read (chamber 1)
          PressureB                Double, Pa     s=Bench.Axis1.PressureB       read (chamber 2)
          Command                  Double, V      s=Bench.Axis1.Command         write: authorised user
          CommandInForce           Double, V      s=Bench.Axis1.CommandInForce  read
          Status                   String         s=Bench.Axis1.Status          read (:class:`BenchStatus`)
          Sample                   Double[5]      s=Bench.Axis1.Sample          read (:data:`SAMPLE_FIELDS`)
          Faults/                  object         s=Bench.Axis1.Faults
            <counter>              UInt32         s=Bench.Axis1.Faults.<counter> (:data:`FAULT_COUNTERS`)
          Reset()                  method         s=Bench.Axis1.Reset           authorised user
          SafeStop()               method         s=Bench.Axis1.SafeStop        authorised user

Every analogue variable carries the properties ``EngineeringUnits`` (``EUInformation``,
UNECE code of :data:`UNITS`) and ``EURange`` (``Range``, :data:`RANGES`). ``Sample`` is the
one variable a controller subscribes to: the fields of one sample in one data change, so
that a notification never mixes two samples.
"""

from __future__ import annotations

from enum import Enum

__all__ = ["NAMESPACE_URI", "AXIS", "BenchStatus", "VARIABLES", "UNITS", "RANGES", "SAMPLE_FIELDS",
           "FAULT_COUNTERS", "METHODS", "node_id", "browse_path", "unece_unit_id", "UNECE_NAMESPACE"]

NAMESPACE_URI = "urn:pneumatic-mpc:bench"
AXIS = "Bench.Axis1"
UNECE_NAMESPACE = "http://www.opcfoundation.org/UA/units/un/cefact"


class BenchStatus(str, Enum):
    """Values of ``Status`` (a String, so a generic client shows them as they are).

    ``holding``: the bench's neutral command holds the piston (before the first command,
    after a watchdog trip or a ``Reset``); the next valid command makes it ``running``.
    ``running``: the written commands drive the valve. ``safe_stop``: ``SafeStop`` was
    called; neutral held and every write refused (``BadInvalidState``) until ``Reset``.
    """

    RUNNING = "running"
    HOLDING = "holding"
    SAFE_STOP = "safe_stop"

    @property
    def code(self) -> int:
        """The number carried in ``Sample`` (0 running, 1 holding, 2 safe stop)."""
        return _STATUS_CODES[self]

    @classmethod
    def from_code(cls, code: float) -> "BenchStatus":
        """The status of a ``Sample``'s ``status`` field.

        Parameters
        ----------
        code : float
            0, 1 or 2.
        """
        return _STATUS_BY_CODE[int(code)]


_STATUS_CODES = {BenchStatus.RUNNING: 0, BenchStatus.HOLDING: 1, BenchStatus.SAFE_STOP: 2}
_STATUS_BY_CODE = {v: k for k, v in _STATUS_CODES.items()}

#: The analogue variables of the axis, in address-space order.
VARIABLES = ("Position", "Velocity", "PressureA", "PressureB", "Command", "CommandInForce")

#: UNECE Recommendation 20 common codes (OPC UA Part 8, EUInformation).
UNITS = {
    "Position": ("MMT", "mm", "millimetre"),
    "Velocity": ("C16", "mm/s", "millimetre per second"),
    "PressureA": ("PAL", "Pa", "pascal"),
    "PressureB": ("PAL", "Pa", "pascal"),
    "Command": ("VLT", "V", "volt"),
    "CommandInForce": ("VLT", "V", "volt"),
}

#: ``EURange`` of each analogue variable (low, high); the command's is the range a write is
#: checked against, the others are the bench's physical ranges (stroke, supply).
RANGES = {
    "Position": (0.0, 500.0),
    "Velocity": (-2000.0, 2000.0),
    "PressureA": (0.0, 1.0e6),
    "PressureB": (0.0, 1.0e6),
    "Command": (0.0, 10.0),
    "CommandInForce": (0.0, 10.0),
}

#: The fields of ``Sample`` (a Double array), in order: the bench's sample number, the
#: position measured at it (mm), the command in force when it was measured (V), the number of
#: the command in force (the count of commands the bench has applied, 0 while the command in
#: force is its own neutral) and :attr:`BenchStatus.code`.
SAMPLE_FIELDS = ("index", "position_mm", "command_in_force_V", "command_number", "status")

#: Fault counters under ``Faults`` (UInt32, since the server started).
FAULT_COUNTERS = ("OutOfRange", "NonFinite", "SecondInSample", "RefusedInSafeStop", "SlewLimited",
                  "WatchdogTrips", "LateWakeups")

METHODS = ("Reset", "SafeStop")


def node_id(name: str, ns: int) -> str:
    """The node id string of a node of the axis.

    Parameters
    ----------
    name : str
        ``""`` for the axis, a variable (``"Position"``), a method, ``"Faults"`` or
        ``"Faults.<counter>"``.
    ns : int
        The namespace index of :data:`NAMESPACE_URI` on the server.

    Examples
    --------
    >>> node_id("Command", 2)
    'ns=2;s=Bench.Axis1.Command'
    """
    return f"ns={int(ns)};s={AXIS}{'.' + name if name else ''}"


def browse_path(name: str, ns: int) -> list[str]:
    """The browse path from ``Objects`` to a node of the axis (``["2:Bench", "2:Axis1", ...]``).

    Parameters
    ----------
    name : str
        As for :func:`node_id`.
    ns : int
        The namespace index of :data:`NAMESPACE_URI`.
    """
    parts = ["Bench", "Axis1"] + ([p for p in name.split(".") if p] if name else [])
    return [f"{int(ns)}:{p}" for p in parts]


def unece_unit_id(code: str) -> int:
    """The ``UnitId`` of a UNECE common code (OPC UA Part 8: its characters as bytes).

    Parameters
    ----------
    code : str
        Two or three ASCII characters, e.g. ``"MMT"``.

    Examples
    --------
    >>> unece_unit_id("VLT")
    5655636
    """
    value = 0
    for ch in code:
        value = (value << 8) | ord(ch)
    return value
