"""Riemann solvers (Rusanov, HLLC, low-dissipation): consistency, symmetry, the contraction against
an independent tensor form, and the HLLC and low-dissipation fluxes against their textbook
formulas."""

import numpy as np
import pytest

from engine.numerics.physics import LinearEOS
from engine.numerics.riemann import (
    HLLC,
    SPEED_C0,
    SPEED_MAX,
    LowDissipation,
    Rusanov,
    flux_dot_py,
    flux_tensor_py,
    physical_flux_dot,
)

C0, RHO0 = 1.0, 1.0
EOS = LinearEOS(C0, RHO0)
SOLVERS = {
    "rusanov-c0": Rusanov(SPEED_C0),
    "rusanov-max": Rusanov(SPEED_MAX),
    "hllc": HLLC(),
    "low-dissipation": LowDissipation(3.0, 0.0),
    "low-dissipation-floor": LowDissipation(3.0, 0.1),
}


def rusanov_dot_py(QL, QR, v0, g, n, speed, phi=1.0):
    return flux_dot_py(Rusanov(speed), EOS, QL, QR, v0, g, n, phi)


def tensor_flux_dot(rho, mx, mz, v0, g):
    """F . g with F = [rho w; rho v (x) w + p I] built as arrays (eq. 9), w = v - v0."""
    v = np.array([mx, mz]) / rho
    w = v - np.asarray(v0)
    p = C0**2 * (rho - RHO0)
    F_rho = rho * w
    F_mom = rho * np.outer(v, w) + p * np.eye(2)
    return np.concatenate([[F_rho @ g], F_mom @ g])


@pytest.mark.parametrize("name", list(SOLVERS))
def test_equal_states_give_the_physical_flux(name):
    Q = (1.003, 0.021, -0.017)
    v0 = (0.013, 0.004)
    g = np.array([-0.8, 0.35])
    n = -g / np.linalg.norm(g)
    got = flux_dot_py(SOLVERS[name], EOS, Q, Q, v0, tuple(g), tuple(n), 1.0)
    np.testing.assert_allclose(got, tensor_flux_dot(*Q, v0, g), rtol=1e-14, atol=1e-17)
    np.testing.assert_allclose(got, physical_flux_dot(Q, v0, g, C0, RHO0), rtol=1e-14)
    # and the tensor: F(Q) itself, whatever the normal
    t = np.array(flux_tensor_py(SOLVERS[name], EOS, Q, Q, v0, tuple(n), 1.0)).reshape(3, 2)
    np.testing.assert_allclose(t @ g, got, rtol=1e-14, atol=1e-17)


@pytest.mark.parametrize("name", list(SOLVERS))
def test_flux_is_symmetric(name):
    # F_ij = F_ji: swapping the states, n -> -n and g -> -g flips the sign of F . g (exactly
    # for Rusanov; to round-off for HLLC, whose fan is summed from the other side)
    QL = (1.004, 0.030, -0.012)
    QR = (0.998, -0.011, 0.025)
    v0 = (0.02, -0.01)
    g = np.array([0.3, -0.7])
    n = g / np.linalg.norm(g)
    s = SOLVERS[name]
    a = np.array(flux_dot_py(s, EOS, QL, QR, v0, tuple(g), tuple(n), 1.0))
    b = np.array(flux_dot_py(s, EOS, QR, QL, v0, tuple(-g), tuple(-n), 1.0))
    rtol = 1e-15 if name.startswith("rusanov") else 1e-13
    np.testing.assert_allclose(a, -b, rtol=rtol, atol=1e-18)


