"""The first job of a fresh `wenosph serve`: how long a default vortex case takes to its result
with an empty kernel cache, with and without the worker's warm-up (WENOSPH_WARMUP).

    python -m bench.first_job [--resolution 20] [--rounds 1]

Each scenario is a `wenosph serve` of its own (one worker, the machine's cores) on a temporary
data directory with an empty NUMBA_CACHE_DIR, as on a fresh checkout:

* warm-up off, the job posted as soon as the API answers: the first job compiles its kernels;
* warm-up on, the job posted as soon as the API answers: it waits for the warm-up, then runs;
* warm-up on, the job posted once /health says no worker is warming: what a user who opens the
  page and fills the form in meanwhile gets.

Printed: seconds from the start of `wenosph serve` to the API's first answer, to the end of the
warm-up, and from the POST to the job's successful status (polled every 0.1 s). Nothing is
asserted; docs/performance.md quotes the table.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = (
    ("warm-up off, posted at once", False, False),
    ("warm-up on, posted at once", True, False),
    ("warm-up on, posted after it", True, True),
)


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _until(what, timeout: float, step: float = 0.1):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            v = what()
        except httpx.TransportError:
            v = None
        if v:
            return v
        time.sleep(step)
    raise TimeoutError(f"not within {timeout:g} s")


def scenario(warmup: bool, wait: bool, resolution: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        port = _port()
        env = {k: v for k, v in os.environ.items() if not k.startswith("WENOSPH_")}
        env.update(
            NUMBA_CACHE_DIR=str(Path(tmp) / "numba"),
            WENOSPH_DATA_DIR=str(Path(tmp) / "data"),
            WENOSPH_PORT=str(port),
            WENOSPH_WORKERS="1",
            WENOSPH_WARMUP="true" if warmup else "false",
            PYTHONPATH=str(ROOT),
        )
        t0 = time.monotonic()
        log = open(Path(tmp) / "serve.log", "w")  # noqa: SIM115 - closed below
        p = subprocess.Popen(
            [sys.executable, "-m", "wenosph", "serve"], env=env, cwd=ROOT, stdout=log, stderr=log
        )
        out: dict[str, float] = {}
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10) as c:

                def health():
                    h = c.get("/health").json()
                    return h if h["workers"] >= 1 else None

                _until(lambda: c.get("/health").status_code in (200, 503), 120)
                out["api"] = time.monotonic() - t0
                if wait:
                    _until(lambda: (h := health()) and h["warming"] == 0, 900)
                    out["warm"] = time.monotonic() - t0
                t1 = time.monotonic()
                r = c.post(
                    "/processes/vortex/execution", json={"inputs": {"resolution": resolution}}
                )
                r.raise_for_status()
                job = r.json()["jobID"]

                def finished():
                    s = c.get(f"/jobs/{job}").json()["status"]
                    if s in ("failed", "dismissed"):
                        raise RuntimeError(f"job {job} {s}")
                    return s == "successful"

                _until(finished, 1800)
                out["job"] = time.monotonic() - t1
                out["total"] = time.monotonic() - t0
        finally:
            p.terminate()
            p.wait(60)
            log.close()
        return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--resolution", type=int, default=20, help="the job's R/dx (default 20)")
    ap.add_argument("--rounds", type=int, default=1, help="each scenario this many times")
    a = ap.parse_args(argv)
    if not 10 <= a.resolution <= 200:
        ap.error(f"--resolution: {a.resolution} is outside 10-200")
    print(
        f"| scenario (vortex R/dx {a.resolution}, empty kernel cache) | API up s | warm-up "
        "done s | POST to result s | serve start to result s |\n|---|---|---|---|---|"
    )
    for _ in range(max(1, a.rounds)):
        for label, warmup, wait in SCENARIOS:
            o = scenario(warmup, wait, a.resolution)
            warm = f"{o['warm']:.1f}" if "warm" in o else "-"
            print(
                f"| {label} | {o['api']:.1f} | {warm} | {o['job']:.1f} | {o['total']:.1f} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
