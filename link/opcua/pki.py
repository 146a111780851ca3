"""Certificates of the OPC UA link: a PKI folder per application, as the issue names it.

A folder ``DIR`` holds::

    DIR/own/<role>_cert.der    this application's certificate (generated at first start)
    DIR/own/<role>_key.pem     its private key (PEM, PKCS#8, mode 0600)
    DIR/trusted/               the peer certificates it trusts, files ending .der or .pem

``role`` is ``server`` or ``client``, so that one folder can serve both ends on one machine
(each end still trusts only what is in ``trusted/``). The own certificate is self-signed,
valid for a year, with the application URI and the host name in its subject alternative
names (``asyncua.crypto.cert_gen.setup_self_signed_certificate``: regenerated when missing,
expired or issued for another URI or host). A peer is accepted when its certificate is in
``trusted/`` (or signed by a CA certificate there), in its validity period, issued for the
application URI it announces, with the key usages OPC UA requires
(``CertificateValidatorOptions.TRUSTED_VALIDATION``). ``trusted/`` is read again at every
new session: a certificate dropped in is trusted from the next connection on, without a
restart.
"""

from __future__ import annotations

import logging
import os
import shutil
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from asyncua import ua
from asyncua.common.utils import ServiceError
from asyncua.crypto.cert_gen import setup_self_signed_certificate
from asyncua.crypto.truststore import TrustStore
from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions
from cryptography.x509.oid import ExtendedKeyUsageOID

from ..errors import LinkTypeError, LinkValueError

__all__ = ["Pki", "SERVER_URI", "CLIENT_URI", "TrustedPeers"]

logger = logging.getLogger(__name__)

SERVER_URI = "urn:pneumatic-mpc:bench-server"
CLIENT_URI = "urn:pneumatic-mpc:controller"
_ROLES = {"server": (SERVER_URI, [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
          "client": (CLIENT_URI, [ExtendedKeyUsageOID.CLIENT_AUTH])}
_SUBJECT = {"organizationName": "pneumatic-mpc"}
_SUFFIXES = (".der", ".pem")


@dataclass(frozen=True)
class Pki:
    """The PKI folder of one end of the link (module docstring).

    Parameters
    ----------
    root : str or pathlib.Path
        The folder ``DIR`` (created with ``own/`` and ``trusted/`` when missing).
    role : {"server", "client"}
        Which end: names the own files and sets the application URI.
    application_uri : str, optional
        Default :data:`SERVER_URI` or :data:`CLIENT_URI`.
    """

    root: Path
    role: str = "server"
    application_uri: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.root, (str, Path)):
            raise LinkTypeError(f"root must be a path, got {type(self.root).__name__}")
        if self.role not in _ROLES:
            raise LinkValueError(f"role must be one of {', '.join(_ROLES)}, got {self.role!r}")
        object.__setattr__(self, "root", Path(self.root))
        if not self.application_uri:
            object.__setattr__(self, "application_uri", _ROLES[self.role][0])

    @property
    def certificate(self) -> Path:
        """The own certificate (DER)."""
        return self.root / "own" / f"{self.role}_cert.der"

    @property
    def private_key(self) -> Path:
        """The own private key (PEM)."""
        return self.root / "own" / f"{self.role}_key.pem"

    @property
    def trusted(self) -> Path:
        """The folder of trusted peer certificates."""
        return self.root / "trusted"

    def trusted_files(self) -> list[Path]:
        """The certificate files in ``trusted/`` (ending .der or .pem)."""
        if not self.trusted.is_dir():
            return []
        return sorted(p for p in self.trusted.iterdir() if p.is_file() and p.suffix.lower() in _SUFFIXES)

    async def ensure_own(self) -> tuple[Path, Path]:
        """Create the folders and the own certificate and key if needed; return their paths."""
        own = self.root / "own"
        own.mkdir(parents=True, exist_ok=True)
        os.chmod(own, 0o700)
        self.trusted.mkdir(parents=True, exist_ok=True)
        new_key = not self.private_key.is_file()
        await setup_self_signed_certificate(self.private_key, self.certificate, self.application_uri,
                                            socket.gethostname(), _ROLES[self.role][1], dict(_SUBJECT))
        os.chmod(self.private_key, 0o600)
        if new_key:
            logger.info("generated %s certificate %s", self.role, self.certificate)
        return self.certificate, self.private_key

    def trust(self, certificate: str | Path, name: str | None = None) -> Path:
        """Copy a peer's certificate into ``trusted/``; return the copy's path.

        Parameters
        ----------
        certificate : str or pathlib.Path
            A certificate file (DER or PEM, ending .der or .pem).
        name : str, optional
            File name of the copy; default the source's name.
        """
        src = Path(certificate)
        if src.suffix.lower() not in _SUFFIXES or not src.is_file():
            raise LinkValueError(f"certificate must be an existing .der or .pem file, got {str(src)!r}")
        self.trusted.mkdir(parents=True, exist_ok=True)
        dst = self.trusted / (name or src.name)
        shutil.copyfile(src, dst)
        return dst

    def validator(self, peer: str) -> "TrustedPeers":
        """The certificate check of the peers of this end.

        Parameters
        ----------
        peer : {"client", "server"}
            The role of the peers checked (sets the extended key usage required).
        """
        return TrustedPeers(self, peer)


class TrustedPeers:
    """An asyncua certificate validator that reads ``trusted/`` again at each call.

    Parameters
    ----------
    pki : Pki
        Whose ``trusted/`` folder.
    peer : {"client", "server"}
        The peers' role.
    """

    def __init__(self, pki: Pki, peer: str) -> None:
        if peer not in _ROLES:
            raise LinkValueError(f"peer must be one of {', '.join(_ROLES)}, got {peer!r}")
        self.pki = pki
        side = CertificateValidatorOptions.PEER_CLIENT if peer == "client" else CertificateValidatorOptions.PEER_SERVER
        self.options = CertificateValidatorOptions.TRUSTED_VALIDATION | side
        self.refused = 0

    async def __call__(self, cert: Any, app_description: ua.ApplicationDescription) -> None:
        if not self.pki.trusted_files():
            self.refused += 1
            logger.warning("refused a certificate: %s is empty", self.pki.trusted)
            raise ServiceError(ua.StatusCodes.BadCertificateUntrusted)
        store = TrustStore([self.pki.trusted], [])
        await store.load_trust()
        try:
            await CertificateValidator(self.options, store).validate(cert, app_description)
        except ServiceError:
            self.refused += 1
            logger.warning("refused the certificate of %s", app_description.ApplicationUri)
            raise
