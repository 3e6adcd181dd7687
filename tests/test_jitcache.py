"""Numba's cache of the engine's kernels is invalidated by a change anywhere in the engine's
code (engine/_jitcache.py), not only in the kernel's own file."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import engine
from engine._jitcache import code_digest, covered, in_engine

ENGINE = Path(engine.__file__).resolve().parent

HELPER = '''"""A helper another file's kernel inlines."""
from numba import njit


@njit(inline="always")
def value():
    """Its docstring."""
    return {v}  # a comment
'''
KERNEL = """from numba import njit

from ._probe_helper import value


@njit(cache=True)
def probe():
    return value()
"""
RUN = (
    "import engine.numerics._probe_kernel as k; s = k.probe.stats; "
    "print(k.probe(), sum(s.cache_hits.values()), sum(s.cache_misses.values()))"
)


def _copy_engine(tmp: Path) -> Path:
    dst = tmp / "engine"
    shutil.copytree(ENGINE, dst, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def test_digest_follows_every_change_to_the_package(tmp_path):
    # any byte of any engine file, prose included (a '#' or a triple quote inside a string
    # literal cannot be told from prose by a pattern, so nothing is left out); nothing else
    root = _copy_engine(tmp_path)
    d0 = code_digest(root)
    f = root / "numerics" / "kernel.py"
    text = f.read_text()
    for edited in (
        text.replace('"""', '"""Edited prose. ', 1),
        text + "\n# a comment\n",
        text + "\nC = '#'\n",
    ):
        f.write_text(edited)
        code_digest.cache_clear()
        assert code_digest(root) != d0
    f.write_text(text)
    (tmp_path / "elsewhere.py").write_text("X = 1\n")  # outside the package: not in it
    code_digest.cache_clear()
    assert code_digest(root) == d0
    code_digest.cache_clear()
    assert in_engine(engine.__file__) and not in_engine(__file__)
    assert covered(engine.__file__) and covered(__file__)  # this checkout's tests
    assert not covered(str(tmp_path / "elsewhere.py"))


def test_a_change_in_an_inlined_helper_recompiles_the_kernel(tmp_path):
    # Numba alone would load the kernel from its cache after the helper's file changed (its
    # stamp is the kernel's own file) and print 1.0 again
    root = _copy_engine(tmp_path)
    helper = root / "numerics" / "_probe_helper.py"
    helper.write_text(HELPER.format(v="1.0"))
    (root / "numerics" / "_probe_kernel.py").write_text(KERNEL)
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    env.pop("NUMBA_CACHE_DIR", None)  # the copy's own __pycache__

    def run():
        out = subprocess.run(
            [sys.executable, "-c", RUN], env=env, cwd=tmp_path, capture_output=True, text=True
        )
        assert out.returncode == 0, out.stderr
        value, hits, misses = out.stdout.split()
        return float(value), int(hits), int(misses)

    assert run() == (1.0, 0, 1)  # compiled and cached
    assert run() == (1.0, 1, 0)  # loaded from the cache
    helper.write_text(HELPER.format(v="2.0"))
    assert run() == (2.0, 0, 1)  # the helper changed: recompiled
    assert run() == (2.0, 1, 0)  # and cached again


BOUND = """
import engine
from engine.numerics.layer import rsph
spec = {"problem": "shock_tube", "resolution": 16, "outputs": [0.01], "reconstruction": "muscl",
        "riemann": "hllc", "viscosity": 1e-4}
engine.run(engine.load_case(spec))
k = rsph._pair_terms_vector
print(sum(k.stats.cache_hits.values()), sum(k.stats.cache_misses.values()),
      [str(t) for t in k.signatures[0][2:6]])
"""


def test_a_loop_bound_to_its_physics_is_loaded_from_the_cache():
    """A pair loop specialised on physics values (HLLC, laminar viscosity) is an ordinary cached
    signature: a second process loads it from the cache the first one left, compiling nothing
    (a first-class function argument would be compiled again in every process)."""
    env = dict(os.environ, PYTHONPATH=str(ENGINE.parent))
    runs = [
        subprocess.run(
            [sys.executable, "-c", BOUND], env=env, capture_output=True, text=True, check=True
        ).stdout.split(maxsplit=2)
        for _ in range(2)
    ]
    hits, misses, types = runs[1]
    assert int(hits) >= 1 and int(misses) == 0, runs
    assert "HLLC" in types and "Laminar" in types, types
