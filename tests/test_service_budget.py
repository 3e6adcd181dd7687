"""What a job may cost: refused before it runs over the cost budget, stopped at its wall-clock
limit. In-process: the API through TestClient, jobs run by the worker loop.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # starlette's deprecation note about httpx2
    from fastapi.testclient import TestClient

from service_helpers import fast_settings, submit

import engine
from engine import problems as registry
from engine.cost import (
    DEGREE_FACTORS,
    DIVERGENCE_ADD,
    FIT_FACTORS,
    PERIODIC_FACTOR,
    SCHEME_FACTORS,
    estimate,
    scheme_key,
)
from service.app import create_app
from service.settings import Settings
from service.worker import JobWorker

ROOT = Path(__file__).resolve().parents[1]


def test_the_month_long_case_is_refused_with_the_estimate_and_the_limit(tmp_path: Path) -> None:
    """{"resolution": 400, "outputs": [100]} was accepted: 194,000 steps, a month of work."""
    with TestClient(create_app(fast_settings(tmp_path))) as c:
        r = c.post(
            "/processes/vortex/execution", json={"inputs": {"resolution": 400, "outputs": [100]}}
        )
    assert r.status_code == 422, r.text
    body = r.json()
    assert body["field"] == "inputs.resolution" and "WENOSPH_MAX_COST" in body["detail"]
    lim = body["limit"]
    assert lim["name"] == "cost" and lim["limit"] == Settings().max_cost == 1e10
    assert lim["steps"] == 194_739 and lim["particles"] == 522_897
    assert lim["requested"] == pytest.approx(522_897 * 194_739 * SCHEME_FACTORS["rsph weno csph"])
    assert lim["estimatedSeconds"] > 10 * 86400  # days of the reference machine


def test_a_case_within_the_budget_is_accepted_and_a_study_sums_its_runs(tmp_path: Path) -> None:
    study = {"base": {"problem": "vortex", "outputs": [0.37]}, "values": [40, 60, 80]}
    cost = estimate(engine.load_case({"problem": "study", **study}))
    runs = [
        estimate(engine.load_case({"problem": "vortex", "outputs": [0.37], "resolution": v}))
        for v in study["values"]
    ]
    assert cost.units == pytest.approx(sum(r.units for r in runs)) and cost.runs == 3
    assert cost.steps == sum(r.steps for r in runs)
    s = fast_settings(tmp_path, max_cost=0.99 * cost.units, reuse=False)
    with TestClient(create_app(s)) as c:
        r = c.post("/processes/study/execution", json={"inputs": study})
        assert r.status_code == 422 and r.json()["limit"]["name"] == "cost", r.text
        assert r.json()["field"] == "inputs.values"
        smaller = {**study, "values": [40, 60]}
        assert submit(c, "study", smaller)["status"] == "accepted"


@pytest.mark.parametrize("name", registry.names())
def test_cost_is_particles_times_steps_times_the_documented_factor(name) -> None:
    p = registry.get(name)
    variants = [
        {},
        {"scheme": "sph"},
        {"reconstruction": "muscl"},
        {"transport": "eulerian"},
        {"fit": "mls"},
        {"degree": 3},
        {"fit": "mls", "degree": 1},
        {"divergence": "corrected3"},
        {"reconstruction": "muscl", "divergence": "corrected1"},
        {"scheme": "sph", "h_over_dx": 1.41},
        {"reconstruction": "muscl", "h_over_dx": 1.5},
    ]
    for over in variants:
        try:
            case = engine.load_case({"problem": name, **p.example, **over})
        except engine.CaseError:
            continue  # a key this problem does not have
        size = case.size()
        cost = estimate(case)
        if hasattr(case, "scheme"):
            periodic = any(L > 0 for L in p.describe(case).box.lengths)
            f = SCHEME_FACTORS[scheme_key(case)]
            if case.scheme == "rsph" and case.reconstruction == "weno":
                f *= DEGREE_FACTORS[(case.fit, case.degree)]
            if case.scheme == "rsph":
                f += DIVERGENCE_ADD[case.divergence]
            f *= PERIODIC_FACTOR if periodic else 1.0
            f *= getattr(case, "h_over_dx", 2.0) / 2.0  # the water problems' smoothing length
        elif case.problem == "reconstruction":
            f = FIT_FACTORS[case.fit] * DEGREE_FACTORS[(case.fit, case.degree)]
        else:
            f = 1.0
        assert cost.units == pytest.approx(size["particles"] * max(1, size["steps"]) * f)
    # each factor is stated in the service's guarantees (docs/service.md)
    readme = (ROOT / "docs" / "service.md").read_text()
    assert "WENOSPH_MAX_COST" in readme and "WENOSPH_MAX_JOB_SECONDS" in readme
    for key, factor in SCHEME_FACTORS.items():
        assert f"| {key} | {factor:g} |" in readme, key
    for (fit, degree), factor in DEGREE_FACTORS.items():
        assert f"| degree {degree}, {fit} | x {factor:g} |" in readme, (fit, degree)
    for form, add in DIVERGENCE_ADD.items():
        assert f"| divergence {form} | + {add:g} |" in readme, form
    assert "| h_over_dx (the water problems) | x (h / dx) / 2 |" in readme


def test_the_costlier_options_are_priced_higher() -> None:
    # degree 3 and the corrected divergence forms cost several times the paper's scheme per
    # step (docs/performance.md): a budget that ignored them would let such a case run 4x over
    def units(**over):
        return estimate(engine.load_case({"problem": "vortex", "resolution": 40, **over})).units

    base = units(reconstruction="weno")
    assert units(reconstruction="weno", degree=3) > 4 * base
    assert units(reconstruction="weno", degree=1) < base
    assert units(reconstruction="weno", divergence="corrected3") > base
    assert units(reconstruction="weno", divergence="renormalised") == base


def test_every_case_file_of_the_paper_fits_the_default_budget() -> None:
    limit = Settings().max_cost
    for path in sorted((ROOT / "cases").glob("*.toml")):
        assert estimate(engine.load_case(path)).units <= limit, path.name


def test_a_job_over_its_wall_clock_limit_fails_saying_so(tmp_path: Path) -> None:
    s = fast_settings(tmp_path, max_job_seconds=0.5, checkpoint_seconds=0.1, reuse=False)
    with TestClient(create_app(s)) as c:
        job = submit(c, "vortex", {"resolution": 16, "outputs": [5.0]})["jobID"]
        JobWorker(s).loop(max_jobs=1)
        info = c.get(f"/jobs/{job}").json()
    assert info["status"] == "failed", info
    msg = info["message"]
    assert "wall-clock limit of 0.5 s" in msg and "WENOSPH_MAX_JOB_SECONDS" in msg, msg
    assert "step" in msg and "t_hat" in msg  # where it stopped
    assert not (s.checkpoints_dir / job).exists()  # a failed job is not resumed


def test_the_wall_clock_counts_the_attempts_before_a_resume(tmp_path: Path) -> None:
    """A job resumed from its checkpoint has already spent the time recorded there."""
    from wenosph.output.checkpoint import read_checkpoint, write_checkpoint

    s = fast_settings(tmp_path, max_job_seconds=3600, checkpoint_seconds=0.01, reuse=False)
    case = {"resolution": 10, "outputs": [0.05, 0.1]}
    with TestClient(create_app(s)) as c:
        job = submit(c, "vortex", case)["jobID"]
        # a first attempt that saved its state, then was lost
        calls = [0]

        def hook(capture):
            calls[0] += 1
            if calls[0] == 2:
                write_checkpoint(capture(), s.checkpoints_dir / job)

        engine.run(engine.load_case({"problem": "vortex", **case}), checkpoint=hook)
        ckpt = read_checkpoint(s.checkpoints_dir / job)
        ckpt.meta = {"seconds": 3600.5}  # over the limit before this attempt starts
        write_checkpoint(ckpt, s.checkpoints_dir / job)
        JobWorker(s).loop(max_jobs=1)
        info = c.get(f"/jobs/{job}").json()
    assert info["status"] == "failed" and "wall-clock limit of 3600 s" in info["message"], info
    assert "stopped at step 3" in info["message"]  # its first step after the resume at step 2
