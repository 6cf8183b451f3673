"""The viewer answers its own page only: an Origin and Host check on every request to viser's
server.

Binding to 127.0.0.1 keeps other machines out, not other web pages: a page open in the user's
own browser may open ``ws://127.0.0.1:8080`` and, unless the server checks the handshake's
``Origin``, steer the run (cross-site websocket hijacking); a page whose domain resolves to
127.0.0.1 reaches it too, with its own name in the ``Host`` header (DNS rebinding). So every
request, the page's files and the websocket alike, must name the served address in ``Host``,
and a websocket handshake must come from the served page's own origin (or one the user allowed
with ``--allow-origin``). A refused request gets ``403 Forbidden`` before viser sees it, and each
refused origin is logged once.

viser 1.1 has no hook for the handshake: it passes its own ``process_request`` (which serves
the page's files) to ``websockets.asyncio.server.serve``. :func:`guarded_serve` wraps that
call, while the viewer's server starts, so that the check runs first and viser's own
``process_request`` after it. Written for viser 1.1.x on websockets >= 13 (pinned in
``pyproject.toml``); ``tests/viewer/test_viewer.py`` fails if a later viser stops calling ``serve``
so (a forged origin would then connect).
"""

from __future__ import annotations

import contextlib
import http
import ipaddress
import logging
import threading
from urllib.parse import urlsplit

log = logging.getLogger(__name__)

LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")


def _is_wildcard(host: str) -> bool:
    return host in ("", "0.0.0.0", "::")


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _host_port(authority: str, default_port: int | None) -> tuple[str, int | None]:
    """``name:port`` (or ``[v6]:port``) as a lower-case name and a port."""
    parts = urlsplit(f"//{authority}")
    try:
        port = parts.port if parts.port is not None else default_port
    except ValueError:  # a port that is not a number
        return "", None
    name = (parts.hostname or "").lower()
    if ":" in name:
        name = f"[{name}]"
    return name, port


class OriginGuard:
    """Which ``Host`` and ``Origin`` a request may carry, for a server bound to ``host``.

    - ``Host`` must name the bound address and port: for a loopback bind any of
      127.0.0.1, localhost, [::1]; for a named address that address; a wildcard bind
      (0.0.0.0, ``::``) accepts any name, since the machine's names are not known here.
    - A websocket handshake's ``Origin`` must be the page's own: ``http://`` + its ``Host``,
      or another loopback spelling of the same port on a loopback bind, or one of
      ``allowed_origins`` (scheme, host and port, as ``--allow-origin`` gives them). A
      handshake without an ``Origin`` is refused as well: every browser sends one.
    """

    def __init__(self, host: str, port: int, allowed_origins=()):
        self.host = host
        self.port = port  # set again once the server knows the port it bound
        self.allowed_origins = {self.normalise_origin(o) for o in allowed_origins}
        self._logged: set[str] = set()
        self._lock = threading.Lock()
        self.refused = 0

    @staticmethod
    def normalise_origin(origin: str) -> str:
        """``scheme://host[:port]`` in lower case, with the scheme's default port dropped;
        ValueError for anything else (a path, no scheme)."""
        parts = urlsplit(origin.strip())
        if (parts.scheme not in ("http", "https") or not parts.hostname
                or parts.path not in ("", "/") or parts.query or parts.fragment):
            raise ValueError(f"{origin!r} is not an origin: write scheme://host[:port], "
                             f"e.g. http://example.org:8080")
        default = 443 if parts.scheme == "https" else 80
        port = parts.port if parts.port not in (None, default) else None
        host = parts.hostname.lower()
        if ":" in host:
            host = f"[{host}]"
        return f"{parts.scheme}://{host}" + (f":{port}" if port else "")

    def _allowed_host(self, name: str, port: int | None) -> bool:
        if port != self.port:
            return False
        if _is_wildcard(self.host):
            return True
        if _is_loopback(self.host):
            return name in LOOPBACK_NAMES
        bound = self.host.lower()
        return name == (f"[{bound}]" if ":" in bound else bound)

    def refusal(self, headers, websocket: bool) -> str | None:
        """Why a request with these headers is refused, or None if it is accepted."""
        host_header = headers.get("Host") or ""
        name, port = _host_port(host_header, 80)
        if not self._allowed_host(name, port):
            return f"Host {host_header!r} is not this viewer's address"
        if not websocket:
            return None
        origin = headers.get("Origin")
        if origin is None:
            return "a websocket handshake without an Origin"
        try:
            origin_key = self.normalise_origin(origin)
        except ValueError:
            return f"Origin {origin!r}"
        if origin_key in self.allowed_origins:
            return None
        o_name, o_port = _host_port(urlsplit(origin_key).netloc, 80)
        if urlsplit(origin_key).scheme == "http" and o_port == self.port:
            if o_name == name:
                return None  # the page's own origin
            if _is_loopback(self.host) and o_name in LOOPBACK_NAMES:
                return None  # the same page reached by another loopback name
        return f"Origin {origin!r}"

    def check(self, connection, request):
        """websockets' ``process_request``: a 403 response for a refused request, else None."""
        websocket = (request.headers.get("Upgrade") or "").lower() == "websocket"
        reason = self.refusal(request.headers, websocket)
        if reason is None:
            return None
        with self._lock:
            self.refused += 1
            first = reason not in self._logged
            self._logged.add(reason)
        if first:
            log.warning("viewer: refused a %s with %s (only the viewer's own page may connect; "
                        "surfview serve --allow-origin URL admits another)",
                        "websocket" if websocket else "request", reason)
        return connection.respond(http.HTTPStatus.FORBIDDEN,
                                  f"403 Forbidden: {reason}; only this viewer's own page may "
                                  f"connect\n")


_serve_lock = threading.Lock()


@contextlib.contextmanager
def guarded_serve(guard: OriginGuard):
    """While the block runs (the viewer's server starting), every websocket server started in
    this process checks ``guard`` before its own ``process_request``."""
    import websockets.asyncio.server as ws_server

    with _serve_lock:
        original = ws_server.serve

        def serve(handler, *args, process_request=None, **kwargs):
            def checked(connection, request):
                refused = guard.check(connection, request)
                if refused is not None:
                    return refused
                return process_request(connection, request) if process_request else None

            return original(handler, *args, process_request=checked, **kwargs)

        ws_server.serve = serve
        try:
            yield
        finally:
            ws_server.serve = original
