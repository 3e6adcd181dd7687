"""Where a scheme's rates spend their time, down to the machine instruction (Linux ``perf``).

    python -m bench.hotspots [--scheme weno] [--resolution 80] [--seconds 3] [--top 12]

Numba's compiled code carries no symbols ``perf`` can resolve, but its addresses can be read:
a child process evaluates the vortex's rates in a loop (one Numba thread), ``perf record -p``
samples it, and for each of the hottest addresses the code around it is read from
``/proc/PID/mem`` and disassembled with ``objdump``. Numba's reference counting shows as two
four-instruction functions (``lock incq (%rdi)`` / ``lock decq (%rdi)``), labelled here: their
share is what arrays taken out of tuples inside a hot loop cost (docs/performance.md, "Finding
the hot spots"). Needs ``perf`` (Debian: linux-perf), ``objdump`` (binutils) and permission to
read the child's memory (the same user).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCHEMES = {
    "sph": {"scheme": "sph"},
    "muscl": {"reconstruction": "muscl"},
    "weno": {"reconstruction": "weno"},
    "adaptive": {"reconstruction": "weno", "weno_stencils": "adaptive"},
}
CHILD = """
import json, sys, time
import engine
spec = json.loads(sys.argv[1])
case = {"problem": "vortex", "resolution": int(sys.argv[2]), "outputs": [100.0], **spec}
sim = engine.simulation(engine.load_case(case))
for _ in range(3):
    sim.step(100.0)
print("READY", flush=True)
t0 = time.time()
while time.time() - t0 < float(sys.argv[3]):
    sim.scheme.rates(0.0)
"""


def disassemble(pid: int, addr: int, before: int = 0x60, after: int = 0x30) -> list[str]:
    """The instructions around ``addr`` in the live process ``pid`` (objdump, AT&T syntax)."""
    with open(f"/proc/{pid}/mem", "rb") as f:
        f.seek(addr - before)
        code = f.read(before + after)
    with tempfile.NamedTemporaryFile(suffix=".bin") as tmp:
        tmp.write(code)
        tmp.flush()
        out = subprocess.run(
            [
                "objdump",
                "-D",
                "-b",
                "binary",
                "-m",
                "i386:x86-64",
                f"--adjust-vma={addr - before:#x}",
                tmp.name,
            ],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    lines = [ln for ln in out.splitlines() if re.match(r"\s+[0-9a-f]+:", ln)]
    # the first instructions may be decoded from the middle of one: keep those near addr
    return [ln for ln in lines if int(ln.split(":")[0], 16) >= addr - 0x30]


def label(code: list[str], addr: int) -> str:
    """'NRT_incref' / 'NRT_decref' for Numba's reference-count functions, else ''.

    A sample lands on or next to the atomic instruction: look at the few bytes around it.
    """
    near = " ".join(ln for ln in code if -6 <= int(ln.split(":")[0], 16) - addr <= 8)
    inc, dec = "lock incq" in near, "lock decq" in near
    if inc and not dec:
        return "NRT_incref (reference counting)"
    if dec and not inc:
        return "NRT_decref (reference counting)"
    return ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.hotspots", description=__doc__)
    ap.add_argument("--scheme", choices=sorted(SCHEMES), default="weno")
    ap.add_argument("--resolution", type=int, default=80)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--top", type=int, default=12)
    args = ap.parse_args(argv)
    for tool in ("perf", "objdump"):
        if shutil.which(tool) is None:
            ap.error(f"{tool} not found (Debian: apt-get install linux-perf binutils)")

    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    child = subprocess.Popen(
        [
            sys.executable,
            "-c",
            CHILD,
            json.dumps(SCHEMES[args.scheme]),
            str(args.resolution),
            str(args.seconds + 60.0),
        ],
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        if child.stdout.readline().strip() != "READY":
            raise RuntimeError("the child did not start its loop")
        time.sleep(0.5)
        with tempfile.TemporaryDirectory() as tmp:
            data = Path(tmp) / "perf.data"
            subprocess.run(
                [
                    "perf",
                    "record",
                    "-q",
                    "-o",
                    str(data),
                    "-F",
                    "4000",
                    "-p",
                    str(child.pid),
                    "--",
                    "sleep",
                    str(args.seconds),
                ],
                check=True,
                capture_output=True,
            )
            report = subprocess.run(
                ["perf", "report", "-i", str(data), "--stdio", "--sort", "sym"],
                capture_output=True,
                text=True,
                check=True,
            ).stdout
        rows = []
        for ln in report.splitlines():
            m = re.match(r"\s*([0-9.]+)%\s+\[\.\]\s+(0x[0-9a-f]+|\S.*)$", ln)
            if m:
                rows.append((float(m.group(1)), m.group(2).strip()))
        print(f"{args.scheme}, R/dx {args.resolution}, one thread, {args.seconds} s of samples")
        nrt = 0.0
        for share, sym in rows[: args.top]:
            text = ""
            if sym.startswith("0x"):
                addr = int(sym, 16)
                code = disassemble(child.pid, addr)
                text = label(code, addr)
                if text:
                    nrt += share
            print(f"{share:6.2f} %  {sym}  {text}")
        print(f"reference counting among these: {nrt:.1f} % of the samples")
        if rows and rows[0][1].startswith("0x"):
            addr = int(rows[0][1], 16)
            print(f"\nthe code around the hottest address {addr:#x}:")
            print("\n".join(disassemble(child.pid, addr)))
    finally:
        child.kill()
        child.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main())
