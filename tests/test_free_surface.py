"""Free-surface particles and normals (engine.numerics.surface, Marrone et al. 2010) on sets
whose surface is known: a square block, a disc and a block with a hole; and the free surface in
the schemes (the transport velocity along it, the counts, the HDF5 field)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.numerics.containers import Rows, points
from engine.numerics.neighbours import build_neighbours
from engine.numerics.surface import (
    LAMBDA_INTERIOR,
    SCAN_SPACINGS,
    detect_surface,
    new_surface,
    project_tangential,
)

DX = 0.05
#: the smoothing lengths over the spacing the detection is checked at: the engine's default and
#: DualSPHysics's (the water cases' ``h_over_dx``)
H_OVER_DX = [2.0, 1.41]


def detect(x, z, h_over_dx=2.0):
    h = h_over_dx * DX
    nb = build_neighbours(x, z, 2.0 * h, nquery=x.size)
    rows = Rows(nb.start, nb.idx, nb.ninner, np.zeros(2))
    out = new_surface(x.size)
    detect_surface(points(x, z, np.full(x.size, DX * DX)), rows, h, SCAN_SPACINGS * DX, out)
    return out


def lattice(n=40):
    g = DX * (0.5 + np.arange(n))
    X, Z = np.meshgrid(g, g, indexing="ij")
    return X.ravel(), Z.ravel()


@pytest.mark.parametrize("h_over_dx", H_OVER_DX)
def test_a_square_block_has_exactly_its_outer_row_on_the_surface(h_over_dx):
    x, z = lattice()
    s = detect(x, z, h_over_dx)
    L = 40 * DX
    edge = (x < DX) | (x > L - DX) | (z < DX) | (z > L - DX)
    np.testing.assert_array_equal(s.flag.astype(bool), edge)
    # lambda: about 1/2 on the surface row, 1 three rows in (Marrone et al.'s thresholds
    # 0.2 and 0.75 lie between)
    depth = np.minimum.reduce([x, z, L - x, L - z]) // DX
    assert 0.4 < s.lam[depth == 0].mean() < 0.6
    assert s.lam[depth >= 3].min() > 0.99
    # the normals of the sides' particles (not the corners') point straight out
    side = (z < DX) & (x > 3 * DX) & (x < L - 3 * DX)
    np.testing.assert_allclose(s.n[1][side], -1.0, atol=1e-12)
    np.testing.assert_allclose(s.n[0][side], 0.0, atol=1e-12)


@pytest.mark.parametrize("h_over_dx", H_OVER_DX)
def test_a_disc_has_its_rim_on_the_surface_and_its_normals_nearly_radial(h_over_dx):
    """Ten degrees at h = 2 dx (measured 5.7); fifteen at 1.41 dx (measured 13.4): the normal
    is the gradient of the kernel sum over half as many neighbours, on the rim's staircase."""
    x, z = lattice()
    c = 20 * DX
    r = np.hypot(x - c, z - c)
    keep = r < 16 * DX
    x, z, r = x[keep], z[keep], r[keep]
    s = detect(x, z, h_over_dx)
    flag = s.flag.astype(bool)
    # every particle within 0.7 dx of the rim is found, none deeper than 2 dx
    assert flag[r > 16 * DX - 0.7 * DX].all()
    assert not flag[r < 16 * DX - 2.0 * DX].any()
    cosang = (s.n[0] * (x - c) + s.n[1] * (z - c)) / r
    ang = np.degrees(np.arccos(np.clip(cosang[flag], -1.0, 1.0)))
    assert ang.max() < (10.0 if h_over_dx == 2.0 else 15.0), ang.max()


@pytest.mark.parametrize("h_over_dx", H_OVER_DX)
def test_a_hole_is_surface_too(h_over_dx):
    x, z = lattice()
    c = 20 * DX
    r = np.hypot(x - c, z - c)
    keep = r > 8 * DX
    x, z, r = x[keep], z[keep], r[keep]
    s = detect(x, z, h_over_dx)
    flag = s.flag.astype(bool)
    L = 40 * DX
    outer = (x < DX) | (x > L - DX) | (z < DX) | (z > L - DX)
    hole = r < 8 * DX + DX
    assert flag[outer].all() and flag[hole].all()
    far = (np.minimum.reduce([x, z, L - x, L - z]) > 2 * DX) & (r > 8 * DX + 2 * DX)
    assert not flag[far].any()
    # the hole's normals point into the hole (towards its centre)
    inward = (s.n[0] * (c - x) + s.n[1] * (c - z)) / r
    assert (inward[hole & flag] > 0.9).all()


def test_the_shifting_velocity_loses_its_normal_component_in_the_surface_layer():
    x, z = lattice(20)
    s = detect(x, z)
    vx = np.ones(x.size)
    vz = np.ones(x.size)
    project_tangential(s, LAMBDA_INTERIOR, vx, vz)
    layer = (s.flag != 0) | (s.lam < LAMBDA_INTERIOR)
    normal = vx * s.n[0] + vz * s.n[1]
    np.testing.assert_allclose(normal[layer], 0.0, atol=1e-14)
    np.testing.assert_array_equal(vx[~layer], 1.0)


