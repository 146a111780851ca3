"""The axis in an asyncua server's address space: built once, written at each sample.

:class:`AxisNodes` creates ``Objects/Bench/Axis1/`` as :mod:`link.opcua.model` describes it
(typed variables with ``EngineeringUnits`` and ``EURange``, ``Status``, ``Sample``, the fault
counters, the methods) and writes a :class:`link.opcua.bench.Snapshot` into it. What a write
of ``Command`` or a method call does is the server's business (the callbacks it passes in).
"""

from __future__ import annotations

from datetime import datetime, timezone
from typing import Any, Awaitable, Callable, Mapping

from asyncua import Server, ua
from asyncua.common.methods import uamethod

from .bench import Snapshot
from .model import AXIS, FAULT_COUNTERS, RANGES, SAMPLE_FIELDS, UNECE_NAMESPACE, UNITS, VARIABLES, unece_unit_id

__all__ = ["AxisNodes"]

_D = ua.VariantType.Double


def _value(v: Any, vt: ua.VariantType, ts: datetime) -> ua.DataValue:
    return ua.DataValue(ua.Variant(v, vt), SourceTimestamp=ts, ServerTimestamp=ts)


class AxisNodes:
    """The nodes of one axis (module docstring); build them with :meth:`build`.

    Parameters
    ----------
    server : asyncua.Server
        The server they live in.
    nodes : dict
        Name (``"Position"``, ``"Faults.OutOfRange"`` ...) -> asyncua node.
    """

    def __init__(self, server: Server, nodes: dict[str, Any]) -> None:
        self.server, self.nodes = server, nodes
        self._faults: dict[str, int] = {}

    @classmethod
    async def build(cls, server: Server, idx: int, first: Snapshot,
                    on_command: Callable[[Any, Any, ua.DataValue], None],
                    methods: Mapping[str, Callable[[Any], Awaitable[None]]]) -> "AxisNodes":
        """Create the axis under ``Objects/Bench``.

        Parameters
        ----------
        server : asyncua.Server
            An initialised server.
        idx : int
            Namespace index of :data:`link.opcua.model.NAMESPACE_URI`.
        first : Snapshot
            The initial values.
        on_command : callable
            Value setter of ``Command`` (``asyncua.Server.set_attribute_value_setter``).
        methods : mapping
            ``"Reset"`` and ``"SafeStop"`` -> coroutine function ``(parent) -> None``.
        """
        bench = await server.nodes.objects.add_object(ua.NodeId("Bench", idx), ua.QualifiedName("Bench", idx))
        axis = await bench.add_object(ua.NodeId(AXIS, idx), ua.QualifiedName("Axis1", idx))
        initial = {"Position": first.position_mm, "Velocity": first.velocity_mm_s, "PressureA": first.pressure_a_pa,
                   "PressureB": first.pressure_b_pa, "Command": first.command_in_force,
                   "CommandInForce": first.command_in_force}
        nodes = {name: await _analog(axis, idx, name, initial[name]) for name in VARIABLES}
        nodes["Status"] = await axis.add_variable(ua.NodeId(f"{AXIS}.Status", idx), ua.QualifiedName("Status", idx),
                                                  ua.Variant(first.status.value, ua.VariantType.String))
        sample = await axis.add_variable(ua.NodeId(f"{AXIS}.Sample", idx), ua.QualifiedName("Sample", idx),
                                         ua.Variant(first.sample_array(), _D))
        await sample.write_value_rank(1)
        await sample.write_array_dimensions([len(SAMPLE_FIELDS)])
        nodes["Sample"] = sample
        faults = await axis.add_object(ua.NodeId(f"{AXIS}.Faults", idx), ua.QualifiedName("Faults", idx))
        for c in FAULT_COUNTERS:
            nodes[f"Faults.{c}"] = await faults.add_variable(
                ua.NodeId(f"{AXIS}.Faults.{c}", idx), ua.QualifiedName(c, idx), ua.Variant(0, ua.VariantType.UInt32))
        await nodes["Command"].set_writable()
        server.set_attribute_value_setter(nodes["Command"].nodeid, on_command)
        for name in ("Reset", "SafeStop"):
            nodes[name] = await axis.add_method(ua.NodeId(f"{AXIS}.{name}", idx), ua.QualifiedName(name, idx),
                                                uamethod(methods[name]), [], [])
        return cls(server, nodes)

    async def _write(self, name: str, v: Any, vt: ua.VariantType, ts: datetime) -> None:
        await self.server.write_attribute_value(self.nodes[name].nodeid, _value(v, vt, ts))

    async def publish(self, snap: Snapshot, faults: Mapping[str, int]) -> None:
        """Write a sample: ``Sample`` first (the controller's notification leaves before the
        variables meant for people), then the variables and the changed fault counters.

        Parameters
        ----------
        snap : Snapshot
            The sample.
        faults : mapping
            The fault counters now.
        """
        ts = datetime.now(timezone.utc)
        await self._write("Sample", snap.sample_array(), _D, ts)
        for name, v in (("Position", snap.position_mm), ("Velocity", snap.velocity_mm_s),
                        ("PressureA", snap.pressure_a_pa), ("PressureB", snap.pressure_b_pa),
                        ("CommandInForce", snap.command_in_force)):
            await self._write(name, v, _D, ts)
        await self._write("Status", snap.status.value, ua.VariantType.String, ts)
        for c, n in faults.items():
            if self._faults.get(c) != n:
                await self._write(f"Faults.{c}", n, ua.VariantType.UInt32, ts)
                self._faults[c] = n

    async def publish_command_state(self, snap: Snapshot) -> None:
        """``CommandInForce`` and ``Status`` at once (a method changed them between samples).

        Parameters
        ----------
        snap : Snapshot
            The bench now.
        """
        ts = datetime.now(timezone.utc)
        await self._write("CommandInForce", snap.command_in_force, _D, ts)
        await self._write("Status", snap.status.value, ua.VariantType.String, ts)


async def _analog(axis: Any, idx: int, name: str, initial: float) -> Any:
    """A Double variable with its ``EngineeringUnits`` and ``EURange`` properties."""
    var = await axis.add_variable(ua.NodeId(f"{AXIS}.{name}", idx), ua.QualifiedName(name, idx),
                                  ua.Variant(float(initial), _D))
    code, shown, text = UNITS[name]
    eu = ua.EUInformation(NamespaceUri=UNECE_NAMESPACE, UnitId=unece_unit_id(code),
                          DisplayName=ua.LocalizedText(shown), Description=ua.LocalizedText(text))
    await var.add_property(ua.NodeId(f"{AXIS}.{name}.EngineeringUnits", idx), ua.QualifiedName("EngineeringUnits", 0),
                           eu, datatype=ua.NodeId(ua.ObjectIds.EUInformation))
    lo, hi = RANGES[name]
    await var.add_property(ua.NodeId(f"{AXIS}.{name}.EURange", idx), ua.QualifiedName("EURange", 0),
                           ua.Range(Low=lo, High=hi), datatype=ua.NodeId(ua.ObjectIds.Range))
    return var
