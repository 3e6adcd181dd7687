"""Rusanov flux: consistency, symmetry, and the contraction against an independent tensor form."""

import numpy as np
import pytest

from engine.numerics.riemann import SPEED_C0, SPEED_MAX, physical_flux_dot, rusanov_dot_py

C0, RHO0 = 1.0, 1.0


def tensor_flux_dot(rho, mx, mz, v0, g):
    """F . g with F = [rho w; rho v (x) w + p I] built as arrays (eq. 9), w = v - v0."""
    v = np.array([mx, mz]) / rho
    w = v - np.asarray(v0)
    p = C0**2 * (rho - RHO0)
    F_rho = rho * w
    F_mom = rho * np.outer(v, w) + p * np.eye(2)
    return np.concatenate([[F_rho @ g], F_mom @ g])


@pytest.mark.parametrize("speed", [SPEED_C0, SPEED_MAX])
def test_equal_states_give_the_physical_flux(speed):
    Q = (1.003, 0.021, -0.017)
    v0 = (0.013, 0.004)
    g = np.array([-0.8, 0.35])
    n = -g / np.linalg.norm(g)
    got = rusanov_dot_py(*Q, *Q, *v0, *g, *n, C0, RHO0, speed, 1.0)
    np.testing.assert_allclose(got, tensor_flux_dot(*Q, v0, g), rtol=1e-14, atol=1e-17)
    np.testing.assert_allclose(got, physical_flux_dot(*Q, *v0, *g, C0, RHO0), rtol=1e-14)


@pytest.mark.parametrize("speed", [SPEED_C0, SPEED_MAX])
def test_flux_is_symmetric(speed):
    # F_ij = F_ji: swapping the states, n -> -n and g -> -g flips the sign of F . g exactly
    QL = (1.004, 0.030, -0.012)
    QR = (0.998, -0.011, 0.025)
    v0 = (0.02, -0.01)
    g = np.array([0.3, -0.7])
    n = g / np.linalg.norm(g)
    a = np.array(rusanov_dot_py(*QL, *QR, *v0, *g, *n, C0, RHO0, speed))
    b = np.array(rusanov_dot_py(*QR, *QL, *v0, *(-g), *(-n), C0, RHO0, speed))
    np.testing.assert_allclose(a, -b, rtol=1e-15, atol=1e-18)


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
    got = np.array(rusanov_dot_py(*QL, *QR, *v0, *g, *n, C0, RHO0, SPEED_C0))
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
