"""Telling the user when Numba compiles the kernels, and how long that took.

The kernels are compiled on their first call and cached on disk by Numba (``cache=True``), so a
fresh installation spends about a minute compiling during its first run and later runs load
them in a second or two. :class:`CompileNotice` listens to Numba's ``numba:compile`` events
(fired only when something is really compiled, not when it is loaded from the cache): it says
so when compiling starts and adds up the seconds spent.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from numba.core import event


class CompileNotice(event.Listener):
    """Announces the first compilation of a run and measures the compile time."""

    def __init__(self, write: Callable[[str], None]):
        self.write = write
        self.depth = 0
        self.started = 0.0
        self.seconds = 0.0
        self.label = ""
        self.announced = False

    def begin(self, label: str) -> None:
        """A new run: the next compilation is announced with ``label``."""
        self.label, self.announced, self.seconds = label, False, 0.0

    def on_start(self, ev: event.Event) -> None:
        if self.depth == 0:
            self.started = time.perf_counter()
            if not self.announced:
                self.announced = True
                where = f"{self.label}: " if self.label else ""
                self.write(
                    f"{where}compiling the Numba kernels (the first run only, about a minute; "
                    "Numba caches them for later runs) ..."
                )
        self.depth += 1

    def on_end(self, ev: event.Event) -> None:
        self.depth = max(0, self.depth - 1)
        if self.depth == 0:
            self.seconds += time.perf_counter() - self.started

    def report(self) -> None:
        """After a run: how long compiling took, if anything was compiled."""
        if self.seconds > 0:
            where = f"{self.label}: " if self.label else ""
            self.write(f"{where}kernels compiled in {self.seconds:.1f} s (cached from now on)")
        self.seconds = 0.0


@contextmanager
def compile_notice(write: Callable[[str], None]) -> Iterator[CompileNotice]:
    notice = CompileNotice(write)
    with event.install_listener("numba:compile", notice):
        yield notice
