"""What a running case reports between steps, and how it ends early."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


class RunCancelled(RuntimeError):
    """The progress callback asked the run to stop."""


class RunFailed(RuntimeError):
    """The run broke down (NaN or blow-up); the message names step and time."""


@dataclass(frozen=True)
class Progress:
    """What a progress callback receives between steps."""

    step: int
    time: float
    t_hat: float
    fraction: float  # 0..1 of the whole run (or study)
    message: str


#: a callback returning True asks the run to stop (it then raises RunCancelled)
ProgressCallback = Callable[[Progress], bool | None]
