"""Who may do what on the OPC UA bench: one user with a password, anonymous read-only.

* The configured user (``--user NAME --password-file FILE``) may read, browse, subscribe,
  write ``Command`` and call ``Reset`` and ``SafeStop``. A wrong name or password refuses the
  session (``BadUserAccessDenied`` at activation).
* An anonymous session, when allowed (:attr:`Credentials.allow_anonymous`), may read,
  browse and subscribe; a write or a method call is refused (``BadUserAccessDenied``).
* Nobody gets asyncua's ``Admin`` role (which would bypass the access levels): the address
  space cannot be changed from the network, and only ``Command`` is writable at all.
"""

from __future__ import annotations

import hmac
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from asyncua import ua
from asyncua.crypto.permission_rules import USER_TYPES, PermissionRuleset, User, UserRole
from asyncua.server.user_managers import UserManager

from ..errors import LinkTypeError, LinkValueError

__all__ = ["Credentials", "read_password_file", "BenchUsers", "BenchPermissions"]

_WRITE_TYPES = {ua.NodeId(ua.ObjectIds.WriteRequest_Encoding_DefaultBinary),
                ua.NodeId(ua.ObjectIds.CallRequest_Encoding_DefaultBinary),
                ua.NodeId(ua.ObjectIds.HistoryUpdateRequest_Encoding_DefaultBinary)}


def read_password_file(path: str | Path) -> str:
    """The password in a file (its first line, without the line end).

    Parameters
    ----------
    path : str or pathlib.Path
        A file readable by this user only, ideally (never pass a password on the command
        line, where ``ps`` shows it).
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise LinkValueError(f"password_file: cannot read {path}: {exc.strerror or exc}") from exc
    password = text.splitlines()[0] if text else ""
    if not password:
        raise LinkValueError(f"password_file: {path} holds no password (first line empty)")
    return password


@dataclass(frozen=True)
class Credentials:
    """The user allowed to command the bench.

    Parameters
    ----------
    user : str
        User name, non-empty.
    password : str
        Password, non-empty (``repr`` hides it).
    allow_anonymous : bool, optional
        Accept anonymous sessions, read-only. Default True.
    """

    user: str
    password: str = field(repr=False)
    allow_anonymous: bool = True

    def __post_init__(self) -> None:
        for name in ("user", "password"):
            value = getattr(self, name)
            if not isinstance(value, str):
                raise LinkTypeError(f"{name} must be a string, got {type(value).__name__}")
            if not value:
                raise LinkValueError(f"{name} must be a non-empty string")

    def matches(self, user: str | None, password: str | None) -> bool:
        """Whether ``user`` and ``password`` are these (compared in constant time).

        Parameters
        ----------
        user, password : str or None
            What the client sent.
        """
        if user is None or password is None:
            return False
        ok_user = hmac.compare_digest(user.encode("utf-8"), self.user.encode("utf-8"))
        ok_pw = hmac.compare_digest(password.encode("utf-8"), self.password.encode("utf-8"))
        return ok_user and ok_pw


class BenchUsers(UserManager):
    """asyncua user manager of :class:`Credentials` (module docstring).

    Parameters
    ----------
    credentials : Credentials
        The user allowed to write.
    """

    def __init__(self, credentials: Credentials) -> None:
        self.credentials = credentials
        self.refused = 0
        self.closing = False     # a stopping server activates no session (not even a reused one)

    def get_user(self, iserver: Any, username: str | None = None, password: str | None = None,
                 certificate: Any = None) -> User | None:
        """The user of a session being activated, or None (refused).

        Parameters
        ----------
        iserver : asyncua.server.internal_server.InternalServer
            The server (unused).
        username, password : str or None
            What the client sent; both None for an anonymous session.
        certificate : object, optional
            The client's certificate (unused: the channel's certificate is checked by
            :mod:`link.opcua.pki`).
        """
        if self.closing:
            return None
        if username is None and password is None:
            if self.credentials.allow_anonymous:
                return User(role=UserRole.Anonymous)
            self.refused += 1
            return None
        if self.credentials.matches(username, password):
            return User(role=UserRole.User, name=username)
        self.refused += 1
        return None


class BenchPermissions(PermissionRuleset):
    """Requests allowed per role: the user everything a client needs, anonymous all but
    writes and calls (or nothing), nobody the node management services.

    Parameters
    ----------
    allow_anonymous : bool, optional
        Whether anonymous sessions may read. Default True. (A session that has not been
        activated yet counts as anonymous in asyncua.)
    """

    def __init__(self, allow_anonymous: bool = True) -> None:
        user = {ua.NodeId(t) for t in USER_TYPES}
        anonymous = user - _WRITE_TYPES if allow_anonymous else set()
        self._allowed = {UserRole.User: user, UserRole.Anonymous: anonymous, UserRole.Admin: user}

    def check_validity(self, user: Any, action_type_id: Any, body: Any) -> bool:
        """Whether ``user`` may send a request of type ``action_type_id``.

        Parameters
        ----------
        user : asyncua.crypto.permission_rules.User or None
            The session's user.
        action_type_id : asyncua.ua.NodeId
            The request's encoding id.
        body : object
            The request (unused).
        """
        if user is None:        # a session not activated yet
            return False
        return action_type_id in self._allowed.get(user.role, set())