def _hllc_normal_flux(QL, QR, v0, n):
    """The barotropic HLLC normal flux of (rho, rho u_n, rho u_t), written from Toro (2009)
    10.6 and (2001) 10.4 with p = c0^2 (rho - rho0), independently of the engine (NumPy)."""
    n = np.asarray(n)
    t = np.array([-n[1], n[0]])
    out = []
    for Q in (QL, QR):
        rho = Q[0]
        v = np.array(Q[1:]) / rho
        q = (v - v0) @ n
        out.append((rho, v @ n, v @ t, q, C0**2 * (rho - RHO0)))
    (rL, unL, utL, qL, pL), (rR, unR, utR, qR, pR) = out
    sL, sR = min(qL - C0, qR - C0), max(qL + C0, qR + C0)
    FL = np.array([rL * qL, rL * unL * qL + pL, rL * utL * qL])
    FR = np.array([rR * qR, rR * unR * qR + pR, rR * utR * qR])
    if sL >= 0:
        return FL, FL, FR
    if sR <= 0:
        return FR, FL, FR
    UL, UR = np.array([rL, rL * unL]), np.array([rR, rR * unR])
    hll = (sR * FL[:2] - sL * FR[:2] + sL * sR * (UR - UL)) / (sR - sL)
    s_star = (pR - pL + rL * qL * (sL - qL) - rR * qR * (sR - qR)) / (
        rL * (sL - qL) - rR * (sR - qR)
    )
    return np.array([hll[0], hll[1], hll[0] * (utL if s_star >= 0 else utR)]), FL, FR


@pytest.mark.parametrize(
    ("QL", "QR", "v0"),
    [
        ((1.004, 0.030, -0.012), (0.998, -0.011, 0.025), (0.02, -0.01)),  # subsonic, in the fan
        ((1.2, 0.5, 0.3), (0.9, -0.2, 0.8), (0.0, 0.0)),  # a strong jump, contact to the left
        ((1.0, 2.5, 0.1), (1.05, 2.6, -0.3), (0.0, 0.0)),  # supersonic to the right: F_L
        ((1.0, 0.01, 0.5), (1.0, 0.01, -0.5), (0.0, 0.0)),  # a pure shear layer
    ],
)
def test_hllc_is_its_textbook_flux(QL, QR, v0):
    v0 = np.asarray(v0)
    n = np.array([0.6, 0.8])
    g = 1.7 * n  # along n: F . g = |g| F_n
    F, FL, FR = _hllc_normal_flux(QL, QR, v0, n)
    t = np.array([-n[1], n[0]])
    want = 1.7 * np.array([F[0], *(F[1] * n + F[2] * t)])
    got = np.array(flux_dot_py(HLLC(), EOS, QL, QR, tuple(v0), tuple(g), tuple(n), 1.0))
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)
    # phi scales the dissipation alone: phi = 0 is the central flux of both solvers
    c = np.array(flux_dot_py(HLLC(), EOS, QL, QR, tuple(v0), tuple(g), tuple(n), 0.0))
    r = np.array(flux_dot_py(Rusanov(0), EOS, QL, QR, tuple(v0), tuple(g), tuple(n), 0.0))
    np.testing.assert_allclose(c, r, rtol=1e-14, atol=1e-16)


def test_hllc_dissipates_shear_less_than_rusanov():
    # the same normal state on both sides, opposite tangential velocities: Rusanov dissipates
    # the tangential momentum jump at the sound speed, HLLC at the contact speed (0 here: no
    # normal motion), so its tangential flux is the central one
    n = (1.0, 0.0)
    QL, QR = (1.0, 0.0, 0.1), (1.0, 0.0, -0.1)
    g = (2.0, 0.0)
    h = np.array(flux_dot_py(HLLC(), EOS, QL, QR, (0.0, 0.0), g, n, 1.0))
    r = np.array(flux_dot_py(Rusanov(SPEED_C0), EOS, QL, QR, (0.0, 0.0), g, n, 1.0))
    c = np.array(flux_dot_py(HLLC(), EOS, QL, QR, (0.0, 0.0), g, n, 0.0))
    assert h[2] == pytest.approx(c[2], abs=1e-15)  # no shear dissipation
    assert abs(r[2] - c[2]) == pytest.approx(0.5 * C0 * 0.2 * 2.0, rel=1e-14)  # Rusanov's


