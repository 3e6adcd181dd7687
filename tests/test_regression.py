"""Every recorded result stays what it was: restructuring the engine changes nothing but round-off.

Two records, each a run's summary (and table) numbers:

* ``tests/data/vortex_regression.json`` - every scheme variant of the paper's vortex at R/dx 20,
  40 and 80, t_hat 0.37, recorded with engine 0.1.0 (the paper reproduction), before the engine
  was rebuilt around problems, boundaries and schemes as plug-ins;
* ``tests/data/regression.json`` (``tests/data/record_regression.py``) - every problem that
  steps in time at a small size and every path of the schemes' pair passes (each
  reconstruction, transport, divergence form, stencil choice, degree, fit, wave speed and
  dissipation), and the reconstruction study, recorded before the pair layer
  (engine/numerics/layer) took the pair passes out of the schemes.

The assertion is 1e-12 relative (and, for a number that should vanish, 1e-13 of the run's mass
or of the largest number of its kind): far above the round-off a different compiler or vector
width could bring, far below any change of the numerics. The restructurings kept every state
bit for bit on the machine that recorded them.

The smallest sizes run in the default suite (about two minutes with the kernels compiled); the
rest with ``pytest -m slow``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

import engine

DATA = Path(__file__).parent / "data"
VORTEX = json.loads((DATA / "vortex_regression.json").read_text())
RECORD = json.loads((DATA / "regression.json").read_text())
REL = 1e-12
KEYS = ("p_l2_rms", "p_linf", "rho_l2_rms", "v_l2_rms")
#: summary numbers that are zero up to round-off (their size is round-off, not a result)
ROUND_OFF = ("momentum_x", "momentum_z")


def _vortex_cases():
    for name in VORTEX:
        for n in ("20", "40", "80"):
            marks = [pytest.mark.slow] if n != "20" else []
            yield pytest.param(name, int(n), marks=marks, id=f"{name}-{n}")


@pytest.mark.parametrize(("name", "n"), list(_vortex_cases()))
def test_vortex_errors_unchanged(name, n):
    ref = VORTEX[name][str(n)]
    spec = {"problem": "vortex", "resolution": n, "outputs": [0.37], **VORTEX[name]["overrides"]}
    s = engine.run(engine.load_case(spec)).summary
    assert s["steps"] == ref["steps"]
    for k in KEYS:
        assert s[k] == pytest.approx(ref[k], rel=REL), (k, s[k], ref[k])
    assert s["mass"] == pytest.approx(ref["mass"], rel=REL)
    for k in ROUND_OFF:
        assert abs(s[k] - ref[k]) <= 1e-13 * ref["mass"], k


def _record_cases():
    for name, entry in RECORD.items():
        slow = entry["spec"].get("resolution", 0) >= 40 and entry["spec"]["problem"] == "vortex"
        yield pytest.param(name, marks=[pytest.mark.slow] if slow else [], id=name)


def _numbers(result) -> dict:
    import sys

    sys.path.insert(0, str(DATA))
    try:
        from record_regression import numbers
    finally:
        sys.path.pop(0)
    return numbers(result)


@pytest.mark.parametrize("name", list(_record_cases()))
def test_recorded_numbers_unchanged(name):
    entry = RECORD[name]
    got = _numbers(engine.run(engine.load_case(entry["spec"])))
    want = entry["numbers"]
    assert set(got) == set(want), set(got) ^ set(want)
    scale = {k.split(".", 1)[0]: abs(v) for k, v in want.items() if k.endswith(".mass")}
    bad = []
    for key, ref in want.items():
        value = got[key]
        if key.split(".", 1)[1] in ROUND_OFF:
            ok = abs(value - ref) <= 1e-13 * scale.get(key.split(".", 1)[0], 1.0)
        elif isinstance(ref, float) and math.isnan(ref):
            ok = isinstance(value, float) and math.isnan(value)
        else:
            ok = value == pytest.approx(ref, rel=REL, abs=0.0)
        if not ok:
            bad.append((key, value, ref))
    assert not bad, bad
