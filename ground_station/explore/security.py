"""What keeps the explorer's page to its own user: it can command a vehicle.

- A per-session token (`secrets.token_urlsafe`), printed in the page's URL as Jupyter does; every
  ``POST`` must carry it (``X-Explore-Token`` header or ``?token=``), else 403.
- The ``Host`` of every request must be the address the server is bound to (or a loopback spelling of
  it): a DNS-rebinding page reaches the port under its own host name and is refused with 403.
- A ``POST`` whose ``Origin`` (or ``Sec-Fetch-Site``) says another site sent it is refused (CSRF).
- Bodies over `MAX_BODY` bytes get 413; the API's path parameters are checked (`parse_index`,
  `parse_export_name`) before anything is looked up, so no name reaches the file system.
- Loopback by default: another address needs ``allow_remote`` (`check_bind`), and warns.

`Guard` is the ASGI middleware that applies the first four to every request.
"""

from __future__ import annotations

import ipaddress
import json
import re
import secrets
import socket
from collections.abc import Awaitable, Callable, MutableMapping
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import parse_qs

from missionplanner.errors import InputError

__all__ = ["MAX_BODY", "TOKEN_HEADER", "BadRequest", "Guard", "NotFound", "SessionToken", "check_bind",
           "is_loopback", "parse_export_name", "parse_index"]

#: The largest request body accepted, bytes (an upload request is a few dozen).
MAX_BODY = 64 * 1024
#: The request header that carries the session token.
TOKEN_HEADER = "x-explore-token"
_EXPORT = re.compile(r"(\d{1,9})\.(plan|waypoints|geojson|kml)")
_STATE_CHANGING = {"POST", "PUT", "PATCH", "DELETE"}

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


class BadRequest(InputError):
    """A request the API refuses as malformed (HTTP 400)."""


class NotFound(InputError):
    """A request for something that does not exist (HTTP 404)."""


def is_loopback(host: str) -> bool:
    """Whether a bind address or host name stays on this machine.

    Examples
    --------
    >>> [is_loopback(h) for h in ("127.0.0.1", "localhost", "::1", "0.0.0.0", "192.168.1.5")]
    [True, True, True, False, False]
    """
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def check_bind(host: str, *, allow_remote: bool = False) -> str | None:
    """Refuse a non-loopback bind address unless ``allow_remote``; the warning to print when allowed.

    Examples
    --------
    >>> check_bind("127.0.0.1") is None
    True
    >>> check_bind("0.0.0.0")
    Traceback (most recent call last):
        ...
    missionplanner.errors.InputError: --host 0.0.0.0 is not a loopback address: anyone who can reach it could ...
    >>> check_bind("0.0.0.0", allow_remote=True)[:40]
    'warning: the explorer listens on 0.0.0.0'
    """
    if is_loopback(host):
        return None
    if not allow_remote:
        raise InputError(f"--host {host} is not a loopback address: anyone who can reach it could see the run "
                         "and, with the token in the URL, upload to the vehicle. Add --allow-remote if that is "
                         "what you want (then keep the URL secret), or use the default 127.0.0.1")
    return (f"warning: the explorer listens on {host}, not only on this machine: whoever has the URL (with its "
            "token) can upload missions to the vehicle; traffic is not encrypted")


@dataclass(frozen=True)
class SessionToken:
    """The secret of one explorer session.

    Examples
    --------
    >>> token = SessionToken("abc")
    >>> token.matches("abc"), token.matches("abd"), token.matches(None)
    (True, False, False)
    >>> len(SessionToken.new().value) >= 32
    True
    """

    value: str

    @classmethod
    def new(cls) -> SessionToken:
        """A fresh random token (32 bytes of `secrets.token_urlsafe`)."""
        return cls(secrets.token_urlsafe(32))

    def matches(self, candidate: str | None) -> bool:
        """Constant-time comparison, so response timing does not leak the token."""
        return candidate is not None and secrets.compare_digest(candidate.encode(), self.value.encode())


def parse_index(text: str, size: int) -> int:
    """A Pareto index from a URL segment.

    Raises
    ------
    BadRequest
        Not an integer.
    NotFound
        An integer outside ``0..size-1`` (negative or absurd ones included).

    Examples
    --------
    >>> parse_index("3", 10)
    3
    >>> parse_index("10", 10)
    Traceback (most recent call last):
        ...
    ground_station.explore.security.NotFound: Pareto member 10 does not exist: the run has 10 (0..9)
    >>> parse_index("1e3", 10)
    Traceback (most recent call last):
        ...
    ground_station.explore.security.BadRequest: Pareto index '1e3' is not an integer
    """
    if not re.fullmatch(r"-?\d+", text or ""):
        raise BadRequest(f"Pareto index {text[:40]!r} is not an integer")
    if len(text) > 12 or not 0 <= int(text) < size:
        raise NotFound(f"Pareto member {text[:40]} does not exist: the run has {size} (0..{size - 1})")
    return int(text)


