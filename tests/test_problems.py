"""Every registered problem through every generic path: schema, run, files, plots, service.

Nothing here names a built-in problem: a new module under ``engine/problems/`` is covered by
these tests as soon as it exists (its ``example`` case is what runs). The last tests register a
problem written in this file - a free stream in a periodic box - at run time, as a researcher's
own module would be, and follow it through the same paths.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from typing import Literal

import numpy as np
import pytest
from fastapi.testclient import TestClient
from matplotlib.image import imread
from pydantic import Field

import engine
from engine import problems as registry
from engine.boundary import Periodic
from engine.particles import Box, Fluid
from engine.problems import Description, FlowProblem, PlotSpec
from engine.setup import Setup
from engine.spec import FlowCase
from service.app import create_app
from service.settings import Settings
from wenosph.output.files import write_result
from wenosph.output.hdf5 import read_h5md
from wenosph.output.plots import figures_for

NAMES = registry.names()


def example(name: str, **over):
    p = registry.get(name)
    return engine.load_case({"problem": name, **p.example, **over})


@pytest.fixture(scope="module")
def results():
    """Each problem's example, run once for the module."""
    return {name: engine.run(example(name)) for name in NAMES}


def test_registry_has_the_built_in_problems_and_refuses_duplicates():
    assert {"acoustic_pulse", "reconstruction", "vortex"} <= set(NAMES)
    with pytest.raises(ValueError, match="already registered"):
        registry.register(type(registry.get("vortex"))())
    with pytest.raises(ValueError, match="reserved"):
        p = FreeStream()
        p.name = "study"
        registry.register(p)
    with pytest.raises(KeyError, match="unknown problem 'nope'"):
        registry.get("nope")


@pytest.mark.parametrize("name", NAMES)
def test_schema_and_protocol(name):
    p = registry.get(name)
    schema = engine.case_schema(name)
    assert schema["properties"]["problem"]["const"] == name
    assert p.resolution_key in schema["properties"]
    assert p.primary_error in p.norms.values()
    assert p.example, "a problem gives an example case"
    case = example(name)
    assert case.problem == name and case.dx > 0
    size = case.size()
    assert size["particles"] > 0 and size["steps"] >= 0
    d = p.describe(case)
    assert d.problem == name and d.dimension == 2 and len(d.extent) == 4
    assert p.primary_error in d.observables


@pytest.mark.parametrize("name", NAMES)
def test_example_runs_and_describes_what_it_writes(name, results):
    p = registry.get(name)
    r = results[name]
    assert math.isfinite(r.summary[p.primary_error])
    assert r.table and all(p.resolution_key in row for row in r.table)
    snap = r.snapshots[-1]
    d = p.describe(r.case)
    for field in d.fields:
        assert field in snap.fields, field
    for spec in d.plots:
        # a history plot draws a probe's series, the others a snapshot's field
        assert spec.field in (r.history if spec.kind == "history" else snap.fields), spec
    for k in snap.observables:
        assert k in d.observables, f"observable {k!r} is not described"
    json.dumps(r.to_dict(), allow_nan=False)


@pytest.mark.parametrize("name", NAMES)
def test_files_and_plots_through_the_generic_writers(name, results, tmp_path):
    r = results[name]
    files = write_result(r, tmp_path)
    assert {"result.json", "result.h5", "result.xdmf", "table.csv", "table.json"} <= set(files)
    d = read_h5md(tmp_path / "result.h5")
    assert "fluid" in d["particles"]
    for k, v in d["particles"]["fluid"].items():
        assert v.shape[0] == len(r.snapshots), k
    ET.parse(tmp_path / "result.xdmf")  # well-formed XML
    desc = registry.get(name).describe(r.case)
    for spec in desc.plots:
        img = imread(tmp_path / f"{spec.stem}.png", format="png")
        assert img.shape[0] > 0 and img.shape[1] > 0


@pytest.mark.parametrize("name", NAMES)
def test_a_study_of_each_problem(name, tmp_path):
    p = registry.get(name)
    v = p.example[p.resolution_key]
    study = engine.load_case(
        {
            "problem": "study",
            "name": f"s-{name}",
            "base": {"problem": name, **p.example},
            "values": [v, v + 4],
        }
    )
    res = engine.run(study)
    assert res.summary["error"] == p.primary_error
    assert [row[p.resolution_key] for row in res.table] == [v, v + 4]
    assert math.isfinite(res.table[-1]["order"])
    assert "convergence" in figures_for(res)