def test_the_schemes_detect_the_surface_every_stage_only_where_their_rates_use_it():
    """surface_in_rates: MUSCL (its fallback) and the shifting and regularised transports (their
    projection) use the surface; standard SPH and the constant and WENO reconstructions with
    Lagrangian transport do not, and detecting it at every stage changes none of their bits
    (40 steps of a dam break with the flag forced on against off)."""
    import engine

    def sim(**keys):
        case = {"problem": "dam_break", "resolution": 8, "outputs": [0.0, 0.2], **keys}
        return engine.simulation(engine.load_case(case))

    uses = {
        (("scheme", "sph"),): False,
        (("reconstruction", "constant"),): False,
        (("reconstruction", "weno"),): False,
        (("reconstruction", "muscl"),): True,
        (("reconstruction", "weno"), ("transport", "shifting")): True,
        (("reconstruction", "constant"), ("transport", "regularised")): True,
    }
    for keys, used in uses.items():
        assert sim(**dict(keys)).scheme.surface_in_rates is used, keys
    for rec in ("constant", "weno"):
        runs = []
        for forced in (False, True):
            s = sim(reconstruction=rec)
            s.scheme.surface_in_rates = forced
            for _ in range(40):
                s.step(1e9)
            runs.append([a.copy() for a in (s.scheme.particles.x, *s.scheme.primitive())])
        for a, b in zip(*runs, strict=True):
            assert np.array_equal(a, b), rec


@pytest.mark.parametrize(
    "problem, scheme, every_stage",
    [
        ("hydrostatic_tank", {"scheme": "sph"}, False),
        ("dam_break", {"scheme": "sph"}, False),
        ("dam_break", {"scheme": "rsph"}, False),
        ("dam_break", {"scheme": "rsph", "reconstruction": "muscl"}, True),
    ],
    ids=["tank-sph", "dam-sph", "dam-weno", "dam-muscl"],
)
def test_a_run_with_a_free_surface_counts_and_writes_it(problem, scheme, every_stage, tmp_path):
    """Where the rates do not use the surface (standard SPH; RSPH's WENO with Lagrangian
    transport, whose sectors count their own members) it is detected for the summary (the share
    at the end) and the snapshots' field; where they do (MUSCL's fallback, the shifting's
    projection) at every stage, the summary's share the mean over them. Either way the share is
    that of a surface about one particle deep: the column's perimeter over its area, within a
    factor of two."""
    import engine
    from engine.problems import get
    from wenosph.output.files import write_result
    from wenosph.output.hdf5 import read_h5md

    p = get(problem)
    case = engine.load_case({"problem": problem, **p.example, **scheme})
    sim = engine.simulation(case)
    assert sim.scheme.surface_in_rates is every_stage
    r = engine.run(case)
    fluid = r.snapshots[-1].fields["kind"] == 0
    nf = int(fluid.sum())
    # the top row only in the tank (its walls fill the support); the column's top and free
    # side in the dam break (a wide, 2a high: 3 sqrt(nf / 2) particles)
    z0 = r.snapshots[0].fields["z"][fluid]
    top = int((z0 > z0.max() - 0.5 * case.dx).sum())
    perimeter = top if problem == "hydrostatic_tank" else 3.0 * math.sqrt(nf / 2.0)
    share = r.summary["surface_fraction"]
    assert 0.5 * perimeter / nf < share < 2.0 * perimeter / nf, (share, perimeter / nf)
    # the last snapshot's field against the summary (detected once: the same state)
    last = np.nanmean(r.snapshots[-1].fields["free_surface"][fluid])
    if not every_stage:
        assert last == pytest.approx(share, rel=1e-12)
    write_result(r, tmp_path)
    data = read_h5md(tmp_path / "result.h5")
    fs = data["particles"]["fluid"]["free_surface"]
    assert set(np.unique(fs[np.isfinite(fs)])) <= {0.0, 1.0}
    assert fs[-1].sum() > 0
    if problem == "dam_break":  # the problem with probes: the counters' series beside them
        header = (tmp_path / "probes.csv").read_text().splitlines()[0].split(",")
        assert {"fallbacks", "weno_lateral_dropped_total"} <= set(header)  # 0 here (SPH)


def test_weno_leaves_lateral_stencils_out_at_a_free_surface_and_nowhere_in_a_periodic_box():
    """The summary's weno_lateral_dropped (lateral stencils a reconstruction left out, per fluid
    particle; tests/test_weno.py counts them on a known set): above zero in the still tank, whose
    top rows have no particle above them, and zero in the periodic acoustic pulse, where every
    particle's eight sectors are full."""
    import engine
    from engine.problems import get

    tank = engine.run(
        engine.load_case({"problem": "hydrostatic_tank", **get("hydrostatic_tank").example})
    )
    assert tank.summary["weno_lateral_dropped"] > 0.0
    # in a run with probes, their running total at every probe sample: 0 at the start, then
    # more in every interval (the surface is always there)
    dam = engine.run(
        engine.load_case(
            {"problem": "dam_break", "resolution": 8, "outputs": [0.3], "reconstruction": "weno"}
        )
    )
    total = np.asarray(dam.history["weno_lateral_dropped_total"])
    assert total[0] == 0.0 and len(total) > 3
    assert np.all(np.diff(total) > 0)
    # and the series agrees with the summary's mean: per particle per reconstruction (two a
    # step), from the first sample (t = 0) to the last (this run's last step)
    s = dam.summary
    steps = np.asarray(dam.history["step"])
    assert steps[-1] == s["steps"]
    mean = (total[-1] - total[0]) / (2 * (steps[-1] - steps[0]) * s["particles_fluid"])
    assert mean == pytest.approx(s["weno_lateral_dropped"], rel=1e-12)
    assert np.all(np.asarray(dam.history["fallbacks"]) >= 0)
    box = get("acoustic_pulse")
    pulse = engine.run(engine.load_case({"problem": "acoustic_pulse", **box.example}))
    assert pulse.summary["weno_lateral_dropped"] == 0.0
