"""Rusanov flux of the ALE Euler system, contracted with the kernel gradient (eqs. 8-10).

The flux matrix (9) is F(rho, v, p, v0) = [rho (v - v0); rho v (x) (v - v0) + p I] and the
Rusanov flux (10) of a pair with transport velocity v0bar_ij = (v0_i + v0_j) / 2 is

    F_ij = 1/2 [F(Q_L) + F(Q_R)] - (c_ij / 2) (Q_R - Q_L) (x) n_ij,

n_ij the unit vector from i to j. Equations (5) need only its contraction with
g = grad_i W_ij. With w = v - v0bar (docs/spec.md 3.2):

    F_ij . g = 1/2 sum_{L,R} [ rho (w . g) ; rho v (w . g) + p g ] - (c_ij/2) (Q_R - Q_L) (n . g)

Note the order in the momentum row: rho v (w . g), the tensor rho v (x) w contracted on its
second index. The transposed contraction rho w (v . g) is a different vector whenever
w is not parallel to v; it vanishes from Lagrangian (w ~ 0) and Eulerian (v (x) v symmetric) runs
alike, which is why the unit tests use a v0 that is neither 0 nor v.

F_ij = F_ji (swap L and R, n -> -n), so the pair's contributions to i and j in eq. (5) are equal
and opposite: mass and momentum are conserved to round-off.
"""

from __future__ import annotations

from numba import njit

SPEED_C0 = 0
SPEED_MAX = 1
SPEED_CODES = {"c0": SPEED_C0, "max": SPEED_MAX}


@njit(cache=True, inline="always")
def rusanov_dot(
    rho_L, mx_L, mz_L, rho_R, mx_R, mz_R, v0x, v0z, gx, gz, nx, nz, c0, rho0, speed, phi
):
    """(F_ij . g) for Q = (rho, rho u, rho w) left and right, p from eq. (7).

    ``phi`` scales the dissipation (1: the Rusanov flux of eq. 10; 0: the central flux).
    Returns the mass component and the two momentum components.
    """
    ux_L = mx_L / rho_L
    uz_L = mz_L / rho_L
    ux_R = mx_R / rho_R
    uz_R = mz_R / rho_R
    p_L = c0 * c0 * (rho_L - rho0)
    p_R = c0 * c0 * (rho_R - rho0)
    wg_L = (ux_L - v0x) * gx + (uz_L - v0z) * gz
    wg_R = (ux_R - v0x) * gx + (uz_R - v0z) * gz
    c = c0
    if speed == SPEED_MAX:
        a_L = abs((ux_L - v0x) * nx + (uz_L - v0z) * nz)
        a_R = abs((ux_R - v0x) * nx + (uz_R - v0z) * nz)
        c = max(a_L, a_R) + c0
    ng = nx * gx + nz * gz
    d = 0.5 * phi * c * ng
    f_rho = 0.5 * (rho_L * wg_L + rho_R * wg_R) - d * (rho_R - rho_L)
    f_mx = 0.5 * (mx_L * wg_L + p_L * gx + mx_R * wg_R + p_R * gx) - d * (mx_R - mx_L)
    f_mz = 0.5 * (mz_L * wg_L + p_L * gz + mz_R * wg_R + p_R * gz) - d * (mz_R - mz_L)
    return f_rho, f_mx, f_mz


