"""The stationary weakly compressible vortex (paper eq. 22 with its square root restored; SPEC 2).

    s          = 2 r / r0
    rho(r)     = rho0 + (rhoM - rho0) (1 - (1 + s) exp(-s))
    u_theta(r) = s c0 sqrt( (rhoM - rho0) exp(-s) / rho(r) )
    p(r)       = c0^2 (rho(r) - rho0)                                (eq. 7)

The flow turns counter-clockwise: v = u_theta (-z, x) / r. The angular speed
omega(r) = u_theta / r = (2 c0 / r0) sqrt((rhoM - rho0) exp(-s) / rho) is finite at r = 0.
It satisfies rho u_theta^2 / r = dp/dr, hence the steady Euler equations (tested).

``par`` packs the parameters as a float64 array (c0, rho0, rhoM, r0) for compiled code.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def params(c0: float, rho0: float, rho_max: float, r0: float) -> np.ndarray:
    return np.array([c0, rho0, rho_max, r0], dtype=np.float64)


@njit(cache=True, inline="always")
def omega(r: float, par: np.ndarray) -> float:
    """Angular speed u_theta(r) / r."""
    c0, rho0, rhom, r0 = par[0], par[1], par[2], par[3]
    s = 2.0 * r / r0
    e = math.exp(-s)
    rho = rho0 + (rhom - rho0) * (1.0 - (1.0 + s) * e)
    return 2.0 * c0 / r0 * math.sqrt((rhom - rho0) * e / rho)


@njit(cache=True, inline="always")
def density(r: float, par: np.ndarray) -> float:
    rho0, rhom, r0 = par[1], par[2], par[3]
    s = 2.0 * r / r0
    return rho0 + (rhom - rho0) * (1.0 - (1.0 + s) * math.exp(-s))


@njit(cache=True, inline="always")
def state(x: float, z: float, par: np.ndarray):
    """Exact (rho, rho u, rho w) at (x, z)."""
    r = math.sqrt(x * x + z * z)
    rho = density(r, par)
    om = omega(r, par)
    return rho, -rho * om * z, rho * om * x


@njit(cache=True)
def fill_state(x, z, par, rho, vx, vz):
    """Exact density and velocity at each (x, z) into rho, vx, vz."""
    for k in range(x.shape[0]):
        r = math.sqrt(x[k] * x[k] + z[k] * z[k])
        rho[k] = density(r, par)
        om = omega(r, par)
        vx[k] = -om * z[k]
        vz[k] = om * x[k]


@njit(cache=True)
def rotate(x0, z0, par, t, x, z):
    """Positions at time t of points starting at (x0, z0) moving on exact circles."""
    for k in range(x0.shape[0]):
        r = math.sqrt(x0[k] * x0[k] + z0[k] * z0[k])
        a = omega(r, par) * t
        ca = math.cos(a)
        sa = math.sin(a)
        x[k] = ca * x0[k] - sa * z0[k]
        z[k] = sa * x0[k] + ca * z0[k]


# NumPy versions for set-up, errors and tests


def density_np(r, c0, rho0, rho_max, r0):
    s = 2.0 * np.asarray(r) / r0
    return rho0 + (rho_max - rho0) * (1.0 - (1.0 + s) * np.exp(-s))


def u_theta_np(r, c0, rho0, rho_max, r0):
    s = 2.0 * np.asarray(r) / r0
    return s * c0 * np.sqrt((rho_max - rho0) * np.exp(-s) / density_np(r, c0, rho0, rho_max, r0))


def pressure_np(r, c0, rho0, rho_max, r0):
    return c0 * c0 * (density_np(r, c0, rho0, rho_max, r0) - rho0)
