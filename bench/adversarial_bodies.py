"""What an adversarial request body costs the job service: time and memory of the server.

    python -m bench.adversarial_bodies [--repeat 5] [--sizes 10000,100000,1000000]

For each kind of body and each size, a fresh ``wenosph serve`` (API only, no worker, a
temporary data directory) on 127.0.0.1 is warmed with one valid submission, then sent the body
``--repeat`` times. Printed per row: the answer's status, the median and the largest time from
sending the request to the last byte of the answer (loopback: the server's time), and the
server's extra memory, its peak resident size (``VmHWM``) after the bodies less the peak after
the warm-up. The issue's goal (issue 29): under 50 ms and under 20 MB extra for any of them.

Kinds: unknown keys of a case; a study whose series each carry unknown keys and wrong values
(many validation errors within the key cap); deep nesting; one long string; many long
integers; output times of subnormal numbers; the web form with as many fields as fit, and a
study's form whose base case (a JSON field) holds as many unknown keys as fit.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]


def _fill(make, size: int) -> bytes:
    """The largest body ``make(n)`` of at most ``size`` bytes (n by bisection)."""
    lo, hi = 1, 1
    while len(make(hi)) <= size:
        lo, hi = hi, hi * 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if len(make(mid)) <= size:
            lo = mid
        else:
            hi = mid
    return make(lo)


def unknown_keys(n: int) -> bytes:
    return json.dumps({"inputs": {"resolution": 12, **{f"k{i}": 1 for i in range(n)}}}).encode()


def study_errors(n: int) -> bytes:
    series = [
        {
            "label": f"s{k}",
            "overrides": {"cfl": 7, "degree": "x", **{f"k{i}": 1 for i in range(90)}},
        }
        for k in range(n)
    ]
    return json.dumps(
        {"inputs": {"base": {"problem": "vortex"}, "values": [16, 24], "series": series}}
    ).encode()


def deep(n: int) -> bytes:
    return b'{"inputs": {"resolution": ' + b"[" * n + b"]" * n + b"}}"


def long_string(n: int) -> bytes:
    return json.dumps({"inputs": {"resolution": 12, "name": "x" * n}}).encode()


def long_integers(n: int) -> bytes:
    return b'{"inputs": {"resolution": 12, "outputs": [' + b",".join([b"9" * 29] * n) + b"]}}"


def subnormals(n: int) -> bytes:
    return json.dumps({"inputs": {"resolution": 12, "outputs": [5e-324] * n}}).encode()


def form_fields(n: int) -> bytes:
    from urllib.parse import urlencode

    return urlencode([("resolution", "2"), *((f"f{i}", "x") for i in range(n))]).encode()


def form_json(n: int) -> bytes:
    from urllib.parse import urlencode

    base = json.dumps({"problem": "vortex", **{f"k{i}": 1 for i in range(n)}})
    return urlencode([("base", base), ("values", "16, 24")]).encode()


KINDS = {
    "unknown keys": (unknown_keys, "/processes/vortex/execution"),
    "study: errors in every series": (study_errors, "/processes/study/execution"),
    "deep nesting": (deep, "/processes/vortex/execution"),
    "one long string": (long_string, "/processes/vortex/execution"),
    "long integers": (long_integers, "/processes/vortex/execution"),
    "subnormal numbers": (subnormals, "/processes/vortex/execution"),
    "web form: many fields": (form_fields, "/ui/processes/vortex"),
    "web form: study base of unknown keys": (form_json, "/ui/processes/study"),
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def peak_kb(pid: int) -> int:
    text = Path(f"/proc/{pid}/status").read_text()
    return int(re.search(r"VmHWM:\s+(\d+) kB", text).group(1))


class Server:
    def __init__(self):
        self.dir = Path(tempfile.mkdtemp(prefix="wenosph-bench-"))
        self.port = free_port()
        env = {k: v for k, v in os.environ.items() if not k.startswith("WENOSPH_")}
        env.update(
            WENOSPH_DATA_DIR=str(self.dir),
            WENOSPH_WORKERS="0",
            WENOSPH_HOST="127.0.0.1",
            WENOSPH_PORT=str(self.port),
            WENOSPH_MAX_QUEUED="1000000",
            WENOSPH_SUBMIT_BURST="1000000",
            PYTHONPATH=str(ROOT) + os.pathsep + env.get("PYTHONPATH", ""),
        )
        self.log = open(self.dir / "serve.log", "w")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "wenosph", "serve"],
            env=env,
            cwd=self.dir,
            stdout=self.log,
            stderr=subprocess.STDOUT,
        )
        self.base = f"http://127.0.0.1:{self.port}"
        deadline = time.monotonic() + 120
        while True:
            try:
                httpx.get(self.base + "/health", timeout=2)
                break
            except httpx.TransportError:
                if time.monotonic() > deadline or self.proc.poll() is not None:
                    raise RuntimeError((self.dir / "serve.log").read_text()) from None
                time.sleep(0.1)

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(30)
        self.log.close()
        shutil.rmtree(self.dir, ignore_errors=True)


def measure(kind: str, size: int, repeat: int) -> dict:
    make, path = KINDS[kind]
    body = _fill(make, size)
    srv = Server()
    try:
        with httpx.Client(base_url=srv.base, timeout=600) as c:
            headers = {"Content-Type": "application/json"}
            if path.startswith("/ui/"):
                page = c.get("/ui/login").text
                token = re.search(r'name="csrf_token" value="([0-9a-f]+)"', page).group(1)
                body += f"&csrf_token={token}".encode()
                headers = {"Content-Type": "application/x-www-form-urlencoded"}
            warm = c.post(
                "/processes/vortex/execution",
                json={"inputs": {"resolution": 12, "k": 1, "cfl": 9}},
            )
            assert warm.status_code == 422, warm.text
            if path.startswith("/ui/"):
                c.post(path, content=form_fields(3) + body[-80:], headers=headers)
            base = peak_kb(srv.proc.pid)
            times, status, answer = [], 0, 0
            for _ in range(repeat):
                t0 = time.perf_counter()
                r = c.post(path, content=body, headers=headers)
                times.append(time.perf_counter() - t0)
                status, answer = r.status_code, len(r.content)
            extra = (peak_kb(srv.proc.pid) - base) / 1024.0
    finally:
        srv.stop()
    return {
        "kind": kind,
        "bytes": len(body),
        "status": status,
        "answer bytes": answer,
        "median ms": 1000 * statistics.median(times),
        "max ms": 1000 * max(times),
        "extra MB": extra,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sizes", default="10000,100000,1000000")
    ap.add_argument("--kinds", default=",".join(KINDS))
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    print(
        f"{'kind':32} {'bytes':>8} {'status':>6} {'answer':>7} {'median ms':>9} "
        f"{'max ms':>7} {'extra MB':>8}"
    )
    worst_ms = worst_mb = 0.0
    for kind in args.kinds.split(","):
        for size in sizes:
            row = measure(kind, size, args.repeat)
            worst_ms, worst_mb = max(worst_ms, row["max ms"]), max(worst_mb, row["extra MB"])
            print(
                f"{row['kind']:32} {row['bytes']:8d} {row['status']:6d} {row['answer bytes']:7d} "
                f"{row['median ms']:9.1f} {row['max ms']:7.1f} {row['extra MB']:8.1f}",
                flush=True,
            )
    print(f"worst: {worst_ms:.1f} ms, {worst_mb:.1f} MB extra (goal: under 50 ms, under 20 MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
