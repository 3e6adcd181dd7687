"""A run saved between two steps and resumed ends exactly as the uninterrupted run (item 4).

In-process and fast: every scheme variant of a vortex and the periodic acoustic pulse, saved at
a step between outputs and at the step that lands on an output, written to HDF5 and read back
(wenosph.output.checkpoint), resumed in a fresh simulation; studies resumed between runs and in
the middle of one. The arrays must agree to 1e-12 relative (they agree to the bit: the
neighbour lists are rebuilt from the positions they were built from, see engine.checkpoint).
The kill -9 of a real worker is in test_service_recovery.py.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import engine
from engine.checkpoint import CheckpointMismatch
from engine.problems.base import FlowProblem
from wenosph.output.checkpoint import CheckpointUnreadable, read_checkpoint, write_checkpoint

RTOL = 1e-12
VORTEX = {"problem": "vortex", "resolution": 10, "outputs": [0.05, 0.1]}


def assert_same_run(a: engine.Result, b: engine.Result) -> None:
    """Every field of every snapshot to RTOL (elementwise, no absolute floor), same tables."""
    assert len(a.snapshots) == len(b.snapshots)
    for sa, sb in zip(a.snapshots, b.snapshots, strict=True):
        assert (sa.step, sa.time, sa.t_hat) == (sb.step, sb.time, sb.t_hat)
        assert sa.fields.keys() == sb.fields.keys()
        for k in sa.fields:
            np.testing.assert_allclose(sb.fields[k], sa.fields[k], rtol=RTOL, atol=0, err_msg=k)
        for k, v in sa.observables.items():
            assert sb.observables[k] == pytest.approx(v, rel=RTOL, abs=0, nan_ok=True), k
    assert [r.keys() for r in a.table] == [r.keys() for r in b.table]
    for k in ("steps", "rebuilds", "particles_fluid", "neighbours_mean", "weno_flagged_fraction"):
        if k in a.summary:
            assert a.summary[k] == b.summary[k], k
    for (la, va, ra), (lb, vb, rb) in zip(a.runs, b.runs, strict=True):
        assert (la, va) == (lb, vb)
        assert_same_run(ra, rb)


def saved_at(case: Any, call: int, folder: Path) -> tuple[engine.Result, int]:
    """Run ``case`` whole, saving (to HDF5 in ``folder``) at the ``call``-th checkpoint call."""
    calls = [0]

    def hook(capture) -> None:
        calls[0] += 1
        if calls[0] == call:
            write_checkpoint(capture(), folder)

    return engine.run(case, checkpoint=hook), calls[0]


def scheme_choices() -> list[dict[str, Any]]:
    """Every other value of every enumerated or boolean scheme option, one at a time (a new
    option, with any state it keeps between steps, is covered as soon as it exists)."""
    from engine.schemes.options import SchemeOptions

    out: list[dict[str, Any]] = [{}, {"weno_stencils": "adaptive", "weno_sensor": 0.01}]
    for key, prop in SchemeOptions.model_json_schema()["properties"].items():
        values = prop.get("enum", [True, False] if prop.get("type") == "boolean" else [])
        out += [{key: v} for v in values if v != prop.get("default")]
    # options that need another one are tried with it, not alone (a case with them alone is
    # refused when loaded: tests/test_consistency.py checks that refusal)
    needs = {("riemann_dissipation", "sensor"): {"weno_stencils": "adaptive"}}
    return [{**o, **needs.get(next(iter(o.items()), None), {})} for o in out]


@pytest.mark.parametrize("over", scheme_choices(), ids=lambda o: ",".join(map(str, o.values())))
def test_a_resumed_vortex_is_the_uninterrupted_one(over, tmp_path: Path) -> None:
    case = engine.load_case({**VORTEX, **over})
    whole = engine.run(case)
    # the hook is called after every step: 3 is between outputs, the last lands on the last one
    for call in (3, whole.summary["steps"]):
        folder = tmp_path / f"c{call}"
        hooked, calls = saved_at(case, call, folder)
        assert calls == whole.summary["steps"]
        assert_same_run(whole, hooked)  # saving changes nothing
        ckpt = read_checkpoint(folder)
        assert ckpt.current.step == call
        # the hook runs after the step, before that time's diagnostics
        assert ckpt.current.outputs_done == sum(s.step < call for s in whole.snapshots)
        resumed = engine.run(case, resume=ckpt)
        assert_same_run(whole, resumed)


def test_a_resumed_periodic_run_is_the_uninterrupted_one(tmp_path: Path) -> None:
    case = engine.load_case({"problem": "acoustic_pulse", "resolution": 16, "outputs": [0.3, 0.6]})
    whole = engine.run(case)
    saved_at(case, 2, tmp_path)
    assert_same_run(whole, engine.run(case, resume=read_checkpoint(tmp_path)))


@pytest.mark.parametrize(
    ("study", "call"),
    [
        ({"base": {"problem": "vortex", "outputs": [0.05]}, "values": [8, 10]}, 5),  # in run 2
        ({"base": {"problem": "vortex", "outputs": [0.05]}, "values": [8, 10]}, 2),  # in run 1
        ({"base": {"problem": "reconstruction"}, "values": [16, 20, 24]}, 1),  # between runs
    ],
)
def test_a_resumed_study_is_the_uninterrupted_one(study, call, tmp_path: Path) -> None:
    case = engine.load_case({"problem": "study", **study})
    whole = engine.run(case)
    saved_at(case, call, tmp_path)
    ckpt = read_checkpoint(tmp_path)
    assert ckpt.done or ckpt.current is not None
    resumed = engine.run(case, resume=ckpt)
    assert_same_run(whole, resumed)
    assert [r["order"] for r in resumed.table][1:] == [r["order"] for r in whole.table][1:]


def test_a_checkpoint_of_another_case_is_refused(tmp_path: Path) -> None:
    case = engine.load_case(VORTEX)
    saved_at(case, 2, tmp_path)
    other = engine.load_case({**VORTEX, "cfl": 0.1})
    with pytest.raises(CheckpointMismatch):
        engine.run(other, resume=read_checkpoint(tmp_path))


def test_a_damaged_checkpoint_is_unreadable_not_trusted(tmp_path: Path) -> None:
    saved_at(engine.load_case(VORTEX), 2, tmp_path)
    state = tmp_path / "state.h5"
    state.write_bytes(state.read_bytes()[: state.stat().st_size // 2])
    with pytest.raises(CheckpointUnreadable):
        read_checkpoint(tmp_path)
    with pytest.raises(CheckpointUnreadable):
        read_checkpoint(tmp_path / "none")


@pytest.mark.parametrize(
    "name",
    [n for n in engine.problems.names() if isinstance(engine.problems.get(n), FlowProblem)],
)
def test_every_flow_problem_resumes_as_if_uninterrupted(name, tmp_path: Path) -> None:
    """Generic over the registry: each flow problem's example, saved halfway."""
    p = engine.problems.get(name)
    case = engine.load_case({"problem": name, **p.example})
    whole = engine.run(case)
    assert whole.summary["steps"] >= 2, whole.summary
    saved_at(case, whole.summary["steps"] // 2, tmp_path)
    assert_same_run(whole, engine.run(case, resume=read_checkpoint(tmp_path)))
