"""The exact linearised 2-D acoustic pulse: quadrature, invariants, asymptotics and the PDE itself.

Dimensional, non-unit parameters throughout (a weakly compressible setting, eps / (rho0 c0^2) =
2.8e-4), so that a misplaced factor of s, c0 or rho0 cannot hide behind a value of 1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, special
from scipy.optimize import minimize_scalar

from engine.problems import acoustic_exact as ae

EPS, S, C0, RHO0 = 250.0, 0.02, 30.0, 1000.0


def p(r, t):
    return ae.pressure(r, t, EPS, S, C0)


def v(r, t):
    return ae.radial_velocity(r, t, EPS, S, C0, RHO0)


def time_of(tau: float) -> float:
    """t such that c0 t = tau s."""
    return tau * S / C0


# --- 1. the quadrature at t = 0 ------------------------------------------------------------------


def test_quadrature_at_t0_is_the_initial_gaussian():
    rho = np.linspace(0.0, 40.0, 4001)
    # The internal routine, which has no t = 0 shortcut. Tolerance 1e-12 (eps = 1 here): the rule
    # truncates at exp(-13^2/4) = 4.5e-19 and resolves the oscillation to rounding (~1e-15,
    # measured 1e-15); 1e-12 is the accuracy the module promises.
    err = ae._hankel_integral(rho, 0.0, 0) - np.exp(-(rho**2))
    assert np.max(np.abs(err)) < 1e-12
    assert np.all(ae._hankel_integral(rho, 0.0, 1) == 0.0)  # sin(0) = 0 exactly
    # The public functions return the closed form exactly at t = 0.
    r = S * rho
    assert np.array_equal(p(r, 0.0), EPS * np.exp(-((r / S) ** 2)))
    assert np.array_equal(v(r, 0.0), np.zeros_like(r))
    # and the quadrature continues it: at t = 1e-9 s/c0 p moves by O(t^2), far below 1e-12 eps.
    assert np.max(np.abs(p(r, time_of(1e-9)) - p(r, 0.0))) < 1e-12 * EPS


def test_quadrature_matches_adaptive_quadrature():
    """An independent evaluation: SciPy's adaptive QUADPACK on unit sub-intervals of q."""

    def reference(rho: float, tau: float, order: int) -> float:
        trig, bessel = (math.cos, special.j0) if order == 0 else (math.sin, special.j1)

        def f(q):
            return math.exp(-q * q / 4) * trig(q * tau) * bessel(q * rho) * q

        # Quarter-unit sub-intervals of q (<= 12 rad of phase at rho + tau = 47), each to 1e-15
        # absolute: the sum is good to < 6e-14.
        edges = np.linspace(0.0, 14.0, 57)
        return 0.5 * sum(
            integrate.quad(f, a, b, epsabs=1e-15, epsrel=1e-13, limit=200)[0]
            for a, b in zip(edges[:-1], edges[1:], strict=True)
        )

    points = [(0.0, 0.5), (0.3, 0.0), (1.0, 1.0), (4.7, 9.1), (19.6, 20.0), (25.0, 15.0)]
    points += [(39.2, 0.8), (20.0, 26.0), (40.0, 5.0)]  # rho + tau up to 45
    for rho, tau in points:
        for order in (0, 1):
            got = ae._hankel_integral(np.array([rho]), tau, order)[0]
            # 1e-12 of eps, the promised accuracy; measured differences <= 7e-16 (and <= 3.3e-16
            # against 30-digit mpmath at 40 random points with rho + tau <= 47).
            assert abs(got - reference(rho, tau, order)) < 1e-12, (rho, tau, order)


def test_rule_is_converged_and_vectorised(monkeypatch):
    rho = np.linspace(0.0, 45.0, 1803)[::-1].reshape(3, 601)  # unsorted, 2-D
    tau = 17.3
    base = [ae._hankel_integral(rho, tau, k) for k in (0, 1)]
    assert base[0].shape == rho.shape
    # Point by point (each its own rule and chunk) gives the same values.
    single = [np.array([ae._hankel_integral(x, tau, k) for x in rho.ravel()]) for k in (0, 1)]
    for k in (0, 1):
        assert np.max(np.abs(single[k].reshape(rho.shape) - base[k])) < 1e-15
    # Tiny chunks and a rule 2.3 times finer (48 nodes, 36 rad per panel) change nothing beyond
    # rounding (~1e-15 of eps; the integrand is O(1)).
    monkeypatch.setattr(ae, "CHUNK_ELEMENTS", 1000)
    monkeypatch.setattr(ae, "NODES_PER_PANEL", 48)
    monkeypatch.setattr(ae, "PHASE_PER_PANEL", 36.0)
    ae._q_rule.cache_clear()
    try:
        for k in (0, 1):
            assert np.max(np.abs(ae._hankel_integral(rho, tau, k) - base[k])) < 1e-14
    finally:
        monkeypatch.undo()
        ae._q_rule.cache_clear()
    assert np.shape(p(0.1, time_of(2.0))) == ()
    assert v(np.zeros((2, 0)), time_of(1.0)).shape == (2, 0)