def parse_export_name(name: str, size: int) -> tuple[int, str]:
    """``K.plan`` / ``.waypoints`` / ``.geojson`` / ``.kml`` → (K, format); nothing else gets through.

    Raises
    ------
    BadRequest
        Any other name: another suffix, a path (``../x.plan``, ``a/1.plan``), encoded dots.
    NotFound
        K outside the Pareto set.

    Examples
    --------
    >>> parse_export_name("2.kml", 5)
    (2, 'kml')
    >>> parse_export_name("../2.plan", 5)
    Traceback (most recent call last):
        ...
    ground_station.explore.security.BadRequest: export name '../2.plan': use K.plan, K.waypoints, K.geojson or K.kml
    """
    match = _EXPORT.fullmatch(name or "")
    if match is None:
        raise BadRequest(f"export name {name[:60]!r}: use K.plan, K.waypoints, K.geojson or K.kml")
    return parse_index(match.group(1), size), match.group(2)


def _local_names() -> set[str]:
    """This machine's names and addresses, the hosts a remote browser may use for a wildcard bind."""
    names = {socket.gethostname(), socket.getfqdn()}
    try:
        names.update(socket.gethostbyname_ex(socket.gethostname())[2])
    except OSError:
        pass
    return {n.lower() for n in names if n}


@dataclass
class Guard:
    """ASGI middleware: Host on every request; token, Origin and body size on state-changing ones.

    Parameters
    ----------
    app
        The application it protects.
    token
        The session's token.
    host, port
        The bound address; ``port`` may be set after the server has bound (port 0 = any free port).

    Examples
    --------
    >>> guard = Guard(app=None, token=SessionToken("t"), host="127.0.0.1", port=8050)
    >>> [guard.host_allowed(h) for h in ("127.0.0.1:8050", "localhost:8050", "evil.example:8050", "127.0.0.1:9")]
    [True, True, False, False]
    >>> guard.origin_allowed("http://localhost:8050"), guard.origin_allowed("http://evil.example")
    (True, False)
    """

    app: Any
    token: SessionToken
    host: str = "127.0.0.1"
    port: int = 0
    max_body: int = MAX_BODY
    _names: set[str] | None = field(default=None, repr=False)

    def _hosts(self) -> set[str]:
        names = {"127.0.0.1", "localhost", "[::1]", self.host.lower()}
        if ":" in self.host and not self.host.startswith("["):
            names.add(f"[{self.host.lower()}]")
        if self.host in ("0.0.0.0", "::"):  # a wildcard bind: this machine's own names
            if self._names is None:
                self._names = _local_names()
            names |= self._names
        return names

    def host_allowed(self, host: str | None) -> bool:
        """Whether a Host header names this server (its address and port)."""
        if not host:
            return False
        host = host.lower()
        name, _, port = host.rpartition(":") if not host.endswith("]") else (host, "", "")
        if not name:
            name, port = host, ""
        if port and port != str(self.port):
            return False
        if not port and self.port != 80:
            return False
        return name in self._hosts()

    def origin_allowed(self, origin: str) -> bool:
        """Whether an Origin header is this page's own (http, an allowed host and our port)."""
        return origin.lower().startswith("http://") and self.host_allowed(origin[len("http://"):].rstrip("/"))

    async def _refuse(self, send: Send, status: int, message: str) -> None:
        body = json.dumps({"error": message, "status": status}).encode()
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                                (b"cache-control", b"no-store")]})
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        if not self.host_allowed(headers.get("host")):
            await self._refuse(send, 403, "this server answers only to its own address (Host header refused)")
            return
        if scope.get("method", "GET").upper() in _STATE_CHANGING:
            origin = headers.get("origin")
            if origin is not None and not self.origin_allowed(origin):
                await self._refuse(send, 403, "request from another site refused (Origin)")
                return
            if headers.get("sec-fetch-site") == "cross-site":
                await self._refuse(send, 403, "request from another site refused (Sec-Fetch-Site)")
                return
            query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
            candidate = headers.get(TOKEN_HEADER) or (query.get("token") or [None])[0]
            if not self.token.matches(candidate):
                await self._refuse(send, 403, "missing or wrong session token (use the URL the explorer printed)")
                return
            try:
                length = int(headers.get("content-length", "0"))
            except ValueError:
                length = self.max_body + 1
            if length > self.max_body:
                await self._refuse(send, 413, f"request body over {self.max_body} bytes")
                return
            receive = self._limited(receive)

        async def secured(message: Message) -> None:
            if message["type"] == "http.response.start":
                extra = [(b"x-content-type-options", b"nosniff"), (b"x-frame-options", b"DENY"),
                         (b"content-security-policy", b"frame-ancestors 'none'"),
                         (b"referrer-policy", b"no-referrer")]  # the URL carries the token
                message["headers"] = [*message.get("headers", []), *extra]
            await send(message)

        await self.app(scope, receive, secured)

    def _limited(self, receive: Receive) -> Receive:
        """``receive`` that stops a chunked body (no Content-Length) at the limit too."""
        seen = 0

        async def limited() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_body:
                    raise BodyTooLarge(self.max_body)
            return message
        return limited


class BodyTooLarge(BadRequest):
    """A body that outgrew `MAX_BODY` while being read (the app answers 413)."""

    def __init__(self, limit: int) -> None:
        super().__init__(f"request body over {limit} bytes")
