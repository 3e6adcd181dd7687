"""What every request passes before a route: the Host it names, where a state-changing request
comes from, and bodies read within their limit while they stream.

* Host: the ``Host`` header must name one of WENOSPH_ALLOWED_HOSTS (else 400): a DNS-rebinding
  page cannot reach the service under a name of its own, and no link the service builds carries
  a host a client made up. With WENOSPH_BASE_URL set, every link and ``Location`` is built from
  it (the request's scheme and Host are replaced by the configured ones once checked).
* Origin: a state-changing request (any method but GET, HEAD, OPTIONS) whose ``Origin`` or
  ``Referer`` names another origin, or whose ``Sec-Fetch-Site`` is not ``same-origin`` or
  ``none``, is refused with 403. Clients that send neither (curl, scripts) are not browsers
  carrying a user's cookies, and are let through to the route's own checks.
* Bodies: :func:`read_limited` reads a body chunk by chunk and stops at its limit (413), so a
  large body costs the server no more memory than the limit, whatever it declares.
"""

from __future__ import annotations

import json
from typing import Any
from urllib.parse import urlsplit

from fastapi import Request

from .errors import PROBLEM_JSON, Problem

SAFE_METHODS = (b"GET", b"HEAD", b"OPTIONS")


def host_allowed(host: str, allowed: list[str]) -> bool:
    """Whether a Host header's name (its port aside) is one of ``allowed``."""
    try:
        name = (urlsplit("//" + host).hostname or "").lower()
    except ValueError:  # an invalid IPv6 literal, say
        return False
    if not name:
        return False
    for pattern in allowed:
        if pattern == "*" or name == pattern:
            return True
        if pattern.startswith("*.") and name.endswith(pattern[1:]):
            return True
    return False


def _origin_of(url: str) -> str | None:
    """``scheme://host[:port]`` of a URL, lower case; None if it has none."""
    try:
        u = urlsplit(url)
        port = u.port
    except ValueError:
        return None
    if not u.scheme or not u.hostname:
        return None
    default = {"http": 80, "https": 443}.get(u.scheme.lower())
    netloc = u.hostname.lower() if ":" not in u.hostname else f"[{u.hostname.lower()}]"
    if port is not None and port != default:
        netloc += f":{port}"
    return f"{u.scheme.lower()}://{netloc}"


async def _refuse(send: Any, scope: dict, status: int, title: str, detail: str) -> None:
    body = json.dumps(
        {
            "type": "about:blank",
            "title": title,
            "status": status,
            "detail": detail,
            "instance": scope.get("path", ""),
        }
    ).encode()
    headers = [
        (b"content-type", PROBLEM_JSON.encode()),
        (b"content-length", str(len(body)).encode()),
    ]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


class Guard:
    """ASGI middleware: the Host check, the base URL, and the origin of state-changing requests."""

    def __init__(self, app: Any, allowed_hosts: list[str], base_url: str | None = None):
        self.app = app
        self.allowed = allowed_hosts
        self.base = urlsplit(base_url) if base_url else None

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = {k.lower(): v for k, v in scope.get("headers", [])}
        host = headers.get(b"host", b"").decode("latin-1")
        if not host_allowed(host, self.allowed):
            await _refuse(
                send,
                scope,
                400,
                "Invalid host",
                f"this service does not answer to the host {host[:100]!r} (WENOSPH_ALLOWED_HOSTS)",
            )
            return
        if self.base is not None:
            # links and Location from the configured URL, never from what the client sent
            scope = dict(scope)
            scope["scheme"] = self.base.scheme
            port = self.base.port or (443 if self.base.scheme == "https" else 80)
            scope["server"] = (self.base.hostname, port)
            scope["headers"] = [(k, v) for k, v in scope["headers"] if k.lower() != b"host"] + [
                (b"host", self.base.netloc.encode())
            ]
            host = self.base.netloc
        if scope["type"] == "http" and scope.get("method", "GET").encode() not in SAFE_METHODS:
            own = _origin_of(f"{scope.get('scheme', 'http')}://{host}")
            why = cross_site(headers, own)
            if why:
                await _refuse(send, scope, 403, "Cross-site request refused", why)
                return
        await self.app(scope, receive, send)


def cross_site(headers: dict[bytes, bytes], own: str | None) -> str | None:
    """Why a state-changing request with these headers comes from another site, or None."""
    site = headers.get(b"sec-fetch-site", b"").decode("latin-1").lower()
    if site and site not in ("same-origin", "none"):
        return f"Sec-Fetch-Site is {site!r}: a page of another site cannot change state here"
    origin = headers.get(b"origin")
    if origin is not None:
        o = origin.decode("latin-1").strip()
        if o.lower() == "null" or _origin_of(o) != own:
            return f"Origin {o[:100]!r} is not this service's origin ({own})"
        return None
    referer = headers.get(b"referer")
    if referer is not None:
        r = referer.decode("latin-1").strip()
        if _origin_of(r) != own:
            return f"the Referer is not a page of this service ({own})"
    return None


async def read_limited(request: Request, limit: int) -> bytes:
    """The request body, refused with 413 as soon as it exceeds ``limit`` bytes: a declared
    Content-Length over it is refused before any byte is read, and a body without one (chunked)
    is read only up to it."""
    too_large = Problem(413, "Request too large", f"the body exceeds {limit} bytes")
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and (len(declared) > 18 or int(declared) > limit):
        raise too_large
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise too_large
        chunks.append(chunk)
    return b"".join(chunks)


def is_json(content_type: str) -> bool:
    """``application/json`` or a ``+json`` type, parameters aside."""
    media = content_type.split(";", 1)[0].strip().lower()
    return media == "application/json" or (
        media.startswith("application/") and media.endswith("+json")
    )


def require_json(request: Request) -> None:
    """415 unless the request's body is declared JSON: a browser sends a cross-site form or a
    text/plain body without asking first, but never application/json."""
    ct = request.headers.get("content-type", "")
    if not is_json(ct):
        raise Problem(
            415,
            "Unsupported media type",
            f"the body must be application/json, not {ct[:100]!r}",
            headers={"Accept-Post": "application/json"},
        )
