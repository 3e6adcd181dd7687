"""Case validation: bad specs are rejected with a message naming the key and the range."""

import pytest

from engine import CaseError, case_hash, case_schema, load_case


def err(spec) -> CaseError:
    with pytest.raises(CaseError) as e:
        load_case(spec)
    return e.value


@pytest.mark.parametrize(
    "spec, key, words",
    [
        ({"problem": "reconstruction", "n": 0}, "n", ["greater than or equal to 9"]),
        ({"problem": "reconstruction", "n": -5}, "n", ["[9, 2000]"]),
        ({"problem": "reconstruction", "n": 20, "fit": "lsq"}, "fit", ["'csph'", "'mls'"]),
        (
            {"problem": "reconstruction", "n": 20, "perturbation": 0.5},
            "perturbation",
            ["less than 0.5"],
        ),
        ({"problem": "reconstruction"}, "n", ["missing"]),
        ({"problem": "reconstruction", "n": 20, "colour": 1}, "colour", ["unknown key"]),
        ({"problem": "reconstruction", "n": "many"}, "n", ["integer"]),
        ({}, "problem", ["missing"]),
        ({"problem": "tsunami"}, "problem", ["unknown problem"]),
    ],
)
def test_reconstruction_bad_specs(spec, key, words):
    e = err(spec)
    keys = [k for k, _ in e.errors]
    assert key in keys, e.errors
    msg = dict(e.errors)[key]
    for w in words:
        assert w in msg, msg
    assert key in str(e)


@pytest.mark.parametrize(
    "override, key, word",
    [
        ({"scheme": "fvm"}, "scheme", "'rsph'"),
        ({"resolution": -20}, "resolution", "[4, 1000]"),
        ({"cfl": 0.0}, "cfl", "[0.0001, 1.0]"),
        ({"cfl": 5e-324}, "cfl", "[0.0001, 1.0]"),
        ({"c0": 5e-324}, "c0", "[0.001, 1000.0]"),
        ({"cfl": 1.5}, "cfl", "less than or equal to 1"),
        ({"outputs": [-0.1]}, "outputs[0]", "[0, 100]"),
        ({"outputs": [0.37, 0.2]}, "outputs[1]", "increasing"),
        ({"reconstruction": "eno"}, "reconstruction", "'weno'"),
        ({"transport": "shifted"}, "transport", "'eulerian'"),
        ({"verlet_skin": -0.1}, "verlet_skin", "greater than or equal to 0"),
        ({"verlet_skin": 2.0}, "verlet_skin", "less than or equal to 1"),
    ],
)
def test_vortex_bad_specs(override, key, word):
    spec = {"problem": "vortex", "resolution": 20, **override}
    e = err(spec)
    d = dict(e.errors)
    assert key in d, e.errors
    assert word in d[key], d[key]


def test_study_errors_name_the_run():
    e = err(
        {
            "problem": "study",
            "base": {"problem": "reconstruction"},
            "values": [20, 40],
            "series": [{"label": "a", "overrides": {"fit": "nope"}}],
        }
    )
    assert "series[0].fit" in dict(e.errors)
    e = err({"problem": "study", "base": {"problem": "vortex"}, "values": [40, 20]})
    assert "values" in dict(e.errors)


def test_good_cases_and_files(tmp_path):
    c = load_case({"problem": "vortex", "resolution": 20})
    assert c.scheme == "rsph" and c.reconstruction == "weno" and c.outputs == (0.37,)
    assert c.size()["fluid"] == 1257  # docs/architecture.md's size table
    assert c.size()["particles"] > c.size()["fluid"]  # dummies count toward the budget
    p = tmp_path / "my-case.toml"
    p.write_text('problem = "reconstruction"\nn = 16\n')
    c2 = load_case(p)
    assert c2.name == "my-case" and c2.n == 16
    p.write_text("problem = [")
    with pytest.raises(CaseError, match="TOML"):
        load_case(p)
    # the hash ignores the name and sees every other key
    a = load_case({"problem": "reconstruction", "n": 16, "name": "a"})
    b = load_case({"problem": "reconstruction", "n": 16, "name": "b"})
    c3 = load_case({"problem": "reconstruction", "n": 16, "fit": "mls"})
    assert case_hash(a) == case_hash(b) != case_hash(c3)
    assert "resolution" in case_schema("vortex")["properties"]


def test_case_is_frozen():
    c = load_case({"problem": "reconstruction", "n": 16})
    with pytest.raises(Exception):  # noqa: B017 - pydantic's frozen-instance error
        c.n = 32


def test_every_case_file_validates():
    from pathlib import Path

    files = sorted((Path(__file__).resolve().parents[1] / "cases").glob("*.toml"))
    assert len(files) >= 12
    for f in files:
        case = load_case(f)
        assert case.name and case.size()["particles"] > 0, f
