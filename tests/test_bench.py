"""The benchmark suite runs and prints what docs/performance.md reports (never a time asserted)."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

import engine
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


def test_skin_section_prints_every_skin_and_no_ratio_from_one_round(capsys):
    assert bench.main(["--quick", "--only", "skin"]) == 0
    out = capsys.readouterr().out
    rows = re.findall(r"^\| ([\d.]+) \| (.+) \|$", out, re.M)
    assert [float(r[0]) for r in rows] == list(bench.SKINS)
    for _, rest in rows:
        cells = rest.split(" | ")
        assert len(cells) == 9
        assert all(float(c) > 0 for c in cells[0:8:2])  # each scheme's seconds per step
        # one quick round cannot show the noise: every ratio says so instead of a number
        assert all(c == "unresolved (1 round)" for c in cells[1:9:2] + [cells[8]])


def test_ratio_cell_prints_a_ratio_only_when_the_rounds_agree():
    best = {"a": 2.0, "ref": 1.0}
    agree = [{"a": 2.1, "ref": 1.0}, {"a": 2.0, "ref": 1.0}, {"a": 4.4, "ref": 2.0}]
    assert bench.ratio_cell(agree, "a", "ref", best) == pytest.approx(2.0)
    assert bench.ratio_cell(agree[:2], "a", "ref", best) == "unresolved (2 rounds)"
    # one round's own ratio 30 % off the median: a noisy episode, no ratio printed
    noisy = agree[:2] + [{"a": 2.6, "ref": 1.0}]
    assert bench.ratio_cell(noisy, "a", "ref", best) == "unresolved (rounds 2-2.6)"
    # within the spread on both sides
    edge = [{"a": 1.81, "ref": 1.0}, {"a": 2.0, "ref": 1.0}, {"a": 2.19, "ref": 1.0}]
    assert bench.ratio_cell(edge, "a", "ref", best) == pytest.approx(2.0)


def test_weno_flop_count_grows_with_the_stencils():
    # the count follows the membership: at R/dx 20 a particle has ~200 members within 4h

    sim = engine.simulation(bench.vortex(20, 0.1, reconstruction="weno"))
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


def test_hotspots_labels_numbas_reference_count_functions():
    """bench.hotspots names samples that land in NRT_incref / NRT_decref (objdump's lines of
    the two functions as the JIT lays them out, the sample on or next to the atomic)."""
    from bench.hotspots import label

    code = [
        "    7f0a1c9bb050:\t48 85 ff             \ttest   %rdi,%rdi",
        "    7f0a1c9bb053:\t74 04                \tje     0x7f0a1c9bb059",
        "    7f0a1c9bb055:\tf0 48 ff 07          \tlock incq (%rdi)",
        "    7f0a1c9bb059:\tc3                   \tret",
        "    7f0a1c9bb05a:\t66 0f 1f 44 00 00    \tnopw   0x0(%rax,%rax,1)",
        "    7f0a1c9bb060:\t48 85 ff             \ttest   %rdi,%rdi",
        "    7f0a1c9bb063:\t74 06                \tje     0x7f0a1c9bb06b",
        "    7f0a1c9bb065:\tf0 48 ff 0f          \tlock decq (%rdi)",
        "    7f0a1c9bb069:\t74 01                \tje     0x7f0a1c9bb06c",
        "    7f0a1c9bb06b:\tc3                   \tret",
        "    7f0a1c9bb0a0:\tc5 d3 59 74 c1 10    \tvmulsd 0x10(%rcx,%rax,8),%xmm5,%xmm6",
    ]
    assert label(code, 0x7F0A1C9BB059).startswith("NRT_incref")
    assert label(code, 0x7F0A1C9BB050).startswith("NRT_incref")
    assert label(code, 0x7F0A1C9BB069).startswith("NRT_decref")
    assert label(code, 0x7F0A1C9BB060).startswith("NRT_decref")
    assert label(code, 0x7F0A1C9BB0A0) == ""


def test_machine_scaling_rows_are_the_references_speed_ups():
    # the threads section's reference rows: each is its own 1- and 2-thread time, efficiency
    # t1 / (2 t2), for a compute-bound and a memory-bound kernel (never a time asserted)
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one Numba thread")
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        rows = bench._machine_scaling(True)
        assert numba.get_num_threads() == 1  # restored
    finally:
        numba.set_num_threads(before)
    assert [r["scheme"] for r in rows] == [
        "reference: compute-bound loop",
        "reference: memory-bound triad",
    ]
    for r in rows:
        assert r["1 thread s"] > 0 and r["2 threads s"] > 0
        assert r["efficiency"] == pytest.approx(r["1 thread s"] / (2 * r["2 threads s"]))


@pytest.mark.slow
def test_weno_stages_prints_every_stage(capsys):
    """bench.weno_stages runs the fast path cut after each stage and prints one row a stage and
    the total (compiles its own copy of the particle loop: in the slow suite)."""
    from bench import weno_stages

    weno_stages.main(["--resolution", "10", "--rounds", "1"])
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| ") and "stage |" not in line]
    assert [r.split(" | ")[0][2:] for r in rows] == [*weno_stages.STAGES, "total"]
    assert all(np.isfinite(float(r.split(" | ")[1].rstrip(" |"))) for r in rows)


def test_profile_step_lists_the_kernels_with_their_speed_up(capsys):
    # bench.profile_step: each function's self time on 1 and 2 threads over the window; at
    # R/dx 10 the MUSCL pair pass and the gradients are among the rows, with finite numbers
    from bench import profile_step

    assert profile_step.main(["--scheme", "muscl", "--resolution", "10", "--rounds", "1"]) == 0
    out = capsys.readouterr().out
    head = re.search(r"(\d+) steps, (\d+) neighbour rebuilds", out)
    assert head and int(head.group(1)) > 0
    rows = dict(
        (m.group(1), (float(m.group(2)), float(m.group(3))))
        for m in re.finditer(r"^\| (\S+) \| ([\d.]+) \| ([\d.]+) \| ", out, re.M)
    )
    assert "rsph.py:_pair_terms_vector" in rows and "muscl.py:sph_gradients" in rows
    assert all(a >= 0 and b >= 0 for a, b in rows.values())
    with pytest.raises(SystemExit):
        profile_step.main(["--rounds", "0"])


def test_taylor_green_tables_keep_a_blown_up_run_out_of_the_orders(tmp_path):
    """bench.taylor_green: a failed run is a row with its status; the orders are taken between
    the successful resolutions (with their nx ratio), and a --jsonl file reads back."""
    from bench import taylor_green as tg

    def case(nx, l1, status="ok"):
        c = {"code": "wenosph", "scheme": "weno", "label": "RSPH WENO", "re": 100.0, "nx": nx}
        if status != "ok":
            return {**c, "status": status}
        return {
            **c,
            "status": "ok",
            "l1": l1,
            "p_l1_mean": 0.1,
            "decay_rate_rel_err": 0.02,
            "us_per_particle_step": 5.0,
        }

    cases = [case(25, 0.04), case(50, 0.0, "failed: exploding state"), case(100, 0.0025)]
    path = tmp_path / "tg.jsonl"
    path.write_text("".join(json.dumps(c) + "\n" for c in cases))
    read = tg._read_cases(str(path))
    assert read == cases
    tg._orders(read)
    assert read[2]["l1_order"] == pytest.approx(2.0)  # log(16) / log(4), over the failed 50
    table = tg.markdown(read)
    assert "failed: exploding state" in table
    assert "| RSPH WENO | 100 | 100 | 0.0025 | 2.00 | +2.0 % |" in table


def _pysph_tank(dx: float, width: float, depth: float, layers: int = 4) -> dict:
    """A PySPH-like still tank: fluid on the cell centres of [0, width] x [0, depth], wall
    particles in ``layers`` rows outside it (innermost half a spacing from the faces), the
    exact linear hydrostatic pressure of an incompressible column (g = 1, rho0 = 1000)."""
    nx, nz = round(width / dx), round(depth / dx)
    xs = dx * (np.arange(-layers, nx + layers) + 0.5)
    zs = dx * (np.arange(-layers, nz + 2) + 0.5)
    X, Z = np.meshgrid(xs, zs)
    X, Z = X.ravel(), Z.ravel()
    fluid = (X > 0) & (X < width) & (Z > 0) & (Z < depth)
    wall = ((X < 0) | (X > width) | (Z < 0)) & (Z < depth + dx)
    x, z = X[fluid], Z[fluid]
    return {
        "meta": {"dx": dx, "n_fluid": int(fluid.sum())},
        "x": x,
        "y": z,
        "u": np.zeros_like(x),
        "v": np.zeros_like(x),
        "p": 1000.0 * (depth - z),
        "rho": np.full_like(x, 1000.0),
        "bx": X[wall],
        "by": Z[wall],
    }


def test_pysph_water_reads_a_tanks_faces_and_its_still_water():
    from bench import pysph_water

    r = _pysph_tank(0.05, 2.0, 1.0)
    left, right, bottom = pysph_water.faces(r)
    assert (left, right, bottom) == pytest.approx((0.0, 2.0, 0.0), abs=1e-12)
    m = pysph_water.pysph_tank(r)
    # the exact column: the probe's carried pressure is the weight to round-off, nothing moves,
    # the top row is level, no particle is beyond a face
    assert m["bottom_over_weight"] == pytest.approx(1.0, abs=1e-9)
    assert m["max_speed"] == 0.0 and m["surface_flatness"] == 0.0 and m["penetration"] == 0.0
    # pressures 1 % short: the probe carries each particle's pressure down by rho g z (exact), so
    # it reads 0.99 + 0.01 z_mean / H, z_mean the kernel-weighted height of the particles within
    # its reach (a few spacings above the bottom: under 0.1 H)
    r["p"] = r["p"] * 0.99
    assert 0.99 < pysph_water.pysph_tank(r)["bottom_over_weight"] < 0.991


def test_integrators_cfl_table_stops_where_error_or_steps_grow():
    from bench import integrators

    store = integrators.Store(None, run_missing=False)
    label, base, norm = integrators.CFL_CASES[0]
    for s in integrators.CFL_SCHEMES:
        for m in integrators.variants(s):
            for c in integrators.CFLS:
                bad_error = m == "pec" and c >= 0.6  # error jumps from CFL 0.6 on
                bad_steps = m != "pec" and c >= 0.8  # steps stop falling from 0.8 on
                steps = round(40 * 0.2 / c) if not bad_steps else 40
                spec = {**base, **integrators.SCHEMES[s], "cfl": c, **integrators.VARIANTS[m]}
                result = {
                    "status": "ok",
                    "error": 0.1 * (3.0 if bad_error else 1.0 + c / 10),
                    "steps": steps,
                    "seconds": 0.0,
                }
                store.records.add({"key": json.dumps(spec, sort_keys=True), "result": result})

    class A:
        quick = False

    rows = [r for r in integrators.cfl(A(), store).splitlines() if r.startswith(f"| {label} ")]
    # standard SPH has no reconstruction to reuse: pc and pec; MUSCL and WENO also reuse
    assert len(rows) == sum(len(integrators.variants(s)) for s in integrators.CFL_SCHEMES)
    assert sorted({c.split("|")[3].strip() for c in rows}) == ["pc", "pec", "reuse"]
    for r in rows:
        cells = [c.strip() for c in r.strip("|").split("|")]
        assert cells[4] == ("0.5" if cells[2] == "pec" else "0.6")
        assert cells[7] == "1"  # every run ended; the rest of the table is "not run"


def test_time_to_accuracy_interpolates_on_log_log_and_says_never():
    from bench.accuracy import time_to

    # error = 2 t^-1.5 exactly: the interpolated time to any bracketed level is the law's
    pts = [(t, 2.0 * t**-1.5) for t in (1.0, 4.0, 16.0)]
    for level in (0.5, 0.1, 2.0 * 10.0**-1.5):
        t, how = time_to(pts, level)
        assert how == "interpolated" and t == pytest.approx((level / 2.0) ** (-1 / 1.5))
    t, how = time_to(pts, 1e-3)  # past the finest: the last two points' law, marked
    assert how == "extrapolated" and t == pytest.approx((1e-3 / 2.0) ** (-1 / 1.5))
    assert time_to(pts, 5.0) == (1.0, "at most")
    flat = [(1.0, 0.02), (4.0, 0.0195), (16.0, 0.0194)]  # levels off: never, not extrapolated
    assert time_to(flat, 1e-2)[1] == "never"


def test_bench_accuracy_quick_prints_its_own_interpolation(capsys, tmp_path):
    from bench import accuracy

    keep = (accuracy.REFERENCE, "WENO Eulerian + sensor")
    log = tmp_path / "acc.jsonl"
    argv = ["--quick", "--cases", "vortex", "--threads", "1", "--jsonl", str(log), "--schemes"]
    assert accuracy.main(argv + list(keep)) == 0
    out = capsys.readouterr().out
    recorded = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(recorded) == 2 * len(accuracy.CASES["vortex"].quick)  # every scheme, both sizes
    times = {}
    for label in keep:
        over = accuracy.SCHEMES[label]
        pts = [
            (r["result"]["loop"], r["result"]["error"])
            for r in recorded
            if all(json.loads(r["key"]).get(k) == v for k, v in over.items())
        ]
        assert len(pts) == 2 and all(t > 0 and 0 < e < 1 for t, e in pts)
        times[label] = accuracy.time_to(pts, 1e-2)
        row = re.search(rf"^\| {re.escape(label)} \| (.+) \|$", out, re.M)
        assert row, label
        cells = row.group(1).split(" | ")
        t, how = times[label]
        # the printed time to 1e-2 is time_to of the recorded points, to its 3 digits
        assert cells[1] == accuracy.fmt_time(t, how, min(e for _, e in pts))
    ref_t = times[accuracy.REFERENCE][0]
    t, how = times["WENO Eulerian + sensor"]
    row = re.search(r"^\| WENO Eulerian \+ sensor \| (.+) \|$", out, re.M).group(1).split(" | ")
    if math.isfinite(t) and math.isfinite(ref_t) and how != "at most":
        assert row[3] == f"{t / ref_t:.3g}"


def test_bench_accuracy_runs_the_taylor_green_vortex_and_the_standing_wave(capsys, tmp_path):
    # each with its own error (PySPH's l1; the damping ratio's magnitude), levels and reference
    from bench import accuracy

    log = tmp_path / "acc.jsonl"
    cases = ["taylor_green", "standing_wave"]
    refs = [accuracy.CASES[c].reference for c in cases]
    argv = ["--quick", "--cases", *cases, "--threads", "1", "--jsonl", str(log)]
    assert accuracy.main(argv + ["--schemes", "RSPH MUSCL", *refs]) == 0
    out = capsys.readouterr().out
    recorded = [json.loads(line) for line in log.read_text().splitlines()]
    for case in cases:
        c = accuracy.CASES[case]
        section = out.split(f"### {case}, 1 thread")[1].split("###")[0]
        for label in ("RSPH MUSCL", c.reference):
            over = c.schemes[label]
            runs = [
                r
                for r in recorded
                if json.loads(r["key"])["problem"] == c.base["problem"]
                and all(json.loads(r["key"]).get(k) == v for k, v in over.items())
            ]
            assert len(runs) == len(c.quick), (case, label)
            pts = [(r["result"]["loop"], r["result"]["error"]) for r in runs]
            assert all(t > 0 and 0 < e < 2 for t, e in pts)
            cells = re.search(rf"^\| {re.escape(label)} \| (.+) \|$", section, re.M).group(1)
            cells = cells.split(" | ")
            for k, level in enumerate(c.levels):  # time to each of the case's own levels
                t, how = accuracy.time_to(pts, level)
                assert cells[1 + k] == accuracy.fmt_time(t, how, min(e for _, e in pts))
                if label == c.reference:  # the ratio of the reference to itself, where it has one
                    ok = math.isfinite(t) and how != "at most"
                    assert cells[1 + len(c.levels) + k] == ("1" if ok else "-")


def test_bench_accuracy_refuses_schemes_a_case_does_not_have(capsys):
    from bench import accuracy

    with pytest.raises(SystemExit):
        accuracy.main(["--quick", "--cases", "vortex", "--schemes", "RSPH MUSCL"])
    assert "--schemes" in capsys.readouterr().err


def test_records_resume_a_study_and_skip_a_cut_line(tmp_path, capsys):
    from bench.records import Records, case_key

    path = tmp_path / "study.jsonl"
    r = Records(str(path), lambda x: case_key(x["case"]))
    assert "x" not in r and not path.exists()
    r.add({"case": {"n": 20, "scheme": "sph"}, "result": {"error": 0.1}})
    r.add({"case": {"scheme": "weno", "n": 20}, "result": {"error": 0.01}})
    # a process killed while writing leaves half a line: it is run again, the others kept
    with open(path, "a") as fh:
        fh.write('{"case": {"n": 40, "scheme"')
    again = Records(str(path), lambda x: case_key(x["case"]))
    assert "not a whole record" in capsys.readouterr().err
    assert again[case_key({"n": 20, "scheme": "weno"})]["result"]["error"] == 0.01  # key order
    assert case_key({"n": 40, "scheme": "sph"}) not in again
    assert len(again.done) == 2
    # the next record starts below the cut line, and is read back
    again.add({"case": {"n": 40, "scheme": "sph"}, "result": {"error": 0.05}})
    third = Records(str(path), lambda x: case_key(x["case"]))
    assert third[case_key({"n": 40, "scheme": "sph"})]["result"]["error"] == 0.05
    assert len(third.done) == 3
    capsys.readouterr()
    # without a file nothing is written
    Records(None).add({"key": "k", "result": {}})
    assert len(path.read_text().splitlines()) == 4


def test_free_surface_scheme_names_with_a_floor():
    import argparse

    from bench.free_surface import LOW_FLOOR, scheme_options

    assert scheme_options("muscl-low")["riemann_floor"] == LOW_FLOOR
    o = scheme_options("weno-low@0")
    assert o["riemann"] == "low_dissipation" and o["riemann_floor"] == 0.0
    assert "riemann_floor" not in scheme_options("muscl")
    for bad in ("muscl@0.1", "nonesuch", "sph-low"):  # a floor only for a low-dissipation one
        with pytest.raises(argparse.ArgumentTypeError, match="unknown scheme"):
            scheme_options(bad)
    assert scheme_options("weno+monaghan") == {**scheme_options("weno"), "viscous_form": "monaghan"}
    o = scheme_options("muscl-low@0.2+monaghan")
    assert o["riemann_floor"] == 0.2 and o["viscous_form"] == "monaghan"
    assert "viscous_form" not in scheme_options("sph")
    with pytest.raises(argparse.ArgumentTypeError, match="only \\+monaghan"):
        scheme_options("sph+morse")


def test_dam_break_rate_prints_four_self_consistent_settings(capsys):
    """bench.dam_break_rate at a toy size: four rows, the first the reference, each rate its
    particles over its seconds a step, and DualSPHysics's smoothing length with fewer
    particles (three wall layers, not four) and shorter rows."""
    from bench import dam_break_rate

    assert dam_break_rate.main(["--resolution", "8", "--steps", "2", "--rounds", "1"]) == 0
    rows = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| h/dx")]
    assert len(rows) == 4
    cells = [[c.strip() for c in ln.strip("|").split("|")] for ln in rows]
    n = [int(c[1].split()[0]) for c in cells]
    length = [float(c[2]) for c in cells]
    per = [float(c[3]) for c in cells]
    rate = [float(c[4]) for c in cells]
    first = [float(c[6]) for c in cells]
    assert first[0] == 1.0
    # printed to 3 significant figures (rates: at most 5e-3 off) and 4 (seconds), and the
    # ratios to 2 decimals from the unrounded rates
    for k in range(4):
        assert rate[k] == pytest.approx(n[k] / per[k], rel=6e-3)
        assert first[k] == pytest.approx(rate[k] / rate[0], rel=1.1e-2, abs=0.006)
    assert n[2] == n[3] < n[0] == n[1]
    assert length[2] < 0.7 * length[0]
    with pytest.raises(SystemExit):
        dam_break_rate.main(["--start", "3"])
