"""Solid walls whose particles follow the fluid: the generalised wall condition of Adami, Hu and
Adams (J. Comput. Phys. 231, 2012, eqs. 22-27).

A wall is layers of particles at fixed positions relative to the wall (which may move rigidly),
each with the wall's unit normal n_w (into the fluid), velocity v_w and acceleration a_w. At
every stage each wall particle w takes the state the fluid around it extrapolates to it:

    p_w  = max(0, [ sum_f p_f W_wf + (g - a_w) . sum_f rho_f r_wf W_wf ] / sum_f W_wf),
                                                                              r_wf = r_w - r_f
    vt_w = sum_f v_f W_wf / sum_f W_wf
    v_w' = ghost_velocity(slip, vt_w, v_w, n_w)      (free-slip: vt mirrored; no-slip: 2 v_w - vt)
    rho_w = rho(p_w)                                  (the equation of state inverted)

The pressure is the fluid's kernel average continued with the hydrostatic gradient rho (g - a_w)
of the momentum equation at the wall: exact for a hydrostatic (linear) pressure for any kernel,
so still water next to a wall sees the pressure it would see in the fluid's bulk. A negative
value is taken as 0: a wall pulls no fluid towards it (with the tension of the weakly
compressible fluid at a free surface near a wall, standard SPH's particles otherwise drift into
the wall: half a spacing deep at t sqrt(g / H) = 1.3 of the dam break at 20 particles across
the column, 1.3 spacings by 2; none with the clamp; docs/design.md, "Walls"). A wall particle
with no fluid within the support takes p = 0 and the wall's velocity.

The sums run over the fluid particles within the wall pass's support 2 h_w: the scheme's rows'
radius (2h for the kernel-only schemes, 4h for WENO's lateral stencils), so that every wall
particle that is a member of some fluid particle's stencil has a state. The pairs come from the
fluid's own neighbour rows, transposed once per build (:func:`wall_rows`), so walls cost no
neighbour search of their own.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from .kernel import w
from .neighbours import pair_vector
from .physics import acceleration, density, ghost_velocity, pressure

#: the wall particles' kinematics, (dim, nb) each: n the unit normal into the fluid, v the
#: velocity, a the acceleration (all particles of a rigid wall share v and a)
WallKinematics = namedtuple("WallKinematics", "n v a")
#: CSR of the fluid particles within reach of each wall particle: start (nb + 1,) int64, idx
#: int64 fluid indices, in increasing order within each row
WallRows = namedtuple("WallRows", "start idx")
#: the fluid's primitive state the pass reads, (n,) each: rho, and ux, uz the velocity, or the
#: momentum density rho v when ``momentum`` is true (the RSPH scheme's Q columns)
FluidState = namedtuple("FluidState", "rho ux uz momentum")
#: what the pass writes, (nb,) each: the wall particles' density, velocity and pressure
WallState = namedtuple("WallState", "rho vx vz p")


@njit(cache=True, error_model="numpy")
def wall_rows(start, idx, nf, nb):
    """The transposed fluid-wall part of the fluid's rows: for each wall particle k (particle
    nf + k) the fluid particles whose rows hold it, in increasing order."""
    count = np.zeros(nb + 1, np.int64)
    nrow = start.shape[0] - 1
    for i in range(nrow):
        for s in range(start[i], start[i + 1]):
            j = idx[s]
            if j >= nf:
                count[j - nf + 1] += 1
    for k in range(nb):
        count[k + 1] += count[k]
    out = np.empty(count[nb], np.int64)
    fill = count[:nb].copy()
    for i in range(nrow):
        for s in range(start[i], start[i + 1]):
            j = idx[s]
            if j >= nf:
                out[fill[j - nf]] = i
                fill[j - nf] += 1
    return count, out


@njit(cache=True, parallel=True, error_model="numpy")
def adami_states(pts, wrows, L, hw, fluid, eos, force, slip, kin, out):
    """The wall particles' state (module docstring) into ``out`` (:class:`WallState`).

    ``pts`` (:class:`~engine.numerics.containers.Points`, every particle, fluid first: the wall
    particles are nf + k, nf = pts.r.shape[1] - nb), ``wrows`` (:class:`WallRows`), ``L`` the
    periodic lengths, ``hw`` the pass's smoothing length, ``fluid`` (:class:`FluidState`),
    ``eos``, ``force`` and ``slip`` values of :mod:`engine.numerics.physics`, ``kin``
    (:class:`WallKinematics`). Each wall particle its own entries: 1 and 2 threads agree.
    """
    x = pts.r[0]
    z = pts.r[1]
    start = wrows.start
    idx = wrows.idx
    Lx = L[0]
    Lz = L[1]
    rho = fluid.rho
    ux = fluid.ux
    uz = fluid.uz
    momentum = fluid.momentum
    nx = kin.n[0]
    nz = kin.n[1]
    vwx = kin.v[0]
    vwz = kin.v[1]
    awx = kin.a[0]
    awz = kin.a[1]
    orho = out.rho
    ovx = out.vx
    ovz = out.vz
    op = out.p
    nb = start.shape[0] - 1
    nf = x.shape[0] - nb
    supp2 = 4.0 * hw * hw
    for k in prange(nb):
        wk = nf + k
        sw = 0.0
        sp = 0.0
        srx = 0.0
        srz = 0.0
        svx = 0.0
        svz = 0.0
        for s in range(start[k], start[k + 1]):
            f = idx[s]
            dx, dz = pair_vector(x[wk], z[wk], x[f], z[f], Lx, Lz)  # r_f - r_w
            d2 = dx * dx + dz * dz
            if d2 >= supp2:
                continue
            wf = w(math.sqrt(d2), hw)
            rf = rho[f]
            vfx = ux[f]
            vfz = uz[f]
            if momentum:
                vfx = vfx / rf
                vfz = vfz / rf
            sw += wf
            sp += pressure(eos, rf) * wf
            srx -= rf * dx * wf  # rho_f r_wf W_wf, r_wf = -(r_f - r_w)
            srz -= rf * dz * wf
            svx += vfx * wf
            svz += vfz * wf
        wall_v = (vwx[k], vwz[k])
        if sw > 0.0:
            gx, gz = acceleration(force, x[wk], z[wk])
            p = max(0.0, (sp + (gx - awx[k]) * srx + (gz - awz[k]) * srz) / sw)
            vt = (svx / sw, svz / sw)
            gvx, gvz = ghost_velocity(slip, vt, wall_v, (nx[k], nz[k]))
        else:
            p = 0.0
            gvx, gvz = wall_v
        op[k] = p
        orho[k] = density(eos, p)
        ovx[k] = gvx
        ovz[k] = gvz


__all__ = ["FluidState", "WallKinematics", "WallRows", "WallState", "adami_states", "wall_rows"]
