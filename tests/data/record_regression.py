"""Record tests/data/regression.json: the summaries that tests/test_regression.py holds fixed.

    python tests/data/record_regression.py            # every case (about 10 minutes on 2 cores)

Each entry is a case (its spec, complete) and the summary numbers of its run. The cases cover
every problem that steps in time at a small size and every path of the schemes' pair passes
(each reconstruction, transport, divergence form, stencil choice, degree, fit and dissipation),
plus the reconstruction study. Run it only when a change of the numerics is intended, and say so
in the commit: the test exists to show that a restructuring changed nothing but round-off.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

import engine  # noqa: E402

VORTEX = {
    "sph_alpha005": {"scheme": "sph", "alpha": 0.05},
    "sph_alpha06_notensile": {"scheme": "sph", "alpha": 0.6, "tensile": False},
    "constant_lagrangian": {"reconstruction": "constant"},
    "constant_eulerian": {"reconstruction": "constant", "transport": "eulerian"},
    "muscl_minmod_lagrangian": {"reconstruction": "muscl"},
    "muscl_vanleer_eulerian": {
        "reconstruction": "muscl",
        "limiter": "vanleer",
        "transport": "eulerian",
    },
    "muscl_renormalised": {"reconstruction": "muscl", "divergence": "renormalised"},
    "weno_lagrangian": {"reconstruction": "weno"},
    "weno_eulerian": {"reconstruction": "weno", "transport": "eulerian"},
    "weno_mls_lagrangian": {"reconstruction": "weno", "fit": "mls"},
    "weno_full_form": {"reconstruction": "weno", "csph_form": "full"},
    "weno_shifting": {"reconstruction": "weno", "transport": "shifting"},
    "weno_regularised": {"reconstruction": "weno", "transport": "regularised"},
    "weno_maxspeed": {"reconstruction": "weno", "riemann_speed": "max"},
    "weno_central": {"reconstruction": "weno", "weno_stencils": "central"},
    "weno_adaptive": {"reconstruction": "weno", "weno_stencils": "adaptive"},
    "weno_adaptive_sensor_renormalised": {
        "reconstruction": "weno",
        "weno_stencils": "adaptive",
        "riemann_dissipation": "sensor",
        "divergence": "renormalised",
    },
    "weno_nodissipation": {"reconstruction": "weno", "riemann_dissipation": "none"},
    "weno_degree1": {"reconstruction": "weno", "degree": 1},
    "weno_degree3_corrected3": {
        "reconstruction": "weno",
        "degree": 3,
        "divergence": "corrected3",
        "weno_stencils": "adaptive",
        "riemann_dissipation": "sensor",
    },
    "constant_corrected1": {"reconstruction": "constant", "divergence": "corrected1"},
}

FLOWS = {
    "sph": {"scheme": "sph", "alpha": 0.05},
    "constant": {"reconstruction": "constant"},
    "constant_eulerian": {"reconstruction": "constant", "transport": "eulerian"},
    "muscl": {"reconstruction": "muscl"},
    "muscl_vanleer": {"reconstruction": "muscl", "limiter": "vanleer"},
    "weno": {"reconstruction": "weno"},
    "weno_eulerian": {"reconstruction": "weno", "transport": "eulerian"},
}


def cases() -> dict[str, dict]:
    out = {}
    for name, o in VORTEX.items():
        out[f"vortex/{name}/20"] = {"problem": "vortex", "resolution": 20, "outputs": [0.37], **o}
    for name in ("sph_alpha005", "muscl_minmod_lagrangian", "weno_lagrangian", "weno_eulerian"):
        o = VORTEX[name]
        out[f"vortex/{name}/40"] = {"problem": "vortex", "resolution": 40, "outputs": [0.37], **o}
    for name, o in FLOWS.items():
        out[f"acoustic_pulse/{name}/20"] = {
            "problem": "acoustic_pulse",
            "resolution": 20,
            "outputs": [1.0, 2.0],
            **o,
        }
        out[f"blast_wave/{name}/24"] = {
            "problem": "blast_wave",
            "resolution": 24,
            "outputs": [0.5, 1.0],
            **o,
        }
    for fit in ("csph", "mls"):
        for layout in ("lattice", "perturbed"):
            out[f"reconstruction/{fit}_{layout}/40"] = {
                "problem": "reconstruction",
                "n": 40,
                "fit": fit,
                "layout": layout,
            }
    return out


def numbers(result) -> dict:
    """The run's numbers: every finite float or int of its summary and of its table rows."""
    keep = {}
    rows = [result.summary] + list(result.table or [])
    for k, row in enumerate(rows):
        for key, v in row.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                continue
            if key.endswith("seconds") or "time" in key or key in ("neighbours_mean",):
                continue
            keep[f"{k}.{key}"] = v
    return keep


def main() -> None:
    out = {}
    for name, spec in cases().items():
        print(name, flush=True)
        out[name] = {"spec": spec, "numbers": numbers(engine.run(engine.load_case(spec)))}
    (HERE / "regression.json").write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
