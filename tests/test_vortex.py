"""The 2-D vortex: transport, ordering of the schemes, convergence, control of a run."""

import numba
import numpy as np
import pytest

import engine
from engine.integrator import BlowUp
from engine.numerics.norms import observed_order
from engine.problems.vortex import count_lattice, lattice, rotate, time_scale


def vortex(**kw):
    return engine.load_case({"problem": "vortex", **kw})


def p_err(**kw):
    return engine.run(vortex(**kw)).summary["p_l2_rms"]


def test_lattice_membership_in_integers():
    I, K, nf = lattice(39, 8)
    r2 = I * I + K * K
    assert nf == count_lattice(39)
    assert np.all(r2[:nf] <= 39**2) and np.all(r2[nf:] > 39**2) and np.all(r2[nf:] <= 47**2)
    assert (
        count_lattice(20) == 1257 and count_lattice(40) == 5025
    )  # docs/architecture.md's size table


def test_eulerian_positions_and_volumes_stay_fixed():
    case = vortex(resolution=10, transport="eulerian", outputs=[0.0, 0.1])
    r = engine.run(case)
    first, last = r.snapshots
    assert last.step >= 5
    for k in ("x", "z", "V"):
        assert np.array_equal(first.fields[k], last.fields[k]), k
    assert np.all(last.fields["V"] == case.dx**2)
    assert not np.array_equal(first.fields["rho"], last.fields["rho"])


def test_outputs_are_hit_exactly_and_lagrangian_particles_move():
    case = vortex(resolution=10, outputs=[0.05, 0.1])
    r = engine.run(case)
    ts = time_scale(case)
    assert [s.time for s in r.snapshots] == [0.05 * ts, 0.1 * ts]
    f = r.snapshots[-1].fields
    nf = r.summary["particles_fluid"]
    I, K, _ = lattice(10, 8)
    assert np.abs(f["x"][:nf] - I[:nf] * case.dx).max() > 1e-6
    # dummies sit exactly on their rotated circles
    rr = np.hypot(f["x"][nf:], f["z"][nf:])
    np.testing.assert_allclose(rr, np.hypot(I[nf:], K[nf:]) * case.dx, rtol=1e-13)
    # ... and at the output time, not at the last stage's (t + dt/2)
    x0, z0 = I[nf:] * case.dx, K[nf:] * case.dx
    xt, zt = rotate(x0, z0, r.snapshots[-1].time, case)
    np.testing.assert_allclose(f["x"][nf:], xt, rtol=0, atol=1e-15)
    np.testing.assert_allclose(f["z"][nf:], zt, rtol=0, atol=1e-15)


def test_schemes_ordered_constant_muscl_weno():
    # at R/dx = 20 and t_hat = 0.37 (measured 0.186 > 0.124 > 0.076)
    e = {rec: p_err(resolution=20, reconstruction=rec) for rec in ("constant", "muscl", "weno")}
    assert e["constant"] > e["muscl"] > e["weno"], e


def test_eulerian_weno_converges_faster_than_lagrangian():
    # Default-suite check of the Fig. 5 finding at small sizes (the slow test below does the
    # finest pair). Measured 20 -> 40: Eulerian 1.54, Lagrangian 1.40. The Eulerian order keeps
    # rising with resolution (not asymptotic here), hence the low floor of 1.5.
    p = {}
    for tr in ("eulerian", "lagrangian"):
        e20, e40 = (p_err(resolution=n, transport=tr) for n in (20, 40))
        p[tr] = observed_order(e20, e40, 1 / 20, 1 / 40)
    assert p["eulerian"] >= 1.5 and p["eulerian"] > p["lagrangian"], p


def test_standard_sph_error_falls_with_resolution():
    e = [p_err(resolution=n, scheme="sph") for n in (16, 32)]
    assert e[1] < 0.5 * e[0], e


def test_run_asked_to_stop_stops_within_one_step():
    calls = []

    def progress(p: engine.Progress):
        calls.append(p.step)
        return p.step >= 3

    with pytest.raises(engine.RunCancelled, match="step 3"):
        engine.run(vortex(resolution=10, outputs=[1.0]), progress)
    assert calls == [1, 2, 3]


def test_blow_up_names_step_and_time():
    s = engine.simulation(vortex(resolution=10))
    s.step(1.0)
    s.scheme.m[5] = np.nan
    with pytest.raises(BlowUp, match=r"predictor of step 2 from t = "):
        s.step(1.0)
    s = engine.simulation(vortex(resolution=10))
    s.step(1.0)
    s.scheme.Px[3] = 1e3  # an exploding velocity, detected after the step that carries it
    with pytest.raises(BlowUp, match=r"step 2"):
        s.step(1.0)


