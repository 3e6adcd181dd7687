"""The time integrator's compiled array updates (shared by the integrator and the schemes)."""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def axpy(u, u0, d, a, f):
    """u[:f] = u0[:f] + a d[:f] (compiled: the time loop allocates nothing per step)."""
    for k in range(f):
        u[k] = u0[k] + a * d[k]


@njit(cache=True)
def trapezoid(x, x0, a, v_n, v_new, f):
    """x[:f] = x0 + a (v_n + v_new): the corrector's position update."""
    for k in range(f):
        x[k] = x0[k] + a * (v_n[k] + v_new[k])