def test_symmetries_and_input_checks():
    r = S * np.linspace(0.0, 30.0, 301)
    t = time_of(12.5)
    # The linear equations are time-reversible from a state at rest: p even, v_r odd in t.
    assert np.array_equal(p(r, -t), p(r, t))
    assert np.array_equal(v(r, -t), -v(r, t))
    assert v(0.0, t) == 0.0  # J1(0) = 0
    with pytest.raises(ValueError):
        p(-S, t)
    with pytest.raises(ValueError):
        p(np.nan, t)
    with pytest.raises(ValueError):
        ae.radial_velocity(S, t, EPS, S, C0, 0.0)
    with pytest.raises(ValueError):
        ae._hankel_integral(1.0, 1.0, 2)


# --- 2. energy ------------------------------------------------------------------------------------


def test_initial_energy_closed_form():
    # pi eps^2 s^2 / (4 rho0 c0^2), against direct adaptive integration of p0^2/(2 rho0 c0^2).
    direct = integrate.quad(
        lambda r: (EPS * math.exp(-((r / S) ** 2))) ** 2 / (2 * RHO0 * C0**2) * 2 * math.pi * r,
        0.0,
        20 * S,
        epsabs=0.0,
        epsrel=1e-13,
    )[0]
    e0 = ae.initial_energy(EPS, S, C0, RHO0)
    assert e0 == pytest.approx(math.pi * EPS**2 * S**2 / (4 * RHO0 * C0**2), rel=1e-15)
    assert direct == pytest.approx(e0, rel=1e-12)
    assert ae.energy(0.0, EPS, S, C0, RHO0, 10 * S) == pytest.approx(e0, rel=1e-13)


@pytest.mark.parametrize("tau", [0.5, 3.0, 12.0, 30.0])
def test_energy_is_conserved(tau):
    t = time_of(tau)
    e0 = ae.initial_energy(EPS, S, C0, RHO0)
    # rmax = c0 t + 10 s holds the whole pulse: beyond the front the energy density falls like
    # exp(-2 (r - c0 t)^2 / s^2), so the energy left outside is ~exp(-200). Tolerance 1e-9
    # relative: p and v_r are accurate to ~1e-15 of their scales and the r-quadrature is
    # converged, so E(t) / E0 - 1 is rounding (measured < 2e-15); 1e-9 is the brief's target.
    assert ae.energy(t, EPS, S, C0, RHO0, C0 * t + 10 * S) == pytest.approx(e0, rel=1e-9)
    # The pulse really moved: the disc r <= c0 t / 2 has lost nearly all of it (the 2-D wake
    # behind the front holds there a fraction ~0.2 (s / c0 t)^2: measured 1.6e-3 at c0 t = 12 s,
    # 2.5e-4 at 30 s).
    if tau >= 12:
        assert ae.energy(t, EPS, S, C0, RHO0, 0.5 * C0 * t) < 0.01 * e0


# --- 3. and 5. the far field --------------------------------------------------------------------


def peak(tau: float) -> tuple[float, float]:
    """(r_peak, max_r p) at c0 t = tau s: a grid of s/100 around the front, then Brent's method."""
    t = time_of(tau)
    r = C0 * t + S * np.linspace(-3.0, 3.0, 601)
    i = int(np.argmax(p(r, t)))
    assert 0 < i < r.size - 1
    res = minimize_scalar(
        lambda x: -float(p(x, t)),
        bounds=(r[i - 1], r[i + 1]),
        method="bounded",
        options={"xatol": 1e-9 * S},
    )
    return float(res.x), -float(res.fun)


@pytest.fixture(scope="module")
def peaks() -> dict[float, tuple[float, float]]:
    return {tau: peak(tau) for tau in (10.0, 20.0, 40.0)}


