"""asyncua's own client drives the server as a third party would: browse, read with units,
subscribe, write a command with credentials over an encrypted session."""

from __future__ import annotations

import asyncio

import pytest
from asyncua import ua

from _link_cases import PASSWORD, USER, serve, third_party_client
from link.opcua.model import FAULT_COUNTERS, NAMESPACE_URI, RANGES, VARIABLES, unece_unit_id


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    s = serve(tmp_path_factory.mktemp("opcua-interop"), watchdog=None)
    yield s
    s.server.stop()


class _Changes:
    def __init__(self) -> None:
        self.values: list = []
        self.event = asyncio.Event()

    def datachange_notification(self, node, val, data):
        self.values.append(val)
        if len(self.values) >= 4:
            self.event.set()


def test_a_third_party_client_browses_reads_subscribes_and_commands(served):
    async def go():
        client = await third_party_client(served.endpoint, served.client_pki, USER, PASSWORD)
        async with client:
            assert client.security_policy.Mode == ua.MessageSecurityMode.SignAndEncrypt
            ns = await client.get_namespace_index(NAMESPACE_URI)
            axis = await client.nodes.objects.get_child([f"{ns}:Bench", f"{ns}:Axis1"])
            names = {(await c.read_browse_name()).Name for c in await axis.get_children()}
            position = await axis.get_child(f"{ns}:Position")
            units = await (await position.get_child("0:EngineeringUnits")).read_value()
            eu_range = await (await position.get_child("0:EURange")).read_value()
            y = await position.read_value()
            command = await axis.get_child(f"{ns}:Command")
            await command.write_value(ua.DataValue(ua.Variant(6.5, ua.VariantType.Double)))
            changes = _Changes()              # the piston moves: the position changes every sample
            sub = await client.create_subscription(10, changes)
            await sub.subscribe_data_change(position)
            await asyncio.wait_for(changes.event.wait(), 120.0)     # (a hang guard only)
            status = await (await axis.get_child(f"{ns}:Status")).read_value()
            faults = {(await c.read_browse_name()).Name for c in
                      await (await axis.get_child(f"{ns}:Faults")).get_children()}
            await sub.delete()
            return names, units, eu_range, y, changes.values, status, faults

    names, units, eu_range, y, values, status, faults = asyncio.run(go())
    assert set(VARIABLES) | {"Status", "Sample", "Faults", "Reset", "SafeStop"} <= names
    assert units.UnitId == unece_unit_id("MMT") and units.DisplayName.Text == "mm"
    assert (eu_range.Low, eu_range.High) == RANGES["Position"]
    assert isinstance(y, float) and len(values) >= 4 and all(isinstance(v, float) for v in values)
    assert served.server.bench.rule.value == 6.5
    assert status in ("running", "holding") and faults == set(FAULT_COUNTERS)


def test_the_methods_safe_stop_and_reset_work_for_the_user(served):
    async def go():
        client = await third_party_client(served.endpoint, served.client_pki, USER, PASSWORD)
        async with client:
            ns = await client.get_namespace_index(NAMESPACE_URI)
            axis = await client.nodes.objects.get_child([f"{ns}:Bench", f"{ns}:Axis1"])
            await axis.call_method(f"{ns}:SafeStop")
            refused = None
            try:
                await (await axis.get_child(f"{ns}:Command")).write_value(
                    ua.DataValue(ua.Variant(6.0, ua.VariantType.Double)))
            except ua.UaStatusCodeError as exc:
                refused = exc
            await axis.call_method(f"{ns}:Reset")
            return refused

    refused = asyncio.run(go())
    assert isinstance(refused, ua.uaerrors.BadInvalidState)
    assert not served.server.bench.safe and served.server.bench.rule.value == 5.0
