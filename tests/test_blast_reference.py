"""The blast wave's 1-D reference solver (engine/problems/blast_reference.py): the exact
barotropic Riemann solver, the finite-volume scheme against it in planar geometry, conservation,
rest, self-convergence in cylindrical geometry, and the cache.

Every solver run here is small (at most 1024 cells per r_b) and uses a temporary cache.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.problems import blast_reference as br

C0 = 1.0
RHO0 = 1.0


@pytest.fixture(autouse=True)
def fresh_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("WENOSPH_CACHE_DIR", str(tmp_path))
    br.reference.cache_clear()
    yield tmp_path
    br.reference.cache_clear()


# ---- the exact Riemann solver ----------------------------------------------------------------


def _flux(rho, u):
    return np.array([rho * u, rho * u * u + C0 * C0 * (rho - RHO0)])


@pytest.mark.parametrize(
    "left, right",
    [
        ((2.0, 0.0), (1.0, 0.0)),  # the blast: a rarefaction to the left, a shock to the right
        ((1.0, 0.5), (1.0, -0.5)),  # two shocks
        ((1.0, -0.5), (1.0, 0.5)),  # two rarefactions
        ((1.0, 0.0), (3.0, 0.4)),
        ((0.2, 1.5), (1.7, -0.3)),
    ],
)
def test_star_state_satisfies_the_wave_relations(left, right):
    (rL, uL), (rR, uR) = left, right
    rs, us = br.star_state(rL, uL, rR, uR, C0)
    for rk, uk, sign in ((rL, uL, -1.0), (rR, uR, 1.0)):
        if rs > rk:
            # Rankine-Hugoniot across the shock of speed s: F(star) - F(k) = s (U(star) - U(k))
            s = uk + sign * C0 * math.sqrt(rs / rk)
            jump_f = _flux(rs, us) - _flux(rk, uk)
            jump_u = np.array([rs - rk, rs * us - rk * uk])
            assert np.allclose(jump_f, s * jump_u, rtol=0, atol=1e-13), (rk, uk)
        else:
            # the Riemann invariant u -+ c0 ln rho is constant through the fan
            assert us - sign * C0 * math.log(rs) == pytest.approx(
                uk - sign * C0 * math.log(rk), abs=1e-13
            )


def test_sampled_solution_is_continuous_through_fans_and_conserves():
    rL, uL, rR, uR = 2.0, 0.0, 1.0, 0.0
    xi = np.linspace(-3.0, 3.0, 600001)
    rho, u = br.riemann_sample(rL, uL, rR, uR, C0, xi)
    assert rho[0] == rL and rho[-1] == rR and np.all(rho > 0)
    # the fan is continuous: no jump larger than the grid step times the slope allows
    fan = (xi > -1.2) & (xi < 0.5)
    assert np.max(np.abs(np.diff(rho[fan]))) < 1e-4
    # mass in [-3, 3] at t = 1 equals the initial mass (no flux through +-3: both at rest)
    dx = xi[1] - xi[0]
    assert np.trapezoid(rho, dx=dx) == pytest.approx(3 * rL + 3 * rR, rel=1e-6)


# ---- the finite-volume scheme ----------------------------------------------------------------


def _planar(left, right, n, t):
    """The planar Riemann problem on [0, 1], discontinuity at 0.5, n cells, at time t."""
    dr = 1.0 / n
    x = dr * (np.arange(n) + 0.5)
    rho = np.where(x < 0.5, left[0], right[0])
    u = np.where(x < 0.5, left[1], right[1])
    out_rho, out_u, _, mass, _ = br.evolve(rho, u, dr, (t,), C0, RHO0, cylindrical=False)
    ex_rho, ex_u = br.riemann_sample(*left, *right, C0, (x - 0.5) / t)
    return dr * np.sum(np.abs(out_rho[0] - ex_rho)), dr * np.sum(np.abs(out_u[0] - ex_u))


@pytest.mark.parametrize(
    "left, right", [((2.0, 0.0), (1.0, 0.0)), ((1.0, 0.5), (1.0, -0.5)), ((1.0, -0.5), (1.0, 0.5))]
)
def test_planar_riemann_problem_converges_to_the_exact_solution(left, right):
    # t = 0.2: every wave (speeds <= 1.7 c0) stays inside [0, 1]. Measured L1 errors of rho at
    # n = 200 / 400 / 800: 3.5e-3 / 1.7e-3 / 8.8e-4 (shock + rarefaction), 4.8e-3 / 2.7e-3 /
    # 1.1e-3 (two shocks: orders 0.81 and 1.26, the shocks' positions on the grid), 2.7e-3 /
    # 1.3e-3 / 6.7e-4 (two rarefactions, from a velocity jump: order 1.0): first order, as the
    # jumps' smearing over a few cells gives. Bounds: 2e-3 at n = 800 (a factor 1.8 above the
    # largest) and at least order 0.7 at each doubling.
    e = [_planar(left, right, n, 0.2)[0] for n in (200, 400, 800)]
    assert e[-1] < 2e-3, e
    for a, b in zip(e, e[1:], strict=False):
        assert math.log2(a / b) > 0.7, e


def test_total_mass_is_conserved_in_cylindrical_geometry():
    # sum A_i rho_i changes only by the flux through r = R, which is zero while the wave is
    # inside: round-off only (about 1e-16 per step relative, a few hundred steps)
    for jump in (0.05, 1.0):
        p = br.Params(jump=jump, times=(0.125, 0.25, 0.5), cells=128)
        ref = br.reference(p)
        assert ref.steps > 200
        assert np.all(np.abs(ref.mass / ref.mass[0] - 1.0) < 1e-13), ref.mass


def test_a_fluid_at_rest_stays_at_rest_bit_for_bit():
    # well balanced: the geometric source p_i (r_{i+1/2} - r_{i-1/2}) is folded into the flux
    # differences, so a uniform state (p != 0) at rest is an exact discrete steady state
    n = 300
    rho = np.full(n, 1.3)
    out_rho, out_u, _, _, steps = br.evolve(rho, np.zeros(n), 0.01, (0.5, 1.0), C0, RHO0)
    assert steps > 200
    assert np.array_equal(out_rho[-1], rho) and np.all(out_u == 0.0)


def test_rarefaction_tail_follows_the_planar_speed_at_first_and_reflects_at_the_axis():
    p = br.Params(times=(0.05, 0.2, 0.45), cells=512)
    ref = br.reference(p)
    _, us = br.star_state(1.05, 0.0, 1.0, 0.0, C0)
    # at first the planar speed u* - c0; the converging geometry changes the flow behind the
    # tail by O(t / r_b) (measured 4.7e-4 from the planar estimate at t = 0.05 = 0.2 r_b / c0,
    # i.e. 2 % of the distance travelled)
    assert ref.tail[0] == pytest.approx(p.radius + (us - C0) * 0.05, abs=1e-3)
    assert ref.tail[1] < ref.tail[0]
    # after about r_b / c0 it has gone through the axis and travels outwards at about c0
    assert 0.15 < ref.tail[2] < 0.25


def test_self_convergence_at_about_first_order_with_the_shock():
    # L1 differences of rho between 128, 256, 512, 1024 cells per r_b.
    # Strong case (jump 1) at t_hat = 1.5: measured 4.9e-4, 2.4e-4, 1.1e-4 (over the jump),
    # orders 1.03 and 1.08 - first order, as a shock's smearing over a few cells gives.
    rows = br.self_convergence(br.Params(jump=1.0, times=(0.375,), cells=1024), levels=4)
    assert [r["cells"] for r in rows] == [128, 256, 512]
    assert all(0.85 < r["order"] < 1.3 for r in rows[1:]), rows
    # Weak case (5 %) at t_hat = 1: measured orders 0.72 and 0.75 (0.85 and 0.89 from 256 to
    # 2048 cells at t_hat = 2): a weak shock and a narrow rarefaction smear at first like a
    # linear discontinuity, whose L1 error falls as dr^(2/3) with a second-order scheme, and
    # steepen towards order 1 as the resolution grows. The bound asks for at least 2/3 - 0.07.
    rows = br.self_convergence(br.Params(times=(0.25,), cells=1024), levels=4)
    assert all(0.6 < r["order"] < 1.3 for r in rows[1:]), rows
    assert rows[-1]["l1_diff"] < rows[0]["l1_diff"] / 2.5, rows


def test_results_are_cached_on_disk_by_their_parameters(fresh_cache):
    p = br.Params(times=(0.1,), cells=64)
    a = br.reference(p)
    files = list((fresh_cache / "blast_reference").glob("*.npz"))
    assert len(files) == 1 and files[0].stem == p.key()
    br.reference.cache_clear()
    b = br.reference(p)  # from the file
    assert np.array_equal(a.rho, b.rho) and np.array_equal(a.tail, b.tail)
    assert br.Params(times=(0.1,), cells=64, jump=0.06).key() != p.key()
    with pytest.raises(KeyError, match="no reference at t"):
        a.at(0.2, [0.0])
