"""The benchmark suite runs and prints what docs/performance.md reports (never a time asserted)."""

from __future__ import annotations

import re

import pytest

from bench import __main__ as bench
from bench import pysph_compare


def test_quick_sections_print_their_tables(capsys):
    assert bench.main(["--quick", "--only", "memory", "gflops"]) == 0
    out = capsys.readouterr().out
    assert "## Memory per particle" in out and "## The exact WENO reconstruction" in out
    assert "measured peak: dgemm" in out  # gflops needs the peak, so the machine section runs
    rows = re.findall(
        r"^\| (WENO adaptive Eulerian|standard SPH) \| (\d+) \| ([\d.e+]+) \| ([\d.e+]+)", out, re.M
    )
    assert len(rows) == 2
    for _, particles, mb, per_particle in rows:
        # bytes per particle is MB over the particle count, and it is a plausible size
        assert float(per_particle) == pytest.approx(float(mb) * 2**20 / int(particles), rel=0.01)
        assert 200 < float(per_particle) < 20_000


def test_weno_flop_count_grows_with_the_stencils():
    # the count follows the membership: at R/dx 20 a particle has ~200 members within 4h
    from engine.driver import Simulation

    sim = Simulation.from_case(bench.vortex(20, 0.1, reconstruction="weno"))
    sim.scheme.rates(0.0)
    per_particle = bench.weno_flops(sim.scheme) / sim.scheme.nf
    assert 2e4 < per_particle < 5e4


@pytest.mark.parametrize(
    ("radius", "per"), [(1.0, 4), (2**0.5, 8), (2.0, 12), (3.0, 28), (4.0, 48)]
)
def test_lattice_pairs_counts_the_neighbours_within_the_support(radius, per):
    assert pysph_compare.lattice_pairs(10, radius) == 100 * per


def test_pysph_compare_names_the_missing_interpreter(monkeypatch, capsys):
    monkeypatch.delenv("PYSPH_PYTHON", raising=False)
    with pytest.raises(SystemExit):
        pysph_compare.main(["--nx", "50"])
    assert "--pysph" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        pysph_compare.main(["--pysph", "python", "--nx", "31"])
    assert "--nx" in capsys.readouterr().err
