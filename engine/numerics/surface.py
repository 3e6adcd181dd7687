"""Free-surface particles and their normals (Marrone et al., Comput. Methods Appl. Mech. Engrg.
199, 2010, section 2).

For each fluid particle i, on its neighbour rows (fluid and wall particles: a wall fills the
support as fluid would, so no particle at a wall is taken for a surface one):

1. the renormalisation matrix M_i = sum_j V_j grad_i W_ij (x) (r_j - r_i) (the identity in the
   bulk of a lattice) and its smallest eigenvalue lambda_i: about 1 inside, about 1/2 at a flat
   surface, near 0 for a particle alone;
2. the normal n_i = nu_i / |nu_i|, nu_i = -M_i^-1 sum_j V_j grad_i W_ij (the renormalised
   gradient of a constant field's kernel sum: zero inside, outwards at the surface);
3. lambda_i <= LAMBDA_SURFACE: a surface particle; lambda_i > LAMBDA_INTERIOR: an interior one;
   between them the umbrella scan decides: with T = r_i + s n_i (s the scan length), particle i
   is a surface particle if no neighbour j lies in the umbrella-shaped region around T:
   |r_j - r_i| >= sqrt(2) s and |r_j - T| < s, or |r_j - r_i| < sqrt(2) s and |n . (r_j - T)| +
   |t . (r_j - T)| < s (t the tangent).

Marrone et al. scan with the kernel's smoothing length at h / dx = 1.33; here the scan length is
``scan`` times the particle spacing (1.33 by default, the same region in spacings), so that the
test does not depend on this code's h / dx (2 by default): the detection on known sets (a
block, a disc, a block with a hole) is tested in tests/test_free_surface.py.

Output per fluid particle: the flag (1 surface, 0 not), lambda and n (zero for an interior
particle whose nu vanishes).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from .kernel import dw_dr_over_r
from .neighbours import EDGE2, pair_vector

#: at or below: a surface particle without a scan (Marrone et al. 2010)
LAMBDA_SURFACE = 0.2
#: above: an interior particle without a scan
LAMBDA_INTERIOR = 0.75
#: the scan length in particle spacings (Marrone et al.'s h at their h / dx = 1.33)
SCAN_SPACINGS = 1.33

#: flag (nrow,) int8, lam (nrow,), n (dim, nrow): what :func:`detect_surface` writes
Surface = namedtuple("Surface", "flag lam n")


def new_surface(nrow: int, dim: int = 2) -> Surface:
    return Surface(np.zeros(nrow, np.int8), np.ones(nrow), np.zeros((dim, nrow)))


@njit(cache=True, parallel=True, error_model="numpy")
def detect_surface(pts, rows, h, scan, out):
    """Free-surface particles of the rows' particles (module docstring) into ``out``
    (:class:`Surface`); ``scan`` the scan length (a length: SCAN_SPACINGS dx)."""
    x = pts.r[0]
    z = pts.r[1]
    V = pts.V
    start = rows.start
    idx = rows.idx
    ninner = rows.ninner
    Lx = rows.L[0]
    Lz = rows.L[1]
    flag = out.flag
    lam = out.lam
    nx_ = out.n[0]
    nz_ = out.n[1]
    supp2 = 4.0 * h * h * EDGE2
    s2 = math.sqrt(2.0) * scan
    for i in prange(start.shape[0] - 1):
        m00 = 0.0
        m01 = 0.0
        m11 = 0.0
        gx = 0.0
        gz = 0.0
        for s in range(start[i], start[i] + ninner[i]):
            j = idx[s]
            dx, dz = pair_vector(x[i], z[i], x[j], z[j], Lx, Lz)
            d2 = dx * dx + dz * dz
            if d2 > supp2 or d2 == 0.0:
                continue
            f = -dw_dr_over_r(math.sqrt(d2), h) * V[j]  # V_j grad_i W_ij = f (dx, dz)
            m00 += f * dx * dx
            m01 += f * dx * dz
            m11 += f * dz * dz
            gx += f * dx
            gz += f * dz
        # the smaller eigenvalue of the symmetric M
        tr = 0.5 * (m00 + m11)
        dif = 0.5 * (m00 - m11)
        li = tr - math.sqrt(dif * dif + m01 * m01)
        lam[i] = li
        det = m00 * m11 - m01 * m01
        ux = 0.0
        uz = 0.0
        if det > 1e-12 * (m00 * m00 + m11 * m11) and det > 0.0:
            # nu = -M^-1 sum V_j grad_i W_ij
            ux = -(m11 * gx - m01 * gz) / det
            uz = -(-m01 * gx + m00 * gz) / det
        else:
            ux = -gx
            uz = -gz
        un = math.sqrt(ux * ux + uz * uz)
        if un > 0.0:
            ux /= un
            uz /= un
        nx_[i] = ux
        nz_[i] = uz
        if li <= LAMBDA_SURFACE:
            flag[i] = 1
            continue
        if li > LAMBDA_INTERIOR or un == 0.0:
            flag[i] = 0
            continue
        # the umbrella scan around T = r_i + scan n
        tx = -uz
        tz = ux
        free = True
        for s in range(start[i], start[i] + ninner[i]):
            j = idx[s]
            dx, dz = pair_vector(x[i], z[i], x[j], z[j], Lx, Lz)
            d2 = dx * dx + dz * dz
            if d2 == 0.0:
                continue
            ax = dx - scan * ux  # r_j - T
            az = dz - scan * uz
            if math.sqrt(d2) >= s2:
                if ax * ax + az * az < scan * scan:
                    free = False
                    break
            elif abs(ax * ux + az * uz) + abs(ax * tx + az * tz) < scan:
                free = False
                break
        flag[i] = 1 if free else 0


@njit(cache=True, error_model="numpy")
def project_tangential(surface, lam_max, vx, vz):
    """v -= (v . n) n for the surface particles and those with lambda < lam_max (the surface's
    layer), in place: a shifting or regularising velocity along the free surface only."""
    flag = surface.flag
    lam = surface.lam
    nx = surface.n[0]
    nz = surface.n[1]
    for i in range(vx.shape[0]):
        if flag[i] != 0 or lam[i] < lam_max:
            d = vx[i] * nx[i] + vz[i] * nz[i]
            vx[i] -= d * nx[i]
            vz[i] -= d * nz[i]


@njit(cache=True, error_model="numpy")
def drop_sparse_gradients(surface, grad):
    """Zero the gradients (nrow, ncomp, dim) of the particles whose support is too sparse for one
    (lambda <= LAMBDA_SURFACE); returns their number."""
    lam = surface.lam
    k = 0
    for i in range(grad.shape[0]):
        if lam[i] <= LAMBDA_SURFACE:
            grad[i] = 0.0
            k += 1
    return k


__all__ = [
    "drop_sparse_gradients",
    "project_tangential",
    "LAMBDA_INTERIOR",
    "LAMBDA_SURFACE",
    "SCAN_SPACINGS",
    "Surface",
    "detect_surface",
    "new_surface",
]