def test_progress_reports_fraction_and_time():
    seen = []
    engine.run(vortex(resolution=8, outputs=[0.05]), lambda p: seen.append(p) and None)
    assert seen and seen[-1].fraction == pytest.approx(1.0)
    assert all(0 < p.fraction <= 1 for p in seen)
    assert "t_hat" in seen[-1].message


@pytest.mark.parametrize(
    "spec",
    [
        dict(reconstruction="weno"),
        dict(scheme="sph"),
        dict(reconstruction="muscl", transport="eulerian"),
        dict(reconstruction="weno", integrator="pec"),
        dict(scheme="sph", integrator="pec"),
    ],
)
def test_one_and_two_threads_identical(spec):
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 Numba threads")
    case = vortex(resolution=10, outputs=[0.03], **spec)
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        a = engine.run(case).snapshots[-1].fields
        numba.set_num_threads(2)
        b = engine.run(case).snapshots[-1].fields
    finally:
        numba.set_num_threads(old)
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def test_diagnostics_at_t0_are_exact():
    r = engine.run(vortex(resolution=12, outputs=[0.0]))
    s = r.summary
    assert s["p_l2_rms"] == 0.0 and s["v_l2_rms"] < 1e-15
    assert s["dvol_maxabs"] == 0.0
    # partition of unity on the undisturbed lattice: grad C vanishes by symmetry
    assert s["gradc_max"] < 1e-12
    assert s["p_l2_integral"] == 0.0


@pytest.mark.slow
def test_eulerian_weno_order_at_fine_resolutions():
    # docs/spec.md 4: between the two finest resolutions, both at R/dx >= 80: >= 2.2 (paper ~2.7)
    e80, e160 = (p_err(resolution=n, transport="eulerian") for n in (80, 160))
    p = observed_order(e80, e160, 1 / 80, 1 / 160)
    assert p >= 2.2, (e80, e160, p)


def test_study_and_reconstruction_honour_a_stop_request():
    study = engine.load_case(
        {"problem": "study", "base": {"problem": "reconstruction"}, "values": [16, 24, 32]}
    )
    seen = []

    def stop_after_first_run(p: engine.Progress):
        seen.append(p.message)
        return len(seen) >= 3  # start of run 1, end of run 1, start of run 2

    with pytest.raises(engine.RunCancelled, match="before run 2/3"):
        engine.run(study, stop_after_first_run)
    with pytest.raises(engine.RunCancelled):
        engine.run(engine.load_case({"problem": "reconstruction", "n": 16}), lambda p: True)


def test_shifting_moves_particles_off_their_lagrangian_paths():
    # ALE shifting (docs/spec.md 5): v0 = v - A h |v| grad C. A = 0 is exactly Lagrangian; a large A
    # moves the particles away from the Lagrangian trajectories and evens out grad C
    base = {"resolution": 16, "outputs": [0.5]}
    lag = engine.run(vortex(**base)).snapshots[-1]
    a0 = engine.run(vortex(transport="shifting", shift_coefficient=0.0, **base)).snapshots[-1]
    big = engine.run(vortex(transport="shifting", shift_coefficient=20.0, **base)).snapshots[-1]
    for k in ("x", "z", "V", "rho"):
        assert np.array_equal(lag.fields[k], a0.fields[k]), k
    assert np.abs(big.fields["x"] - lag.fields["x"]).max() > 1e-6
    assert big.observables["gradc_mean"] < lag.observables["gradc_mean"]


def test_reconstruction_and_operator_residual_on_the_exact_state():
    # measured: reconstruction orders 2.59 (rho) and 2.47 (rho u) from R/dx 20 to 40, operator
    # residual orders 1.84 (mass) and 1.63 (momentum); bands leave room for round-off only
    from engine.problems.vortex import midpoint_reconstruction_error, steady_residual

    c20, c40 = (vortex(resolution=n, transport="eulerian") for n in (20, 40))
    e20, e40 = midpoint_reconstruction_error(c20), midpoint_reconstruction_error(c40)
    assert observed_order(e20["rho"], e40["rho"], 2, 1) > 2.4
    assert observed_order(e20["rho_u"], e40["rho_u"], 2, 1) > 2.3
    r20, r40 = steady_residual(c20), steady_residual(c40)
    assert 1.5 < observed_order(r20["mass_rate"], r40["mass_rate"], 2, 1) < 2.5
    assert 1.4 < observed_order(r20["momentum_rate"], r40["momentum_rate"], 2, 1) < 2.5
