"""The circular blast wave (engine/problems/blast_wave.py): set-up, conservation, and how the
schemes treat a shock in a real flow, against the converged 1-D reference.

The comparisons run at L/dx = 32 (r_b = 8 dx = 4h, 4,096 particles) to t_hat = 1 (the shock at
2 r_b, the rarefaction focused on the axis), 22 steps. Measured there (weak case, jump 5 %):

| scheme | p_l1 | shock over- / undershoot | symmetry_rms |
|---|---|---|---|
| RSPH WENO | 0.0164 | 0 / 0 | 0.0018 |
| RSPH WENO, central stencil only | 0.0170 | 0.0093 / 0.0183 | 0.0018 |
| RSPH MUSCL (minmod) | 0.0184 | 0 / 0 | 0.0012 |
| RSPH constant | 0.0329 | 0 / 0 | 0.0004 |
| standard SPH (alpha 0.05) | 0.0317 | 0 / 0 | 0.0195 |

(standard SPH's oscillations at this time sit behind the shock, at the rarefaction's tail:
tail overshoot 0.16 of the initial jump; docs/results.md has every output time.)

The reference (2048 cells per r_b) comes from the on-disk cache after its first computation
(a few seconds).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import engine
from engine.problems import blast_wave as bw


def blast(**kw):
    return engine.load_case({"problem": "blast_wave", **kw})


SCHEMES = {
    "weno": {},
    "central": {"weno_stencils": "central"},
    "muscl": {"reconstruction": "muscl"},
    "constant": {"reconstruction": "constant"},
    "sph": {"scheme": "sph", "alpha": 0.05},
}


@pytest.fixture(scope="module")
def at32():
    """Each scheme at L/dx = 32 to t_hat = 1 (the module docstring's table)."""
    return {
        k: engine.run(blast(resolution=32, outputs=[1.0], **s)).summary for k, s in SCHEMES.items()
    }


def test_initial_state_and_output_limit():
    r = engine.run(blast(resolution=16, outputs=[0.0], reference_cells=256))
    f = r.snapshots[0].fields
    rad = np.hypot(f["x"], f["z"])
    # sharp: rho_in inside, rho0 outside, 1/2 on the circle (the nodes (+-4 dx, 0), ...)
    assert np.all(f["rho"][rad < 0.25 - 1e-9] == 1.05) and np.all(f["rho"][rad > 0.25 + 1e-9] == 1)
    on = np.abs(rad - 0.25) < 1e-9
    assert on.sum() == 4 and np.allclose(f["rho"][on], 1.025)
    assert np.all(f["vx"] == 0.0) and np.all(f["vz"] == 0.0)
    s = r.summary
    # the reference's cell averages (the step on a face) at the particles: exact but for the
    # 4 particles on the circle (they get 1/2 of the jump, the reference 0 or 1 there)
    assert s["p_l1"] < 4 * 0.5 / (32 * 32) + 1e-12 and s["shock_radius_ref"] == pytest.approx(
        1.0, abs=0.3
    )
    # smoothed over one spacing: the ramp lies within |r - r_b| <= dx / 2
    case = blast(resolution=16, smoothing=1.0, outputs=[0.0])
    g = bw.initial_density(case, np.array([0.2, 0.25, 0.28, 0.3]))
    assert g[0] == 1.05 and g[1] == pytest.approx(1.025) and 1.0 < g[2] < 1.025 and g[3] == 1.0
    # the shock (slower than c0 sqrt(1 + jump)) must stay 2h inside the box
    with pytest.raises(engine.CaseError, match=r"outputs\[0\]: must be in \[0, 1.95"):
        blast(resolution=16, outputs=[2.0])
    with pytest.raises(engine.CaseError, match="radius"):
        blast(resolution=16, radius=0.9)


@pytest.mark.parametrize(
    "spec",
    [{}, {"reconstruction": "muscl"}, {"scheme": "sph"}, {"transport": "eulerian"}],
    ids=["weno", "muscl", "sph", "weno-eulerian"],
)
def test_mass_and_momentum_conserved_to_round_off_in_the_periodic_box(spec):
    r = engine.run(blast(resolution=16, outputs=[0.0, 0.9], reference_cells=256, **spec))
    a, b = (s.observables for s in r.snapshots)
    assert r.snapshots[-1].step >= 9
    # 1,024 particles, ~40 neighbours, 9 steps: round-off of ~1e-16 per operation (measured:
    # mass to 0 or 1 ulp, momentum below 2e-18 of a total mass of 4)
    assert abs(b["mass"] - a["mass"]) <= 1e-13 * a["mass"], spec
    for k in ("momentum_x", "momentum_z"):
        assert abs(b[k] - a[k]) <= 1e-13 * a["mass"], (spec, k)


def test_weno_stays_within_the_reference_at_the_shock_unlike_the_central_stencil(at32):
    # "oscillation at the shock" = the larger of the overshoot above the reference's
    # post-shock peak (within 2h of the shock) and the undershoot below rho0 ahead of it, over
    # the shock's jump. Measured: WENO 0 (no particle leaves [rho0, peak]), the central
    # stencil alone 0.018 (its unlimited quadratic across the jump dips below rho0 ahead of the
    # shock; the same 0.02 at L/dx = 48 and 64). Bound for WENO: 0.005, a quarter of the
    # central stencil's level - the test fails if the lateral stencils stop suppressing the
    # oscillation, not on round-off.
    def osc(s):
        return max(s["shock_overshoot"], s["shock_undershoot"])

    assert osc(at32["weno"]) < 0.005, at32["weno"]
    assert osc(at32["weno"]) < osc(at32["central"]), (at32["weno"], at32["central"])
    assert osc(at32["central"]) > 0.01  # the comparison has something to compare


def test_muscl_and_weno_errors_below_constant(at32):
    # measured p_l1: WENO 0.0164, MUSCL 0.0184, constant 0.0329 (constant smears the shock
    # and the focusing on the axis most): a margin of 1.5 on both
    c = at32["constant"]["p_l1"]
    assert at32["weno"]["p_l1"] < c / 1.5 and at32["muscl"]["p_l1"] < c / 1.5, at32
    assert at32["weno"]["p_l1"] < at32["muscl"]["p_l1"]


def test_radial_symmetry(at32):
    # spread of rho at equal radius (residuals of a line fit in bins dx/2 wide) over the
    # initial jump. RSPH measured 0.0004 (constant) to 0.0018 (WENO): the lattice's anisotropy
    # at a 4h-wide shock. Bound 0.005 for every RSPH scheme; standard SPH's particle noise
    # (measured 0.0195) is above it.
    for k in ("weno", "central", "muscl", "constant"):
        assert at32[k]["symmetry_rms"] < 0.005, (k, at32[k])
    assert at32["sph"]["symmetry_rms"] > 0.005


@pytest.mark.parametrize(
    "spec",
    [
        {"scheme": "sph", "alpha": 0.05},
        {"scheme": "sph", "alpha": 0.6},
        {"reconstruction": "constant"},
        {"reconstruction": "muscl", "limiter": "minmod"},
        {"reconstruction": "muscl", "limiter": "vanleer"},
        {"reconstruction": "weno", "fit": "csph"},
        {"reconstruction": "weno", "fit": "mls"},
        {"reconstruction": "weno", "weno_stencils": "central"},
        {"reconstruction": "weno", "transport": "eulerian"},
        {"reconstruction": "muscl", "transport": "eulerian"},
    ],
    ids=lambda s: "-".join(str(v) for v in s.values()),
)
def test_no_scheme_blows_up_in_the_strong_case(spec):
    # jump 1 (rho_in = 2 rho0): the rarefaction's focusing takes the reference to 0.31 rho0 on
    # the axis (p < 0) by t_hat = 1.5; L/dx = 16 to t_hat = 1.25, 30-60 steps. A blow-up
    # (rho <= 0, non-finite, |v| > 10 c0) raises; every scheme must finish with rho > 0 and a
    # bounded error.
    r = engine.run(blast(resolution=16, jump=1.0, outputs=[1.25], reference_cells=512, **spec))
    s = r.summary
    assert s["rho_min"] > 0.0 and math.isfinite(s["p_l1"]) and s["p_l1"] < 0.1, s
