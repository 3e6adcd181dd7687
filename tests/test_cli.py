"""The command line: `wenosph run` and `wenosph reproduce --quick` on small cases."""

import csv
import json

import pytest

from wenosph.cli import main
from wenosph.reproduce import reproduce


def test_run_writes_table_plot_and_hdf5(tmp_path, capsys):
    case = tmp_path / "small.toml"
    case.write_text('problem = "study"\nvalues = [16, 24]\n[base]\nproblem = "reconstruction"\n')
    out = tmp_path / "out"
    assert main(["run", str(case), "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert [int(r["n"]) for r in rows] == [16, 24]
    assert json.loads((out / "result.json").read_text())["table"][1]["order"] > 2.0
    assert (out / "convergence.png").stat().st_size > 1000
    assert len(list(out.glob("*.h5"))) == 2


def test_run_rejects_a_bad_case_naming_the_key(tmp_path, capsys):
    case = tmp_path / "bad.toml"
    case.write_text('problem = "vortex"\nresolution = 20\ncfl = 2.0\n')
    assert main(["run", str(case), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "cfl" in err and "[0.0001, 1.0]" in err
    assert main(["run", str(tmp_path / "missing.toml")]) == 2


def test_reproduce_quick_is_resumable(tmp_path):
    out = tmp_path / "rep"
    assert reproduce(out, quick=True, only=["fig2", "fig3"], quiet=True) == 0
    report = (out / "report.md").read_text()
    assert "## Fig. 2" in report and "## Fig. 3" in report and "QUICK MODE" in report
    for f in ("fig2.png", "fig2.csv", "timing31.csv", "fig3.png", "fig3.csv"):
        assert (out / f).stat().st_size > 0, f
    cached = sorted(p.name for p in (out / "runs").glob("*.pkl"))
    assert len(cached) == 6 * 3 + 3  # Fig. 2: six series x three resolutions; Fig. 3: three
    before = (out / "fig3.csv").read_text()
    # a second invocation finds every run in the cache: same numbers, no new runs, and the
    # report keeps the sections of items it did not run
    assert reproduce(out, quick=True, only=["fig3"], quiet=True) == 0
    assert (out / "fig3.csv").read_text() == before
    assert sorted(p.name for p in (out / "runs").glob("*.pkl")) == cached
    assert "## Fig. 2" in (out / "report.md").read_text()


def test_the_quick_reproduction_fits_its_budget():
    """`wenosph reproduce --quick` (about a minute on 2 cores once compiled) runs the paper's
    items and the cheap studies of SMOKE, and no more than QUICK_BUDGET's runs, time steps,
    particles a run and cost units: counted from the cases before they run, not timed."""
    from pathlib import Path

    from engine.cost import estimate
    from wenosph import reproduce as rep

    rn = rep.Runner(Path("unused"), quick=True, quiet=True)
    chosen = [it for it in rep.items() if it.key in rep.SMOKE]
    assert [it.key for it in chosen] == list(rep.SMOKE)
    assert {"fig2", "fig3", "fig5", "table1", "table2", "fig4_fig6"} <= set(rep.SMOKE)
    cases = [c for it in chosen for c in it.cases(rn)]
    runs = sum(it.planned(rn) for it in chosen)
    steps = sum(c.size().get("steps") or 0 for c in cases)
    particles = max(c.size()["particles"] for c in cases)
    units = sum(estimate(c).units for c in cases)
    budget = rep.QUICK_BUDGET
    assert runs <= budget["runs"], runs
    assert steps <= budget["steps"], steps
    assert particles <= budget["particles"], particles
    assert units <= budget["units"], f"{units:.3g}"
    # every item runs something, and the long run of Figs. 4 and 6 still goes to t_hat 3.7
    assert all(it.cases(rn) for it in chosen)
    (long,) = next(it for it in chosen if it.key == "fig4_fig6").cases(rn)
    assert long.outputs[-1] == pytest.approx(3.7)


def test_reproduce_says_where_it_writes_and_announces_compiling_once(tmp_path, capsys, monkeypatch):
    # every run compiles a kernel of its own: the reproduction still says so once, and adds
    # up the seconds once at the end
    import numba

    from wenosph import reproduce as rep

    real = rep.engine.run

    def compiling_run(case, progress=None):
        numba.njit(cache=False)(lambda x: x + 1)(1)  # a new function: compiled on this call
        return real(case, progress)

    monkeypatch.setattr(rep.engine, "run", compiling_run)
    out = tmp_path / "rep"
    assert reproduce(out, quick=True, only=["fig3"], quiet=False) == 0
    text = capsys.readouterr().out
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert lines[0].startswith("reproduce: 1 item at low") and f"into {out}/" in lines[0], lines[0]
    assert lines[-1] == f"reproduce: done; figures, CSV tables and report.md in {out}/"
    assert text.count("compiling the Numba kernels") == 1, text
    assert text.count("kernels compiled in") == 1, text


def test_reproduce_in_worker_processes_gives_the_serial_tables(tmp_path, monkeypatch):
    # Fig. 3's three runs through prefill's two processes (three compile families, so two
    # run at once); the main process, whose engine.run now fails, only reads them from the
    # cache: the same numbers as one process
    from wenosph import reproduce as rep

    serial, parallel = tmp_path / "serial", tmp_path / "parallel"
    assert reproduce(serial, quick=True, only=["fig3"], quiet=True) == 0

    def refuse(case, progress=None):
        raise AssertionError(f"{case.name} ran in the main process")

    monkeypatch.setattr(rep.engine, "run", refuse)  # the spawned workers import their own
    assert reproduce(parallel, quick=True, only=["fig3"], quiet=True, jobs=2) == 0
    a, b = (list(csv.DictReader((d / "fig3.csv").open())) for d in (serial, parallel))
    assert len(a) == 3 and a == b  # every digit written, and the p error among them
    assert float(a[2]["p_l2_rms"]) > 0
    assert "worker processes of one Numba thread" in (parallel / "report.md").read_text()


def test_compile_families_group_runs_by_their_options_not_their_sizes():
    import engine
    from wenosph.reproduce import family

    def case(**kw):
        return engine.load_case({"problem": "vortex", **kw})

    weno = family(case(reconstruction="weno", resolution=20))
    assert family(case(reconstruction="weno", resolution=40, alpha=0.6)) == weno
    assert family(case(reconstruction="muscl", resolution=20)) != weno
    assert family(case(reconstruction="weno", resolution=20, viscosity=1e-3)) != weno


def test_reproduce_rejects_a_job_count_below_one(tmp_path, capsys):
    argv = ["reproduce", "--quick", "--only", "fig3", "--jobs", "0", "--out", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--jobs" in err and "at least 1" in err


def test_reproduce_rejects_unknown_items(tmp_path, capsys):
    assert reproduce(tmp_path, quick=True, only=["fig9"], quiet=True) == 2
    assert "fig9" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--help"], ["run", "--help"], ["reproduce", "--help"]])
def test_help(argv):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 0


def test_reproduce_quick_acoustic_item(tmp_path):
    # the acoustic pulse through the paper's reproduction (quick: L/dx 16-32, t_hat 2)
    out = tmp_path / "rep"
    assert reproduce(out, quick=True, only=["acoustic"], quiet=True) == 0
    report = (out / "report.md").read_text()
    assert "acoustic pulse" in report and "halved" in report
    for f in ("acoustic_convergence.png", "acoustic_amplitude.png", "acoustic_profiles.png"):
        assert (out / f).stat().st_size > 0, f
    rows = (out / "acoustic.csv").read_text().splitlines()
    assert len(rows) == 1 + 7 * 3  # header, seven series x three resolutions


def test_reproduce_shows_one_overall_progress_bar(tmp_path, capsys):
    out = tmp_path / "rep"
    assert reproduce(out, quick=True, only=["fig3"], quiet=False) == 0
    err = capsys.readouterr().err
    bars = [line for line in err.replace("\r", "\n").splitlines() if "%|" in line]
    # one bar over the item's three runs (before: one bar per run, named after the run)
    assert bars and all(line.startswith("reproduce:") for line in bars), bars[:5]
    assert "| 3/3 runs" in bars[-1] and bars[-1].startswith("reproduce: 100%")


def test_the_first_compilation_is_announced_and_timed():
    import numba

    from wenosph.kernels import compile_notice

    said = []

    @numba.njit(cache=False)
    def fresh(x):  # never compiled before: its first call compiles
        return x + 1

    with compile_notice(said.append) as notice:
        notice.begin("case-a")
        assert fresh(1) == 2
        notice.report()
        notice.begin("case-b")
        assert fresh(2) == 3  # compiled already: nothing to say
        notice.report()
    assert len(said) == 2, said
    assert said[0].startswith("case-a: compiling the Numba kernels")
    assert said[1].startswith("case-a: kernels compiled in") and said[1].endswith("from now on)")


@pytest.mark.slow
def test_reproduce_quick_blast_item(tmp_path):
    # the blast wave through the reproduction (quick: L/dx 20-28, 11 + 2 + 8 series; about
    # 3 minutes on 2 cores, hence on demand: `pytest -m slow`)
    out = tmp_path / "rep"
    assert reproduce(out, quick=True, only=["blast"], quiet=True) == 0
    report = (out / "report.md").read_text()
    assert "blast wave" in report and "self-convergence" in report
    for f in ("blast_convergence.png", "blast_scatter.png", "blast_map.png"):
        assert (out / f).stat().st_size > 0, f
    rows = (out / "blast.csv").read_text().splitlines()
    assert len(rows) == 1 + 11 * 3  # header, eleven series x three resolutions
