"""Security by default: only a trusted certificate with the right password changes the command.

Every test asserts the promise itself (the session or the write is refused with a Bad status,
the command in force and the count of applied commands unchanged), never a timing.
"""

from __future__ import annotations

import asyncio

import pytest
from asyncua import ua

from _link_cases import PASSWORD, USER, command_value, serve, third_party_client, write_command
from link.opcua import Pki


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    s = serve(tmp_path_factory.mktemp("opcua-security"), watchdog=None)
    yield s
    s.server.stop()


def _attempt(served, pki, user, password, u=7.5):
    """Connect and write ``u``; return (exception or None, applied commands before, after)."""
    before = served.server.bench.applied_count

    async def go():
        client = await third_party_client(served.endpoint, pki, user, password)
        try:
            await client.connect()
        except Exception as exc:  # noqa: BLE001
            return exc
        try:
            return await write_command(client, served.ns, u)
        finally:
            await client.disconnect()

    return asyncio.run(go()), before, served.server.bench.applied_count


def test_a_trusted_authenticated_client_changes_the_command(served):
    err, before, after = _attempt(served, served.client_pki, USER, PASSWORD, 6.25)
    assert err is None and after == before + 1 and command_value(served) == 6.25


def test_an_untrusted_certificate_is_refused_and_the_command_unchanged(served, tmp_path):
    stranger = Pki(tmp_path / "stranger", "client")
    asyncio.run(stranger.ensure_own())
    u = command_value(served)
    refused = served.server.report().refused_certificates
    err, before, after = _attempt(served, stranger, USER, PASSWORD)
    assert isinstance(err, ua.uaerrors.BadCertificateUntrusted)
    assert after == before and command_value(served) == u
    assert served.server.report().refused_certificates == refused + 1


def test_a_client_without_security_finds_no_endpoint_and_the_command_unchanged(served):
    u = command_value(served)
    err, before, after = _attempt(served, None, USER, PASSWORD)
    assert err is not None and after == before and command_value(served) == u


def test_a_wrong_password_is_refused_and_the_command_unchanged(served):
    u = command_value(served)
    err, before, after = _attempt(served, served.client_pki, USER, "wrong")
    assert isinstance(err, ua.uaerrors.BadUserAccessDenied)
    assert after == before and command_value(served) == u


def test_an_anonymous_session_reads_but_its_write_is_refused(served):
    u = command_value(served)

    async def go():
        client = await third_party_client(served.endpoint, served.client_pki)
        async with client:
            position = await client.get_node(f"ns={served.ns};s=Bench.Axis1.Position").read_value()
            return position, await write_command(client, served.ns, 8.0)

    before = served.server.bench.applied_count
    position, err = asyncio.run(go())
    assert isinstance(position, float)
    assert isinstance(err, ua.uaerrors.BadUserAccessDenied)
    assert served.server.bench.applied_count == before and command_value(served) == u


@pytest.mark.parametrize("u, code, counter", [(10.5, ua.uaerrors.BadOutOfRange, "OutOfRange"),
                                              (-1.0, ua.uaerrors.BadOutOfRange, "OutOfRange"),
                                              (float("nan"), ua.uaerrors.BadOutOfRange, "NonFinite"),
                                              (float("inf"), ua.uaerrors.BadOutOfRange, "NonFinite")])
def test_an_out_of_range_write_is_refused_counted_and_never_applied(served, u, code, counter):
    u_before = command_value(served)
    count = served.server.bench.faults[counter]
    err, before, after = _attempt(served, served.client_pki, USER, PASSWORD, u)
    assert isinstance(err, code)
    assert after == before and command_value(served) == u_before
    assert served.server.bench.faults[counter] == count + 1