def test_far_field_amplitude_decays_like_inverse_sqrt_r(peaks):
    (r10, a10), (r20, a20), (r40, a40) = peaks[10.0], peaks[20.0], peaks[40.0]
    slope = math.log(a40 / a10) / math.log(r40 / r10)
    # Stationary phase (J0(x) ~ sqrt(2 / (pi x)) [cos(x - pi/4) + sin(x - pi/4) / (8 x)]): the
    # peak is A = C r^(-1/2) (1 + a s / r + ...), a of order 1/8 (measured a = -0.094). Between
    # r = 10 s and 40 s that tilts the log-log slope by a (1/10 - 1/40) / ln 4 = 0.054 a, i.e.
    # -0.4948 is expected; 0.02 allows |a| < 0.37 and still tells 2-D (-1/2) from 3-D (-1)
    # and from 1-D (0) spreading.
    assert abs(slope + 0.5) < 0.02
    # and A sqrt(r) settles to a constant: the change halves from each doubling of r to the next.
    c = [a * math.sqrt(r) for r, a in ((r10, a10), (r20, a20), (r40, a40))]
    assert abs(c[2] - c[1]) < 0.6 * abs(c[1] - c[0])
    assert c[2] / c[0] == pytest.approx(1.0, abs=0.02)


def test_front_travels_at_c0(peaks):
    for tau, (r_peak, _) in peaks.items():
        # The peak trails a fixed profile F(r - c0 t) / sqrt(r): r_peak = c0 t + xi s + O(s^2/r)
        # with xi = 0.39 (measured 0.378 s at c0 t = 10 s, 0.386 s at 40 s), so
        # |r_peak / (c0 t) - 1| ~ 0.4 s / (c0 t): asserted below 1 s / (c0 t).
        c0t = tau * S
        assert abs(r_peak / c0t - 1.0) < S / c0t, tau
    # The speed of the peak: the O(s^2/r) drift of the offset (0.11 s^2 / r, measured) gives
    # 0.11 s^2 / (c0 t1 c0 t2) = 1.4e-4 between c0 t = 20 s and 40 s; asserted below 1e-3.
    (r20, _), (r40, _) = peaks[20.0], peaks[40.0]
    speed = (r40 - r20) / (time_of(40.0) - time_of(20.0))
    assert speed / C0 == pytest.approx(1.0, abs=1e-3)


# --- 4. the PDE by finite differences ----------------------------------------------------------


def d4(f, x: float, h: float) -> float:
    """Fourth-order central difference."""
    return float((f(x - 2 * h) - 8 * f(x - h) + 8 * f(x + h) - f(x + 2 * h)) / (12 * h))


# (r / s, c0 t / s): near the centre, on the front at small and large times, and in the wake.
FD_POINTS = [(0.7, 0.4), (1.5, 2.0), (6.3, 5.9), (20.4, 20.0), (15.0, 25.0)]


@pytest.mark.parametrize("rho,tau", FD_POINTS)
def test_linearised_equations_by_finite_differences(rho, tau):
    r, t = rho * S, time_of(tau)
    hr, ht = 0.01 * S, time_of(0.01)
    dp_dt = d4(lambda tt: p(r, tt), t, ht)
    div_v = d4(lambda rr: rr * v(rr, t), r, hr) / r
    dv_dt = d4(lambda tt: v(r, tt), t, ht)
    dp_dr = d4(lambda rr: p(rr, t), r, hr)
    # Residuals in the natural scales eps c0 / s and eps / s. Truncation of the 4th-order
    # difference is h^4 f^(5) / 30 with |f^(5)| <= 1/2 Int exp(-q^2/4) q^6 dq = 106 in these
    # units (from the Hankel form, |cos|, |J| <= 1), i.e. <= 3.5e-8 per derivative at h = 0.01 s;
    # rounding adds ~1e-15 / h = 1e-13. Tolerance 2e-7 covers both terms of each equation with
    # margin (measured <= 1e-8, falling 16-fold per halving of h).
    assert abs(dp_dt + RHO0 * C0**2 * div_v) < 2e-7 * EPS * C0 / S
    assert abs(RHO0 * dv_dt + dp_dr) < 2e-7 * EPS / S
    # Not vacuous: the terms themselves are >= 2e-4 in those scales (2e-4 in the wake at
    # (15 s, 25 s/c0), O(0.1) near the front).
    assert abs(dp_dt) > 1e-4 * EPS * C0 / S and abs(dp_dr) > 1e-4 * EPS / S
