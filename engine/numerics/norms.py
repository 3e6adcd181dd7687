"""Error norms and observed orders of convergence."""

from __future__ import annotations

import math

import numpy as np


def rms(e: np.ndarray, V: np.ndarray | None = None) -> float:
    """Volume-weighted RMS sqrt(sum V e^2 / sum V) (plain RMS when V is None)."""
    e = np.asarray(e, dtype=np.float64)
    if e.size == 0:
        return math.nan
    if V is None:
        return float(np.sqrt(np.mean(e * e)))
    V = np.asarray(V, dtype=np.float64)
    return float(np.sqrt(np.sum(V * e * e) / np.sum(V)))


def integral_l2(e: np.ndarray, V: np.ndarray, length: float) -> float:
    """Discrete L2 integral sqrt(sum (V / length^2) e^2) in units of ``length``."""
    e = np.asarray(e, dtype=np.float64)
    return float(np.sqrt(np.sum(np.asarray(V) / (length * length) * e * e)))


def linf(e: np.ndarray) -> float:
    e = np.asarray(e, dtype=np.float64)
    return float(np.max(np.abs(e))) if e.size else math.nan


def observed_order(e1: float, e2: float, dx1: float, dx2: float) -> float:
    """p = log(e1 / e2) / log(dx1 / dx2) between two resolutions (nan if undefined)."""
    if not (e1 > 0 and e2 > 0 and dx1 > 0 and dx2 > 0) or dx1 == dx2:
        return math.nan
    return math.log(e1 / e2) / math.log(dx1 / dx2)


def orders(errors: list[float], dxs: list[float]) -> list[float]:
    """Observed order between each resolution and the previous one (nan for the first)."""
    out = [math.nan]
    for k in range(1, len(errors)):
        out.append(observed_order(errors[k - 1], errors[k], dxs[k - 1], dxs[k]))
    return out
