"""The acoustic pulse (docs/spec.md 7.1): set-up, ordering of the schemes' dissipation, order.

Measured at t_hat = c0 t / s = 4 (the default outputs), s = 0.1, L = 1:

| L/dx | WENO Euler. p error | amplitude ratio WENO / MUSCL / constant |
|---|---|---|
| 20 | 0.0274 | 0.457 / 0.324 / 0.165 |
| 40 | 0.0133 | 0.739 / 0.560 / 0.266 |
| 80 | 0.00374 | 0.928 / 0.792 / 0.404 |
"""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.numerics.norms import observed_order
from engine.problems import acoustic_pulse as ap


def pulse(**kw):
    return engine.load_case({"problem": "acoustic_pulse", **kw})


def run(**kw):
    return engine.run(pulse(**kw)).summary


def test_initial_state_is_the_exact_one_and_outputs_are_bounded():
    r = engine.run(pulse(resolution=16, outputs=[0.0]))
    s = r.summary
    assert s["p_l2_rms"] < 1e-9 and s["v_l2_rms"] == 0.0  # rho - rho0 loses ~1e-10 of p
    assert s["amplitude_ratio"] == pytest.approx(1.0, abs=1e-9)
    assert s["peak_radius"] == 0.0 and s["peak_shift"] == 0.0
    f = r.snapshots[0].fields
    k = np.argmin(np.hypot(f["x"], f["z"]))
    assert f["x"][k] == 0.0 and f["z"][k] == 0.0 and f["p_hat"][k] == pytest.approx(1.0)
    # the front must stay away from the periodic images: c0 t + 4 s <= L
    with pytest.raises(engine.CaseError, match=r"outputs\[0\]: must be in \[0, 6\]"):
        pulse(resolution=16, outputs=[6.5])
    with pytest.raises(engine.CaseError, match="width"):
        pulse(resolution=16, width=0.3)


def test_mass_and_momentum_conserved_to_round_off_in_the_periodic_box():
    for spec in (dict(reconstruction="weno"), dict(reconstruction="muscl"), dict(scheme="sph")):
        r = engine.run(pulse(resolution=16, outputs=[0.0, 2.0], **spec))
        a, b = (s.observables for s in r.snapshots)
        assert r.snapshots[-1].step >= 9  # 2 s / c0 in steps of 0.2 h / c0
        # 1024 particles, ~40 neighbours, 9 steps: round-off ~1e-16 per operation
        assert abs(b["mass"] - a["mass"]) <= 1e-13 * a["mass"], spec
        for k in ("momentum_x", "momentum_z"):
            assert abs(b[k] - a[k]) <= 1e-13 * a["mass"], (spec, k)


def test_weno_dissipates_less_than_muscl_less_than_constant():
    # amplitude errors at L/dx = 40 measured 0.26 (WENO), 0.44 (MUSCL), 0.73 (constant)
    amp = {
        rec: 1.0 - run(resolution=40, reconstruction=rec, transport="eulerian")["amplitude_ratio"]
        for rec in ("weno", "muscl", "constant")
    }
    assert 0 < amp["weno"] < amp["muscl"] < amp["constant"], amp


def test_weno_eulerian_converges():
    # 40 -> 80 is 4 -> 8 particles per pulse width, not yet asymptotic: measured 1.83 (MUSCL
    # 1.31, constant 0.33). A floor of 1.5 says "clearly above first order and above MUSCL"
    # without claiming the asymptotic order, which docs/results.md measures up to L/dx = 160.
    e40, e80 = (run(resolution=n, transport="eulerian")["p_l2_rms"] for n in (40, 80))
    p = observed_order(e40, e80, 2.0, 1.0)
    assert p > 1.5, (e40, e80, p)


def test_the_amplitude_is_small_enough_to_be_linear():
    # halving the amplitude must leave the relative error unchanged (measured -2.9e-5 at
    # L/dx = 40; docs/results.md at the finest resolution): the nonlinear terms are negligible
    a = run(resolution=40, transport="eulerian")["p_l2_rms"]
    b = run(resolution=40, transport="eulerian", amplitude=5e-7)["p_l2_rms"]
    assert abs(b / a - 1.0) < 1e-2, (a, b)


def test_peak_estimator_on_a_known_profile():
    r = np.linspace(0.0, 1.0, 2001)
    p = 0.7 - 3.0 * (r - 0.4123) ** 2
    amp, rad = ap.peak(r, p, 0.05, 0.4, 0.1)
    assert amp == pytest.approx(0.7, abs=1e-12) and rad == pytest.approx(0.4123, abs=1e-12)
    # a larger spike outside the window is not the ring
    p[0] = 5.0
    assert ap.peak(r, p, 0.05, 0.4, 0.1)[1] == pytest.approx(0.4123, abs=1e-12)
