"""The runs of a long study in a JSON-lines file: each appended as it finishes, the file read back
so that an interrupted study resumes where it stopped (``--jsonl`` of the bench scripts).

A record is one JSON object a line; ``key`` maps a record to the string that names its run (a
case's keys, sorted), so that a run is looked up by what it computes, not by the line it is on.
A line cut short by a killed process is skipped with a warning (the run is computed again), and
the next record starts on a line of its own.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable


def case_key(spec) -> str:
    """The name of a run: its keys (or values) as sorted JSON."""
    return json.dumps(spec, sort_keys=True)


class Records:
    """The records of ``path`` (none if it is None or absent) by ``key``; :meth:`add` appends."""

    def __init__(self, path: str | None, key: Callable[[dict], str] = lambda r: r["key"]):
        self.path, self.key, self.done = path, key, {}
        self._newline = False  # the file ends in a cut line: start the next record below it
        if path and os.path.exists(path):
            with open(path, "rb") as fh:
                fh.seek(0, os.SEEK_END)
                if fh.tell() > 0:
                    fh.seek(-1, os.SEEK_END)
                    self._newline = fh.read(1) != b"\n"
            with open(path) as fh:
                for n, line in enumerate(fh, 1):
                    if not line.strip():
                        continue
                    try:
                        r = json.loads(line)
                    except json.JSONDecodeError:
                        print(f"{path}:{n}: not a whole record, run again", file=sys.stderr)
                        continue
                    self.done[key(r)] = r

    def __contains__(self, k: str) -> bool:
        return k in self.done

    def __getitem__(self, k: str) -> dict:
        return self.done[k]

    def add(self, record: dict) -> dict:
        """Keep ``record`` under its key and append it to the file."""
        self.done[self.key(record)] = record
        if self.path:
            with open(self.path, "a") as fh:
                fh.write("\n" * self._newline + json.dumps(record) + "\n")
            self._newline = False
        return record


__all__ = ["Records", "case_key"]
