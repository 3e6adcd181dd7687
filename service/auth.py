"""The API token for browsers: sessions, CSRF tokens and the login's back-off.

The JSON API takes ``Authorization: Bearer <token>`` only (:func:`service.app.require_token`).
The web pages, the event streams and the documentation also take the session cookie that the
login form (``/ui/login``) sets:

* a session is one login: a random cookie value whose SHA-256 is a row of the job database
  (``websession``) with an expiry (WENOSPH_SESSION_SECONDS) and a digest of the token it was
  made with; logging out deletes the row, and a changed token ends every session;
* the cookie is ``HttpOnly``, ``SameSite=Strict`` and, when the service is reached over HTTPS
  (or WENOSPH_BASE_URL is https), ``Secure``;
* every form that changes state carries a CSRF token (:func:`csrf_token`, the template partial
  ``_csrf.html``): an HMAC, under the data directory's secret key, of a random cookie of the
  browser; :func:`check_csrf` refuses a post without the matching pair (403);
* wrong tokens are counted per client address (:class:`LoginLimiter`): after
  WENOSPH_LOGIN_ATTEMPTS of them the client waits WENOSPH_LOGIN_BACKOFF_SECONDS, doubled at each
  further failure up to WENOSPH_LOGIN_BACKOFF_MAX_SECONDS (429 with Retry-After meanwhile).
"""

from __future__ import annotations

import hashlib
import hmac
import math
import re
import secrets
import threading
import time
from collections import OrderedDict

from fastapi import Request

from .errors import UNAUTHORIZED, Problem

COOKIE = "wenosph_session"
CSRF_COOKIE = "wenosph_csrf"
CSRF_FIELD = "csrf_token"
_HEX64 = re.compile(r"^[0-9a-f]{64}$")


def _settings(request: Request):
    return request.app.state.service.settings


def _token(request: Request) -> str | None:
    token = _settings(request).token
    return None if token is None else token.get_secret_value()


def token_required(request: Request) -> bool:
    return _token(request) is not None


def _digest(value: str) -> str:
    return hashlib.sha256(value.encode()).hexdigest()


def token_digest(token: str) -> str:
    """What a session records of the token it was made with (never the token)."""
    return hmac.new(token.encode(), b"wenosph web session", hashlib.sha256).hexdigest()


def check_token(request: Request, given: str) -> bool:
    token = _token(request)
    return token is None or secrets.compare_digest(given.encode(), token.encode())


def secure(request: Request) -> bool:
    """Whether cookies must be Secure: served over HTTPS, or behind an https base URL."""
    base = _settings(request).base_url or ""
    return request.url.scheme == "https" or base.startswith("https://")


def new_session(request: Request) -> str:
    """A new session for this login: the cookie value (only its SHA-256 is stored)."""
    value = secrets.token_hex(32)
    svc = request.app.state.service
    svc.store.add_session(
        _digest(value), token_digest(_token(request) or ""), svc.settings.session_seconds
    )
    return value


def end_session(request: Request) -> None:
    value = request.cookies.get(COOKIE, "")
    if _HEX64.match(value):
        request.app.state.service.store.drop_session(_digest(value))


def session_ok(request: Request) -> bool:
    token = _token(request)
    value = request.cookies.get(COOKIE, "")
    if token is None or not _HEX64.match(value):
        return False
    return request.app.state.service.store.session_valid(_digest(value), token_digest(token))


def authorized(request: Request) -> bool:
    """True if no token is configured, or the request has the bearer token or a live session."""
    token = _token(request)
    if token is None:
        return True
    scheme, _, given = request.headers.get("authorization", "").partition(" ")
    if scheme.lower() == "bearer" and secrets.compare_digest(
        given.strip().encode(), token.encode()
    ):
        return True
    return session_ok(request)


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


# ---- CSRF ------------------------------------------------------------------------------------