@pytest.mark.parametrize("name", NAMES)
def test_each_problem_is_a_service_process(name, tmp_path):
    settings = Settings(data_dir=tmp_path, workers=0)
    with TestClient(create_app(settings)) as c:
        ids = [q["id"] for q in c.get("/processes").json()["processes"]]
        assert name in ids
        proc = c.get(f"/processes/{name}").json()
        p = registry.get(name)
        assert p.resolution_key in proc["inputs"]
        assert proc["title"] == p.title
        r = c.post(f"/processes/{name}/execution", json={"inputs": p.example})
        assert r.status_code == 201, r.text
        assert r.json()["status"] == "accepted"


# ---- a problem of one's own -------------------------------------------------------------------


class FreeStreamCase(FlowCase):
    """A uniform flow in a periodic box: the state must stay uniform (free-stream preservation)."""

    problem: Literal["free_stream"]
    resolution: int = Field(ge=20, le=200, description="particles per side")
    u: float = Field(0.02, ge=-0.5, le=0.5, description="x velocity")
    w: float = Field(-0.01, ge=-0.5, le=0.5, description="z velocity")

    @property
    def dx(self) -> float:
        return 1.0 / self.resolution


class FreeStream(FlowProblem):
    name = "free_stream"
    title = "Free stream in a periodic box (a test of the plug-in seam)"
    Case = FreeStreamCase
    primary_error = "v_linf"
    norms = {"rms": "v_linf"}
    example = {"resolution": 20, "outputs": [0.0, 0.05]}

    def build(self, case):
        g = case.dx * (np.arange(case.resolution) + 0.5)
        X, Z = np.meshgrid(g, g, indexing="ij")
        x, z = X.ravel(), Z.ravel()
        one = np.ones_like(x)
        return Setup(
            x,
            z,
            one * case.dx**2,
            one,
            case.u * one,
            case.w * one,
            x.size,
            2 * case.dx,
            Fluid(1.0, 1.0),
            Periodic(1.0, 1.0),
        )

    def exact(self, case, x, z, t):
        return {"vx": np.full(np.shape(x), case.u)}

    def diagnostics(self, case, v):
        return {}, {"v_linf": float(np.max(np.hypot(v.vx - case.u, v.vz - case.w)))}

    def describe(self, case):
        return Description(
            problem=self.name,
            title=self.title,
            box=Box(1.0, 1.0),
            extent=(0, 0, 1, 1),
            fields={},
            observables={
                "v_linf": "max |v - v_inf|",
                "mass": "",
                "momentum_x": "",
                "momentum_z": "",
                "fallbacks": "",
            },
            plots=(PlotSpec("vx_map", "map", "vx", "vx"),),
        )

    def size(self, case):
        return {"particles": case.resolution**2, "steps": 10}


@pytest.fixture
def free_stream():
    registry.register(FreeStream())
    yield registry.get("free_stream")
    registry.unregister("free_stream")


@pytest.mark.parametrize(
    "spec", [dict(reconstruction="weno"), dict(reconstruction="muscl"), dict(scheme="sph")]
)
def test_a_problem_registered_at_run_time_runs_everywhere(free_stream, spec, tmp_path):
    case = engine.load_case({"problem": "free_stream", **free_stream.example, **spec})
    r = engine.run(case)
    # free-stream preservation: a uniform state is a discrete steady state of every scheme on a
    # periodic lattice (each particle's neighbourhood is the same); only round-off may appear
    assert r.summary["v_linf"] < 1e-14
    f = r.snapshots[-1].fields
    assert np.abs(f["rho"] - 1.0).max() < 1e-14
    # the particles moved with the stream (Lagrangian), wrapped into the box
    moved = r.snapshots[-1].fields["x"] - r.snapshots[0].fields["x"]
    assert np.abs(moved).max() > 0
    files = write_result(r, tmp_path)
    assert "vx_map.png" in files and "result.h5" in files
    with TestClient(create_app(Settings(data_dir=tmp_path / "svc", workers=0))) as c:
        assert "free_stream" in [q["id"] for q in c.get("/processes").json()["processes"]]
        post = c.post("/processes/free_stream/execution", json={"inputs": free_stream.example})
        assert post.status_code == 201, post.text
        bad = c.post("/processes/free_stream/execution", json={"inputs": {"resolution": 3}})
        assert bad.status_code == 422 and "resolution" in bad.text


def test_an_unregistered_problem_is_unknown_again():
    with pytest.raises(engine.CaseError, match="unknown problem 'free_stream'"):
        engine.load_case({"problem": "free_stream", "resolution": 20})
