"""Fuzzing what the OpenAPI document does not describe: the web pages, their forms, the login,
the event streams and the documentation pages (issue 29, item 2).

A hypothesis-driven client sends requests to a real uvicorn server on 127.0.0.1 (one without a
token, one with): any path segment (null bytes, '..', '%', huge integers, non-ASCII, percent
escapes), any query value, form bodies of any fields (with and without the right CSRF token),
the headers a browser or an attacker sends (Origin, Referer, Sec-Fetch-Site, Cookie,
Last-Event-ID, Content-Type, Accept). Every answer must be below 500 and nothing may reach the
server's fault handler. An event stream is read until its first event, then closed. The default
suite sends a few hundred requests; ``pytest -m slow`` sends 6,000 (3,000 to each server).
"""

from __future__ import annotations

import logging
import os
import re
from pathlib import Path
from urllib.parse import quote, urlencode

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from service_helpers import LiveServer, fast_settings

from service.app import create_app

CASES = int(os.environ.get("WENOSPH_WEBFUZZ_CASES", "200"))
TOKEN = "s3cret-fuzz"

huge = st.sampled_from(
    ["9" * 23, "9" * 400, "-1", "1e308", "nan", "inf", "0x10", "", " ", "+5", "1_000", "٣"]
)
segment = st.one_of(
    st.text(min_size=0, max_size=40),
    huge,
    st.sampled_from(
        ["..", ".", "%00", "\x00", "result.json\x00.png", "a/b", "%2e%2e", "result.json", "x" * 300]
    ),
)
value = st.one_of(st.text(max_size=60), huge, st.sampled_from(["vortex", "study", "running"]))
header_value = st.one_of(
    st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), max_size=80),
    st.sampled_from(
        [
            "null",
            "http://evil.example",
            "http://127.0.0.1",
            "9" * 400,
            "application/json",
            "text/plain",
            "multipart/form-data; boundary=x",
            "cross-site",
            "same-origin",
            "wenosph_session=" + "a" * 64,
            "wenosph_csrf=zz; wenosph_session=\x7f",
        ]
    ),
)
HEADERS = [
    "Origin",
    "Referer",
    "Sec-Fetch-Site",
    "Cookie",
    "Last-Event-ID",
    "Content-Type",
    "Accept",
    "Authorization",
]
FORM_FIELDS = [
    "csrf_token",
    "token",
    "next",
    "name",
    "resolution",
    "outputs",
    "base",
    "values",
    "series",
    "cfl",
    "n",
    "degree",
    "fit",
    "scheme",
    "tensile",
    "perturbation",
]


@st.composite
def requests(draw, job: str) -> tuple[str, str, dict, bytes | None, bool]:
    """(method, path with query, headers, body, whether to send the right CSRF token)."""
    seg = draw(st.one_of(segment, st.just(job)))
    seg2 = draw(segment)
    process = draw(
        st.one_of(st.sampled_from(["vortex", "study", "reconstruction", "blast_wave"]), segment)
    )
    q = quote
    kind = draw(
        st.sampled_from(
            [
                ("GET", "/ui/"),
                ("GET", f"/ui/jobs/{q(seg, safe='')}"),
                ("GET", f"/ui/jobs/{q(seg, safe='')}/files/{q(seg2, safe='')}"),
                ("POST", f"/ui/jobs/{q(seg, safe='')}/dismiss"),
                ("GET", "/ui/processes"),
                ("GET", f"/ui/processes/{q(process, safe='')}"),
                ("POST", f"/ui/processes/{q(process, safe='')}"),
                ("GET", "/ui/login"),
                ("POST", "/ui/login"),
                ("POST", "/ui/logout"),
                ("GET", f"/ui/static/{q(seg2, safe='')}"),
                ("GET", "/jobs/events"),
                ("GET", f"/jobs/{q(seg, safe='')}/events"),
                ("GET", "/"),
                ("GET", "/docs"),
                ("GET", "/redoc"),
                ("GET", "/openapi.json"),
                ("GET", f"/docs/static/{q(seg2, safe='')}"),
                ("PUT", f"/ui/jobs/{q(seg, safe='')}"),
                ("DELETE", "/ui/"),
            ]
        )
    )
    method, path = kind
    params = draw(
        st.lists(
            st.tuples(
                st.sampled_from(["status", "process", "offset", "processID", "since", "next"]),
                value,
            ),
            max_size=4,
        )
    )
    if params:
        path += "?" + urlencode(params)
    headers = draw(st.dictionaries(st.sampled_from(HEADERS), header_value, max_size=4))
    body = None
    if method == "POST":
        fields = draw(st.lists(st.tuples(st.sampled_from(FORM_FIELDS), value), max_size=8))
        body = urlencode(fields).encode()
        if draw(st.booleans()):
            headers.setdefault("Content-Type", "application/x-www-form-urlencoded")
    return method, path, headers, body, draw(st.booleans())