def test_contraction_by_hand_with_general_transport_velocity():
    # v0 neither 0 nor v, and w not parallel to v: the transposed contraction rho w (v . g)
    # differs from the right one rho v (w . g), so this test would catch it.
    rho_L, v_L = 1.01, np.array([0.05, 0.02])
    rho_R, v_R = 0.99, np.array([-0.03, 0.04])
    v0 = np.array([0.01, -0.03])
    g = np.array([0.6, 0.8]) * -2.5  # along -n: W' < 0
    n = np.array([0.6, 0.8])
    QL = (rho_L, *(rho_L * v_L))
    QR = (rho_R, *(rho_R * v_R))
    got = np.array(rusanov_dot_py(QL, QR, tuple(v0), tuple(g), tuple(n), SPEED_C0))
    # by hand: central part, then upwinding -(c0/2)(Q_R - Q_L)(n . g)
    central = 0.5 * (tensor_flux_dot(*QL, v0, g) + tensor_flux_dot(*QR, v0, g))
    upwind = -(C0 / 2) * (np.array(QR) - np.array(QL)) * (n @ g)
    np.testing.assert_allclose(got, central + upwind, rtol=1e-14, atol=1e-17)
    # the numbers, for a reader checking the formula on paper: mass row
    wL, wR = v_L - v0, v_R - v0
    mass = 0.5 * (rho_L * wL @ g + rho_R * wR @ g) - 0.5 * (rho_R - rho_L) * (n @ g)
    assert got[0] == pytest.approx(mass, rel=1e-14)
    transposed = 0.5 * sum(r * w * (v @ g) for r, v, w in ((rho_L, v_L, wL), (rho_R, v_R, wR)))
    right = 0.5 * sum(r * v * (w @ g) for r, v, w in ((rho_L, v_L, wL), (rho_R, v_R, wR)))
    assert np.abs(transposed - right).max() > 1e-4  # the test can tell the two apart


def _zhang_flux_dot(QL, QR, v0, g, n, eta, floor):
    """F . g of Zhang, Hu and Adams's (2017) linearised solver in the ALE flux form, written from
    their star state independently of the engine: the central flux plus the mass flux of the
    acoustic star velocity, the momentum it carries, and p* - pbar along n."""
    n, g = np.asarray(n), np.asarray(g)
    (rL, *mL), (rR, *mR) = QL, QR
    vL, vR = np.array(mL) / rL, np.array(mR) / rR
    pL, pR = C0**2 * (rL - RHO0), C0**2 * (rR - RHO0)
    UL, UR = vL @ n, vR @ n
    rho, c = 0.5 * (rL + rR), C0
    u_star_minus_bar = (pL - pR) / (2 * rho * c)
    beta = min(max(eta * max(UL - UR, 0.0), floor * c), c)
    p_star_minus_bar = 0.5 * beta * rho * (UL - UR)
    central = 0.5 * (tensor_flux_dot(*QL, v0, g) + tensor_flux_dot(*QR, v0, g))
    m_diss = rho * u_star_minus_bar
    D = np.concatenate([[m_diss], 0.5 * (vL + vR) * m_diss + p_star_minus_bar * n])
    return central + D * (n @ g)


@pytest.mark.parametrize(
    ("QL", "QR", "eta", "floor"),
    [
        ((1.004, 0.030, -0.012), (0.998, -0.011, 0.025), 3.0, 0.0),  # compressing: eta jump
        ((1.004, -0.030, -0.012), (0.998, 0.031, 0.025), 3.0, 0.0),  # expanding: beta = 0
        ((1.2, 0.9, 0.3), (0.9, -0.8, 0.8), 3.0, 0.0),  # a strong compression: beta = c
        ((1.01, 0.2, 0.0), (1.0, -0.1, 0.0), 0.5, 0.0),  # another eta
        ((1.004, -0.030, -0.012), (0.998, 0.031, 0.025), 3.0, 0.05),  # expanding: the floor
        ((1.004, 0.030, -0.012), (0.998, -0.011, 0.025), 3.0, 0.2),  # the floor above eta jump
    ],
)
def test_low_dissipation_is_its_textbook_flux(QL, QR, eta, floor):
    n = np.array([0.6, 0.8])
    g = -2.3 * n
    v0 = (0.013, -0.02)
    want = _zhang_flux_dot(QL, QR, v0, g, n, eta, floor)
    got = flux_dot_py(LowDissipation(eta, floor), EOS, QL, QR, v0, tuple(g), tuple(n), 1.0)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-16)
    t = np.array(flux_tensor_py(LowDissipation(eta, floor), EOS, QL, QR, v0, tuple(n), 1.0))
    np.testing.assert_allclose(t.reshape(3, 2) @ g, want, rtol=1e-13, atol=1e-16)


