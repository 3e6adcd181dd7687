"""Helpers of the web, event-stream and browser tests: real HTTP servers on 127.0.0.1."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
from service_helpers import ROOT, worker_env

from service.settings import Settings


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_http(url: str, timeout: float = 60.0, proc: subprocess.Popen | None = None) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"server exited with {proc.returncode}")
        try:
            # /health is 503 while degraded (no worker yet, say): the server answers all the same
            if httpx.get(url, timeout=2.0).status_code in (200, 503):
                return
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    raise AssertionError(f"{url} did not answer within {timeout} s")


@contextlib.contextmanager
def threaded_server(app: Any) -> Iterator[str]:
    """The app under uvicorn in a thread of this process; yields its base URL."""
    import uvicorn

    port = free_port()
    config = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning")
    server = uvicorn.Server(config)
    t = threading.Thread(target=server.run, daemon=True)
    t.start()
    base = f"http://127.0.0.1:{port}"
    try:
        wait_http(base + "/health")
        yield base
    finally:
        server.should_exit = True
        t.join(15)


@contextlib.contextmanager
def serve(settings: Settings, log: Path, workers: int = 1, **env: str) -> Iterator[str]:
    """``wenosph serve`` as a subprocess (API and worker processes); yields its base URL."""
    port = free_port()
    environ = worker_env(settings, WENOSPH_WORKERS=str(workers), **env)
    environ["WENOSPH_HOST"], environ["WENOSPH_PORT"] = "127.0.0.1", str(port)
    with open(log, "w") as fh:
        p = subprocess.Popen(
            [sys.executable, "-m", "wenosph", "serve"],
            env=environ,
            cwd=ROOT,
            stdout=fh,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    base = f"http://127.0.0.1:{port}"
    try:
        wait_http(base + "/health", proc=p)
        yield base
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
        try:
            p.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(10)


def read_events(response: httpx.Response, stop: Any) -> list[tuple[str, str]]:
    """(event, data) pairs of a server-sent-events response until ``stop(event, data)``."""
    out: list[tuple[str, str]] = []
    event, data = "message", []
    for line in response.iter_lines():
        if line == "":
            if data:
                out.append((event, "\n".join(data)))
                if stop(event, out[-1][1]):
                    return out
            event, data = "message", []
        elif line.startswith("event:"):
            event = line[6:].strip()
        elif line.startswith("data:"):
            data.append(line[5:].strip())
    return out


def with_csrf(client: Any, data: dict[str, str] | None = None, page: str = "/ui/login") -> dict:
    """A form's fields plus the CSRF token a page gives this client (its cookie kept by the
    client), as a browser posts them."""
    import re

    html = client.get(page).text
    token = re.search(r'name="csrf_token" value="([0-9a-f]+)"', html).group(1)
    return {**(data or {}), "csrf_token": token}
