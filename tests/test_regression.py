"""The vortex's errors stay what they were before the plug-in redesign of the engine.

``tests/data/vortex_regression.json`` holds the summary of every scheme variant at R/dx 20, 40
and 80, t_hat 0.37, recorded with engine 0.1.0 (commit c4db671, the paper reproduction) before
the engine was rebuilt around problems, boundaries and schemes as plug-ins. The redesign was to
change nothing but round-off: the issue allowed 1 %, the new engine reproduced every number to
about 1e-14 relative. The assertion is 1e-6: far above round-off (so a reordered sum or another
compiler does not trip it), far below any change of the numerics a user could see.

R/dx 20 for every variant and R/dx 40 for all but the MLS ones run in the default suite (about a
minute together); the rest (``pytest -m slow``) takes about 25 minutes on 2 cores.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import engine

DATA = json.loads((Path(__file__).parent / "data" / "vortex_regression.json").read_text())
REL = 1e-6
KEYS = ("p_l2_rms", "p_linf", "rho_l2_rms", "v_l2_rms")


def _cases():
    for name in DATA:
        for n in ("20", "40", "80"):
            slow = n == "80" or (n == "40" and "mls" in name)
            marks = [pytest.mark.slow] if slow else []
            yield pytest.param(name, int(n), marks=marks, id=f"{name}-{n}")


@pytest.mark.parametrize(("name", "n"), list(_cases()))
def test_vortex_errors_unchanged_by_the_redesign(name, n):
    ref = DATA[name][str(n)]
    spec = {"problem": "vortex", "resolution": n, "outputs": [0.37], **DATA[name]["overrides"]}
    s = engine.run(engine.load_case(spec)).summary
    assert s["steps"] == ref["steps"]
    for k in KEYS:
        assert s[k] == pytest.approx(ref[k], rel=REL), (k, s[k], ref[k])
    # totals: the mass to round-off, momenta (zero by symmetry) to round-off of the mass
    assert s["mass"] == pytest.approx(ref["mass"], rel=1e-12)
    for k in ("momentum_x", "momentum_z"):
        assert abs(s[k] - ref[k]) <= 1e-13 * ref["mass"], k
