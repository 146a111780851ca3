"""Shared pieces of the link tests: a served bench on loopback and asyncua clients as a third
party would write them (public asyncua API only)."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from asyncua import Client, ua
from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256

from link.opcua import BenchSettings, Credentials, OpcUaBenchServer, Pki, ServerSettings, node_id
from plant import CylinderParams, PneumaticCylinder

USER, PASSWORD = "operator", "correct horse battery staple"


@dataclass
class Served:
    """A running server and the folders around it."""

    server: OpcUaBenchServer
    root: Path
    client_pki: Pki

    @property
    def endpoint(self) -> str:
        return self.server.endpoint

    @property
    def ns(self) -> int:
        return self.server.namespace_index


def serve(root: Path, *, watchdog: int | None = 10, max_samples: int | None = None, port: int = 0,
          allow_anonymous: bool = True) -> Served:
    """Start a bench server with a trusted client certificate in ``root/client``."""
    client_pki = Pki(root / "client", "client")
    asyncio.run(client_pki.ensure_own())
    settings = ServerSettings(root / "server", Credentials(USER, PASSWORD, allow_anonymous=allow_anonymous), port=port)
    server = OpcUaBenchServer(PneumaticCylinder(CylinderParams(), x0=0.1), settings, BenchSettings(watchdog=watchdog))
    asyncio.run(server.pki.ensure_own())
    server.pki.trust(client_pki.certificate, "controller.der")
    client_pki.trust(server.pki.certificate, "bench.der")
    return Served(server.start(max_samples=max_samples, timeout=180.0), root, client_pki)   # (a hang guard: a loaded host)


async def third_party_client(endpoint: str, pki: Pki | None, user: str | None = None,
                             password: str | None = None) -> Client:
    """An asyncua client as a commissioning tool would configure it (not connected yet);
    ``pki=None``: no security."""
    client = Client(endpoint, timeout=60)      # a bound against a hang, not a figure: a loaded host is slow
    client.session_timeout = 60_000
    if pki is not None:
        client.application_uri = pki.application_uri
        await client.set_security(SecurityPolicyBasic256Sha256, certificate=str(pki.certificate),
                                  private_key=str(pki.private_key), mode=ua.MessageSecurityMode.SignAndEncrypt)
    if user is not None:
        client.set_user(user)
        client.set_password(password)
    return client


def command_value(served: Served) -> float:
    """The command the server holds in force (read in-process, no session)."""
    return float(served.server.bench.rule.value)


async def write_command(client: Client, ns: int, u: float) -> Any:
    """Write ``Command``; return None or the exception the write raised."""
    try:
        await client.get_node(node_id("Command", ns)).write_value(ua.DataValue(ua.Variant(u, ua.VariantType.Double)))
    except Exception as exc:  # noqa: BLE001 - returned for the test to assert on
        return exc
    return None
