"""The API token for browsers: a session cookie derived from WENOSPH_TOKEN, or the bearer header.

The JSON API takes ``Authorization: Bearer <token>`` only (:func:`service.app.require_token`).
The web pages, the event streams and the documentation also take the session cookie that the
login form (``/ui/login``) sets: an HMAC of the token, so the token itself is never stored in
the browser and changing it ends every session. The cookie is HttpOnly and SameSite=Strict
(another site's page cannot send it), and the web forms that change state also check that the
request comes from this origin.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from urllib.parse import urlsplit

from fastapi import Request

from .errors import UNAUTHORIZED, Problem

COOKIE = "wenosph_session"


def _token(request: Request) -> str | None:
    token = request.app.state.service.settings.token
    return None if token is None else token.get_secret_value()


def token_required(request: Request) -> bool:
    return _token(request) is not None


def session_value(token: str) -> str:
    """The cookie's value for a token (never the token itself)."""
    return hmac.new(token.encode(), b"wenosph web session", hashlib.sha256).hexdigest()


def check_token(request: Request, given: str) -> bool:
    token = _token(request)
    return token is None or secrets.compare_digest(given.encode(), token.encode())


def authorized(request: Request) -> bool:
    """True if no token is configured, or the request has the bearer token or the cookie."""
    token = _token(request)
    if token is None:
        return True
    scheme, _, given = request.headers.get("authorization", "").partition(" ")
    if scheme.lower() == "bearer" and secrets.compare_digest(
        given.strip().encode(), token.encode()
    ):
        return True
    cookie = request.cookies.get(COOKIE, "")
    return secrets.compare_digest(cookie.encode(), session_value(token).encode())


def unauthorized() -> Problem:
    return Problem(
        401,
        "Unauthorized",
        "this service needs the header 'Authorization: Bearer <token>' (or a login at /ui/login)",
        type=UNAUTHORIZED,
        headers={"WWW-Authenticate": "Bearer"},
    )


def require_reader(request: Request) -> None:
    """Dependency of read-only routes that browsers use (event streams, files, docs)."""
    if not authorized(request):
        raise unauthorized()


def same_origin(request: Request) -> bool:
    """A state-changing form post must come from a page of this service (no cross-site post)."""
    if request.headers.get("sec-fetch-site", "same-origin") not in ("same-origin", "none"):
        return False
    origin = request.headers.get("origin")
    if not origin or origin == "null":
        return origin is None
    return urlsplit(origin).netloc == request.headers.get("host", "")


def safe_next(target: str | None, default: str = "/ui/") -> str:
    """A local path to return to after the login (never another site)."""
    if not target or not target.startswith("/") or target.startswith("//") or "\\" in target:
        return default
    return target