def fuzz_server(tmp_path: Path, token: str | None, cases: int, caplog, hook=None) -> None:
    s = fast_settings(
        tmp_path / "data", workers=0, max_queued=10**6, submit_burst=10**6, token=token
    )
    app = create_app(s)
    store = app.state.service.store
    from service_helpers import submit as api_submit

    with caplog.at_level(logging.ERROR, logger="wenosph.api"), LiveServer(app) as srv:
        auth = {"Authorization": f"Bearer {token}"} if token else {}
        with httpx.Client(base_url=srv.base, timeout=30, headers=auth) as api:
            job = api_submit(api, "reconstruction", {"n": 16, "name": "fuzzed"})["jobID"]
        if hook is not None:
            hook(app)
        client = httpx.Client(base_url=srv.base, timeout=30)
        page = client.get("/ui/login").text
        csrf = re.search(r'name="csrf_token" value="([0-9a-f]+)"', page).group(1)
        cookies = dict(client.cookies)
        if token:
            r = client.post(
                "/ui/login", data={"csrf_token": csrf, "token": token}, follow_redirects=False
            )
            assert r.status_code == 303
            cookies = dict(client.cookies)
        seen: list[tuple[str, str, int]] = []

        @settings(
            max_examples=cases,
            deadline=None,
            derandomize=True,
            suppress_health_check=list(HealthCheck),
            database=None,
        )
        @given(requests(job))
        def one(req) -> None:
            method, path, headers, body, right_csrf = req
            if right_csrf and body is not None:
                body += b"&csrf_token=" + csrf.encode()
            client.cookies.clear()
            if "Cookie" not in headers:
                for k, v in cookies.items():
                    client.cookies.set(k, v)
            try:
                with client.stream(method, path, headers=headers, content=body) as r:
                    if r.headers.get("content-type", "").startswith("text/event-stream"):
                        next(r.iter_bytes(), b"")  # its first event, then hang up
                    else:
                        r.read()
            except httpx.InvalidURL:
                return  # not sendable as HTTP (a control character httpx refuses)
            except httpx.LocalProtocolError:
                return  # a header value HTTP cannot carry
            seen.append((method, path, r.status_code))
            assert r.status_code < 500, (method, path, headers, body, r.status_code)

        try:
            one()
        finally:
            client.close()
        store.worker_seen("fuzz", 0.0)  # (the store is still usable after it all)
    faults = [rec.getMessage() for rec in caplog.records if "unhandled error" in rec.getMessage()]
    assert not faults, faults
    assert len(seen) >= cases * 0.9, len(seen)  # the requests were sent
    codes = {code for _, _, code in seen}
    assert {200, 303, 404}.issubset(codes) or {200, 404}.issubset(codes), codes


@pytest.mark.parametrize("token", [None, TOKEN])
def test_fuzzing_the_web_pages_and_event_streams_finds_no_server_error(
    tmp_path: Path, caplog, token
) -> None:
    fuzz_server(tmp_path, token, CASES, caplog)


@pytest.mark.slow
@pytest.mark.parametrize("token", [None, TOKEN])
def test_fuzzing_the_web_pages_longer(tmp_path: Path, caplog, token) -> None:
    fuzz_server(tmp_path, token, 3000, caplog)


def test_the_fuzzer_finds_a_server_error_where_there_is_one(tmp_path: Path, caplog) -> None:
    """The same client against a server whose job list fails: the fuzzing test can fail."""

    def boom(*a, **k):
        raise RuntimeError("a fault of the server")

    def hook(app) -> None:
        app.state.service.store.jobs = boom

    with pytest.raises(AssertionError):
        fuzz_server(tmp_path, None, 60, caplog, hook)
