"""Fuzzing the live OpenAPI document: no input gets a server error.

The API is served by uvicorn on 127.0.0.1 (no worker: submitted jobs stay queued); schemathesis
(its command line) reads /openapi.json from it and sends what the schema allows and what it
does not (its coverage, fuzzing and stateful phases: boundary values, wrong types, huge
numbers, request sequences that follow the responses' links) for a bounded time, with every
check of schemathesis but one (CONFIG): no 5xx, every status code and response (the event
streams' events included) as documented, schema-valid requests accepted and schema-violating
ones refused, the Allow header of a 405 naming every documented method. The default suite
spends about a minute (WENOSPH_FUZZ_SECONDS); ``pytest -m slow`` runs ten minutes with other
seeds.
"""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import threading
from pathlib import Path

import pytest
from service_helpers import LiveServer, fast_settings

from service.app import create_app

SECONDS = int(os.environ.get("WENOSPH_FUZZ_SECONDS", "45"))
#: schemathesis's configuration: every check is on. A schema-valid case may still be 422 on
#: the execute routes, for what no JSON schema can say (the size and cost budgets, which
#: depend on products of keys; rules between keys, such as rho_max above rho0); the 422 is
#: documented so, and its answer names the field and the rule.
#: One check is off (EXCLUDED, on the command line: ``--checks all`` there overrides a
#: configuration file's ``enabled = false``): use_after_free expects a 404 from a job after its
#: DELETE, but DELETE here is OGC API - Processes' dismiss, which keeps the job's record with
#: status "dismissed" (the standard's job list filters on that status; the route's description
#: says so), and only its files go.
EXCLUDED = "use_after_free"
CONFIG = """
[[operations]]
include-path-regex = "/execution$"
checks.positive_data_acceptance.expected-statuses = ["2xx", "422"]
"""


def fuzz(tmp_path: Path, seconds: int, seed: int, caplog) -> str:
    exe = shutil.which("schemathesis")
    if exe is None:  # the test extra installs it (pyproject.toml)
        pytest.fail("schemathesis is not installed: python -m pip install -e '.[test]'")
    # a queue that never fills and no rate limit (503 is a 5xx): what is tested is the answer
    # to each input
    s = fast_settings(tmp_path / "data", workers=0, max_queued=10**6, submit_burst=10**6)
    app = create_app(s)
    # a worker's heartbeat, so that /health is "ok" (200), not "degraded" (503, a 5xx)
    store, beating = app.state.service.store, threading.Event()
    store.worker_seen("fuzz", 0.0)

    def beat() -> None:
        while not beating.wait(0.5):
            store.worker_seen("fuzz", 0.0)

    threading.Thread(target=beat, daemon=True).start()
    (tmp_path / "schemathesis.toml").write_text(CONFIG)
    log = tmp_path / "schemathesis.txt"
    with caplog.at_level(logging.ERROR, logger="wenosph.api"), LiveServer(app) as srv:
        r = subprocess.run(
            [
                exe,
                "run",
                f"{srv.base}/openapi.json",
                "--checks",
                "all",
                "--exclude-checks",
                EXCLUDED,
                "--max-time",
                str(seconds),
                "--seed",
                str(seed),
                "--workers",
                "1",
                "--request-timeout",
                "30",
            ],
            cwd=tmp_path,  # its hypothesis database stays out of the repository
            capture_output=True,
            text=True,
            timeout=seconds + 300,
        )
    beating.set()
    out = r.stdout + r.stderr
    log.write_text(out)
    assert r.returncode == 0, out[-6000:]
    assert "Server error" not in out
    faults = [rec.getMessage() for rec in caplog.records if "unhandled error" in rec.getMessage()]
    assert not faults, faults
    return out


def test_fuzzing_the_live_openapi_finds_no_server_error(tmp_path: Path, caplog) -> None:
    out = fuzz(tmp_path, SECONDS, 11, caplog)
    assert "generated" in out and "passed" in out


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_fuzzing_the_live_openapi_longer(tmp_path: Path, caplog, seed: int) -> None:
    fuzz(tmp_path, 300, seed, caplog)