@njit(cache=True, inline="always")
def rusanov_tensor(rho_L, mx_L, mz_L, rho_R, mx_R, mz_R, v0x, v0z, nx, nz, c0, rho0, speed, phi):
    """The Rusanov flux (10) itself, a 3 x 2 tensor: rows mass, x and z momentum; columns x, z.

    F_ij = 1/2 [F(Q_L) + F(Q_R)] - phi (c_ij / 2) (Q_R - Q_L) (x) n_ij, F_ab = rho v_a w_b +
    p delta_ab (rows 2-3), rho w_b (row 1), w = v - v0. Symmetric in (L, n) -> (R, -n).
    Returned row-major: (F_rho_x, F_rho_z, F_mx_x, F_mx_z, F_mz_x, F_mz_z).
    """
    ux_L = mx_L / rho_L
    uz_L = mz_L / rho_L
    ux_R = mx_R / rho_R
    uz_R = mz_R / rho_R
    p_L = c0 * c0 * (rho_L - rho0)
    p_R = c0 * c0 * (rho_R - rho0)
    wx_L = ux_L - v0x
    wz_L = uz_L - v0z
    wx_R = ux_R - v0x
    wz_R = uz_R - v0z
    c = c0
    if speed == SPEED_MAX:
        c = max(abs(wx_L * nx + wz_L * nz), abs(wx_R * nx + wz_R * nz)) + c0
    d = 0.5 * phi * c
    dr = d * (rho_R - rho_L)
    dx_ = d * (mx_R - mx_L)
    dz_ = d * (mz_R - mz_L)
    return (
        0.5 * (rho_L * wx_L + rho_R * wx_R) - dr * nx,
        0.5 * (rho_L * wz_L + rho_R * wz_R) - dr * nz,
        0.5 * (mx_L * wx_L + p_L + mx_R * wx_R + p_R) - dx_ * nx,
        0.5 * (mx_L * wz_L + mx_R * wz_R) - dx_ * nz,
        0.5 * (mz_L * wx_L + mz_R * wx_R) - dz_ * nx,
        0.5 * (mz_L * wz_L + p_L + mz_R * wz_R + p_R) - dz_ * nz,
    )


@njit(cache=True, inline="always")
def physical_tensor(rho, mx, mz, v0x, v0z, c0, rho0):
    """F(Q, v0) of eq. (9) as in :func:`rusanov_tensor` (no dissipation: one state)."""
    wx = mx / rho - v0x
    wz = mz / rho - v0z
    p = c0 * c0 * (rho - rho0)
    return rho * wx, rho * wz, mx * wx + p, mx * wz, mz * wx, mz * wz + p


@njit(cache=True)
def rusanov_dot_py(
    rho_L, mx_L, mz_L, rho_R, mx_R, mz_R, v0x, v0z, gx, gz, nx, nz, c0, rho0, speed, phi=1.0
):
    """Callable-from-Python wrapper of :func:`rusanov_dot` (for tests)."""
    return rusanov_dot(
        rho_L, mx_L, mz_L, rho_R, mx_R, mz_R, v0x, v0z, gx, gz, nx, nz, c0, rho0, speed, phi
    )


@njit(cache=True)
def rusanov_tensor_py(rho_L, mx_L, mz_L, rho_R, mx_R, mz_R, v0x, v0z, nx, nz, c0, rho0, speed, phi):
    """Callable-from-Python wrapper of :func:`rusanov_tensor` (for tests)."""
    return rusanov_tensor(
        rho_L, mx_L, mz_L, rho_R, mx_R, mz_R, v0x, v0z, nx, nz, c0, rho0, speed, phi
    )


def physical_flux_dot(rho, mx, mz, v0x, v0z, gx, gz, c0, rho0):
    """F(Q, v0) . g of eq. (9) written out independently (test oracle, plain Python)."""
    ux, uz = mx / rho, mz / rho
    p = c0 * c0 * (rho - rho0)
    wx, wz = ux - v0x, uz - v0z
    wg = wx * gx + wz * gz
    # row a of F . g: sum_b F_ab g_b with F_ab = rho v_a w_b + p delta_ab
    return (
        rho * wg,
        rho * ux * wx * gx + rho * ux * wz * gz + p * gx,
        rho * uz * wx * gx + rho * uz * wz * gz + p * gz,
    )


__all__ = [
    "SPEED_CODES",
    "physical_flux_dot",
    "physical_tensor",
    "rusanov_dot",
    "rusanov_dot_py",
    "rusanov_tensor",
    "rusanov_tensor_py",
]