def _csrf_for(request: Request, cookie: str) -> str:
    key = request.app.state.service.secret
    return hmac.new(key, b"csrf " + cookie.encode(), hashlib.sha256).hexdigest()


def csrf_cookie(request: Request) -> tuple[str, bool]:
    """The browser's CSRF cookie, or a new one: (value, whether it is new and must be set)."""
    value = request.cookies.get(CSRF_COOKIE, "")
    if _HEX64.match(value):
        return value, False
    return secrets.token_hex(32), True


def csrf_token(request: Request, cookie: str) -> str:
    """The token a form of this page carries (``_csrf.html``) for the browser's cookie."""
    return _csrf_for(request, cookie)


def check_csrf(request: Request, form: dict[str, list[str]]) -> None:
    """403 unless the form carries the token that matches the browser's CSRF cookie."""
    cookie = request.cookies.get(CSRF_COOKIE, "")
    given = (form.get(CSRF_FIELD) or [""])[-1]
    if not _HEX64.match(cookie) or not secrets.compare_digest(
        given.encode(), _csrf_for(request, cookie).encode()
    ):
        raise Problem(
            403,
            "Forbidden",
            "the form's CSRF token is missing or does not match this browser's cookie: "
            "reload the page and submit it again",
            errors=[(CSRF_FIELD, "missing or wrong")],
        )


def same_origin(request: Request) -> bool:
    """Whether a request comes from a page of this service (its Origin, Referer and
    Sec-Fetch-Site; see :mod:`service.guard`, which refuses the others before any route)."""
    from .guard import _origin_of, cross_site

    headers = {
        k.encode().lower(): v.encode("latin-1", "replace") for k, v in request.headers.items()
    }
    own = _origin_of(f"{request.url.scheme}://{request.headers.get('host', '')}")
    return cross_site(headers, own) is None


def safe_next(target: str | None, default: str = "/ui/") -> str:
    """A local path to return to after the login (never another site)."""
    if (
        not target
        or not target.startswith("/")
        or target.startswith("//")
        or "\\" in target
        or any(ord(c) < 32 or ord(c) == 127 for c in target)
        or len(target) > 2000
    ):
        return default
    return target


# ---- the login's back-off --------------------------------------------------------------------


class LoginLimiter:
    """Wrong tokens per client address, with an exponential back-off.

    In memory of the API process (one process serves the API); at most ``clients`` addresses
    are remembered, the least recently seen forgotten first.
    """

    def __init__(self, free: int, first: float, longest: float, clients: int = 10_000):
        self.free, self.first, self.longest, self.clients = free, first, longest, clients
        self._seen: OrderedDict[str, tuple[int, float]] = OrderedDict()  # failures, blocked until
        self._lock = threading.Lock()

    def wait(self, client: str, now: float | None = None) -> float:
        """Seconds the client must still wait before its next attempt (0: it may try)."""
        now = time.monotonic() if now is None else now
        with self._lock:
            failures, until = self._seen.get(client, (0, 0.0))
        return max(0.0, until - now)

    def failed(self, client: str, now: float | None = None) -> float:
        """Count a wrong token; returns the back-off it starts (0 within the free attempts)."""
        now = time.monotonic() if now is None else now
        with self._lock:
            failures, _ = self._seen.pop(client, (0, 0.0))
            failures += 1
            over = failures - self.free
            backoff = 0.0 if over < 0 else min(self.longest, self.first * 2.0 ** min(over, 60))
            self._seen[client] = (failures, now + backoff)
            while len(self._seen) > self.clients:
                self._seen.popitem(last=False)
        return backoff

    def succeeded(self, client: str) -> None:
        with self._lock:
            self._seen.pop(client, None)


def too_many(seconds: float) -> Problem:
    retry = max(1, math.ceil(seconds))
    return Problem(
        429,
        "Too many attempts",
        f"too many wrong tokens from this address; try again in {retry} s",
        headers={"Retry-After": str(retry)},
        retryAfter=retry,
    )