def test_low_dissipation_against_rusanov():
    # With a linear EOS its mass dissipation is Rusanov's at c0; saturated (beta = c) its normal
    # velocity dissipation is Rusanov's too, so the two differ by Rusanov's tangential velocity
    # dissipation alone, rhobar (c / 2)(v_L - v_R) . t along t.
    n = np.array([0.6, 0.8])
    t = np.array([-0.8, 0.6])
    g = 1.5 * n
    QL, QR = (1.02, 0.9, 0.7), (0.99, -0.5, -0.9)  # U_L - U_R = 2.1: saturated at eta 3
    low = np.array(
        flux_dot_py(LowDissipation(3.0, 0.0), EOS, QL, QR, (0, 0), tuple(g), tuple(n), 1)
    )
    rus = np.array(flux_dot_py(Rusanov(SPEED_C0), EOS, QL, QR, (0, 0), tuple(g), tuple(n), 1))
    assert low[0] == pytest.approx(rus[0], rel=1e-14)
    vL, vR = np.array(QL[1:]) / QL[0], np.array(QR[1:]) / QR[0]
    shear = 0.5 * (QL[0] + QR[0]) * 0.5 * C0 * ((vL - vR) @ t) * t * (n @ g)
    np.testing.assert_allclose(rus[1:] - low[1:], shear, rtol=1e-13)
    # a pure shear layer and an expansion: no velocity dissipation at all, only the mass's
    for QL, QR in [((1.0, 0.0, 0.1), (1.0, 0.0, -0.1)), ((1.0, -0.1, 0.0), (1.0, 0.1, 0.0))]:
        n1, g1 = (1.0, 0.0), (2.0, 0.0)
        low = flux_dot_py(LowDissipation(3.0, 0.0), EOS, QL, QR, (0.0, 0.0), g1, n1, 1.0)
        cen = flux_dot_py(LowDissipation(3.0, 0.0), EOS, QL, QR, (0.0, 0.0), g1, n1, 0.0)
        np.testing.assert_allclose(low, cen, rtol=0, atol=1e-16)


def test_low_dissipation_is_galilean_invariant():
    # every velocity and the transport velocity shifted by V: the mass flux is the same and the
    # momentum flux shifts by V times it (the momentum the diffusing mass carries)
    QL, QR = (1.004, 0.030, -0.012), (0.998, -0.011, 0.025)
    V = np.array([0.37, -0.21])
    n = np.array([0.6, 0.8])
    g = 0.9 * n + np.array([0.1, -0.05])
    v0 = np.array([0.01, 0.02])

    def shifted(Q):
        return (Q[0], *(Q[0] * (np.array(Q[1:]) / Q[0] + V)))

    s = LowDissipation(3.0, 0.0)
    a = np.array(flux_dot_py(s, EOS, QL, QR, tuple(v0), tuple(g), tuple(n), 1.0))
    b = np.array(
        flux_dot_py(s, EOS, shifted(QL), shifted(QR), tuple(v0 + V), tuple(g), tuple(n), 1.0)
    )
    assert b[0] == pytest.approx(a[0], rel=1e-12)
    np.testing.assert_allclose(b[1:], a[1:] + V * a[0], rtol=1e-12, atol=1e-15)
