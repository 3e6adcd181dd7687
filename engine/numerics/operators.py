"""SPH operators shared by schemes and diagnostics (gather form over the row particles).

    C_i      = sum_j V_j W_ij                         (the partition of unity, eq. 24)
    grad C_i = sum_j V_j grad_i W_ij                   (its gradient; 0 on a regular lattice)

|grad C| r0 measures particle disorder (Fig. 4); -grad C drives the ALE shifting velocity.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .containers import Points, Rows
from .kernel import dw_dr_over_r
from .neighbours import pair_vector


@njit(cache=True, parallel=True, error_model="numpy")
def grad_partition_vec(pts, rows, h, gx_out, gz_out):
    """grad C_i = sum_j V_j grad_i W_ij over the inner slots of each row, into gx_out, gz_out.

    ``pts`` (:class:`~engine.numerics.containers.Points`), ``rows``
    (:class:`~engine.numerics.containers.Rows`); gx_out, gz_out (nrow,) written.
    """
    x = pts.r[0]
    z = pts.r[1]
    V = pts.V
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.L[0]
    Lz = rows.L[1]
    for i in prange(start.shape[0] - 1):
        gx = 0.0
        gz = 0.0
        for s in range(start[i], start[i] + ninner[i]):
            j = idx[s]
            dx, dz = pair_vector(x[i], z[i], x[j], z[j], Lx, Lz)
            r = math.sqrt(dx * dx + dz * dz)
            f = -dw_dr_over_r(r, h) * V[j]  # grad_i W_ij = -W'/r (r_j - r_i)
            gx += f * dx
            gz += f * dz
        gx_out[i] = gx
        gz_out[i] = gz


def grad_partition(pts: Points, rows: Rows, h: float) -> np.ndarray:
    """|grad C_i| (eq. 24 without the factor r0) of the row particles."""
    nrow = rows.start.shape[0] - 1
    gx = np.empty(nrow)
    gz = np.empty(nrow)
    grad_partition_vec(pts, rows, h, gx, gz)
    return np.hypot(gx, gz)
