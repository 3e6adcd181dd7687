"""Per-particle terms of the rates: the body force (a value of :mod:`engine.numerics.physics`)."""

from __future__ import annotations

from numba import njit, prange

from ..physics import acceleration


@njit(cache=True, parallel=True, error_model="numpy")
def add_body_force(force, pts, scale, ax, az):
    """ax[i] += scale[i] g_x(r_i), az[i] += scale[i] g_z(r_i) for the first ax.shape[0]
    particles, g the body force per unit mass of ``force`` (RSPH: scale the mass, for dP/dt;
    standard SPH: 1, for dv/dt). Each particle its own entry: 1 and 2 threads agree."""
    x = pts.r[0]
    z = pts.r[1]
    for i in prange(ax.shape[0]):
        gx, gz = acceleration(force, x[i], z[i])
        ax[i] += scale[i] * gx
        az[i] += scale[i] * gz
