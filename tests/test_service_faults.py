"""A client's mistake is a 4xx naming the field; a server fault a 500 problem; the connection
stays usable.

The inputs that once gave 500s (and reset the keep-alive connection) are sent to a real uvicorn
server on 127.0.0.1, all on one connection: each must be answered 4xx with its field, and the
connection must carry the next request.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # starlette's deprecation note about httpx2
    from fastapi.testclient import TestClient

from service_helpers import JSON_BODY, LiveServer, exchange, fast_settings, http_request

from service.app import create_app

DEEP = b"[" * 900 + b"]" * 900
HUGE = b"9" * 5000
#: (method, path, body, status, field): each once answered 500
MISTAKES = [
    (
        "POST",
        "/processes/reconstruction/execution",
        b'{"inputs": {"n": ' + HUGE + b"}}",
        422,
        "inputs.n",
    ),
    (
        "POST",
        "/processes/vortex/execution",
        b'{"inputs": {"resolution": -' + HUGE + b"}}",
        422,
        "inputs.resolution",
    ),
    (
        "POST",
        "/processes/vortex/execution",
        b'{"inputs": {"resolution": 10, "cfl": 1e-310}}',
        422,
        "inputs.cfl",
    ),
    (
        "POST",
        "/processes/vortex/execution",
        b'{"inputs": {"resolution": 10, "cfl": 5e-324}}',
        422,
        "inputs.cfl",
    ),
    (
        "POST",
        "/processes/vortex/execution",
        b'{"inputs": {"resolution": 10, "c0": 5e-324}}',
        422,
        "inputs.c0",
    ),
    (
        "POST",
        "/processes/acoustic_pulse/execution",
        b'{"inputs": {"resolution": 16, "amplitude": 5e-324}}',
        422,
        "inputs.amplitude",
    ),
    (
        "POST",
        "/processes/vortex/execution",
        b'{"inputs": {"resolution": 10, "cfl": NaN}}',
        422,
        "inputs.cfl",
    ),
    (
        "POST",
        "/processes/study/execution",
        b'{"inputs": {"values": [16, 32], "base": {"problem": "reconstruction", "n": '
        + DEEP
        + b"}}}",
        422,
        "inputs.base.n",
    ),
    (
        "POST",
        "/processes/study/execution",
        b'{"inputs": {"values": [16, 32], "base": {"problem": "reconstruction"}, "series": '
        b'[{"label": "a", "overrides": {"seed": ' + DEEP + b"}}]}}",
        422,
        "inputs.series[0].overrides.seed",
    ),
    (
        "POST",
        "/processes/study/execution",
        b'{"inputs": {"values": [16, ' + HUGE + b'], "base": {"problem": "reconstruction"}}}',
        422,
        "inputs.values.1",
    ),
    ("POST", "/processes/reconstruction/execution", b'{"inputs": {"n": 8}}', 422, "inputs.n"),
    ("GET", "/jobs?offset=9223372036854775808", b"", 422, "offset"),
    ("GET", "/jobs?offset=1e20", b"", 422, "offset"),
    ("GET", "/jobs?offset=" + HUGE.decode(), b"", 422, "offset"),
    ("GET", "/jobs?limit=" + HUGE.decode(), b"", 422, "limit"),
]


@pytest.fixture
def app(tmp_path: Path):
    return create_app(fast_settings(tmp_path / "data", workers=0))


@pytest.mark.parametrize(("method", "path", "body", "status", "field"), MISTAKES)
def test_a_client_mistake_is_4xx_naming_the_field(app, method, path, body, status, field) -> None:
    with TestClient(app) as c:  # raises any exception that reaches the server's edge
        r = c.request(method, path, content=body or None, headers=JSON_BODY if body else {})
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == field, r.json()


def test_every_mistake_on_one_keep_alive_connection(app) -> None:
    """All the inputs above, and a server fault, on ONE connection of a real server."""

    async def boom() -> None:
        raise RuntimeError("a fault of the server: internal detail s3cret")

    app.add_api_route("/boom", boom, methods=["GET"])
    reqs = [http_request(m, p, b) for m, p, b, _, _ in MISTAKES]
    reqs += [http_request("GET", "/boom"), http_request("GET", "/health")]
    with LiveServer(app) as srv:
        answers = exchange(srv.port, reqs)
    assert len(answers) == len(reqs)
    for (status, body), (_, _, _, want, field) in zip(answers, MISTAKES, strict=False):
        assert status == want and json.loads(body)["field"] == field, body[:300]
    status, body = answers[-2]
    fault = json.loads(body)
    assert status == 500 and fault["status"] == 500 and fault["type"].endswith("server-error")
    assert set(fault) == {"type", "title", "status", "detail", "instance"}
    assert b"Traceback" not in body and b"s3cret" not in body and b"RuntimeError" not in body
    assert answers[-1][0] in (200, 503)  # the connection carried the request after the fault


def test_a_server_fault_in_a_route_is_a_500_problem(app, caplog) -> None:
    def broken(*a, **k):
        raise OSError("disk on fire")

    app.state.service.store.jobs = broken
    with TestClient(app) as c:
        r = c.get("/jobs")
        assert r.status_code == 500 and r.json()["detail"] == "the server failed; see its log"
        assert c.get("/health").json()["status"] in ("ok", "degraded")
    assert "disk on fire" in caplog.text  # the traceback is in the log, not in the answer
