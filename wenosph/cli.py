"""The ``wenosph`` command line: run a case, reproduce the paper, serve the API, run a worker.

``run`` and ``reproduce`` need no server (:mod:`wenosph.local`, :mod:`wenosph.reproduce`);
``serve`` and ``worker`` start the HTTP job service (:mod:`service`).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def _cmd_run(args: argparse.Namespace) -> int:
    from .local import run_case_file

    return run_case_file(
        Path(args.case), Path(args.out) if args.out else None, quiet=args.quiet, dask=args.dask
    )


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .reproduce import reproduce

    jobs = args.jobs if args.jobs is not None else _cores()
    if jobs < 1:
        print(f"wenosph: --jobs must be at least 1 (got {jobs})", file=sys.stderr)
        return 2
    return reproduce(Path(args.out), quick=args.quick, only=args.only, quiet=args.quiet, jobs=jobs)


def _cores() -> int:
    """The cores this process may run on (its CPU affinity where the platform has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _cmd_serve(args: argparse.Namespace) -> int:
    from service.app import serve

    return serve(host=args.host, port=args.port)


def _cmd_worker(args: argparse.Namespace) -> int:
    from service.worker import main as worker_main

    return worker_main()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="wenosph", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a case or study file locally and write table and plots")
    r.add_argument("case", help="case file (TOML), e.g. cases/fig2_reconstruction.toml")
    r.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run a study's runs on the Dask cluster at ADDRESS (e.g. tcp://127.0.0.1:8786)",
    )
    r.add_argument("--out", help="output folder (default: out/<case name>)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_cmd_run)

    q = sub.add_parser("reproduce", help="run every case of the paper's figures and tables")
    q.add_argument("--out", default="out/reproduce", help="output folder (resumable)")
    q.add_argument(
        "--quick",
        action="store_true",
        help="a smoke check: the paper's items at low resolution (1-2 minutes with the kernels "
        "to compile, seconds once they are), into out/reproduce-quick",
    )
    q.add_argument("--only", nargs="*", help="only these items (e.g. fig2 fig5 table1)")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="N",
        help="worker processes of one thread each for the untimed runs (default: the cores "
        "available; 1: every run in this process). The runs of Tables 1 and 2, which time "
        "them, run in this process alone",
    )
    q.set_defaults(func=_cmd_reproduce)

    s = sub.add_parser("serve", help="HTTP API plus worker(s) on the data directory")
    s.add_argument("--host", default=None, help="bind address (default from WENOSPH_HOST)")
    s.add_argument("--port", type=int, default=None, help="port (default from WENOSPH_PORT)")
    s.set_defaults(func=_cmd_serve)

    w = sub.add_parser("worker", help="a worker process that claims and runs queued jobs")
    w.set_defaults(func=_cmd_worker)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
