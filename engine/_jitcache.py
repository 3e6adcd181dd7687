"""Numba's on-disk cache, invalidated by a change anywhere in the engine's code.

Numba keys a cached kernel by its own source file alone (its content's hash, in Numba 0.68):
a change to a helper it inlines or calls from another file, or to a constant it reads from
one, leaves the kernel's cache entry valid, and the next run loads the old machine code. Here
nearly every kernel inlines helpers of other modules (`engine.numerics.simd`, `kernel`,
`riemann`, ...), so after a `git pull` or an edit a run could compute with code that is no
longer in the tree, silently.

Importing this module (the first thing ``import engine`` does, before any kernel is defined)
puts three cache locators in front of Numba's own. They place the cache where Numba's would
(``NUMBA_CACHE_DIR`` if set, else the ``__pycache__`` beside the source, else the user-wide
cache), for the engine's own files and, in a source checkout, for the kernels of its ``tests``
and ``bench`` folders (which call the engine's helpers too), but their source stamp is one
digest of every ``.py`` file of the engine package (plus the kernel's own file, outside the
package): any change to the engine's files, prose included, recompiles every engine kernel
once (about 70 s on 2 cores). Leaving docstrings and comments out of the digest was tried: a
regular expression cannot tell a ``#`` or a triple quote inside a string from prose, and
Numba keys a kernel's cache entry by its code's bytecode, not its constants, so a missed
change would go unseen; the syntax trees without docstrings cost 0.3 s an import; and a
docstring edit that moves lines recompiles the kernels below it anyway (their first line is in
the cache entry's name). The digest is computed once a process (a few milliseconds). The
locators are Numba's own classes with one method replaced (``numba.core.caching``); if a Numba
lacks them, the engine keeps Numba's behaviour and warns. ``NUMBA_CACHE_LOCATOR_CLASSES``, if
set, replaces every locator list, this one included.
"""

from __future__ import annotations

import functools
import hashlib
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent

#: folders beside the package whose kernels call the engine's helpers, in a source checkout
#: (the package's parent holds pyproject.toml; not in an installed site-packages)
NEIGHBOURS = (
    tuple(ROOT.parent / d for d in ("tests", "bench"))
    if (ROOT.parent / "pyproject.toml").is_file()
    else ()
)


@functools.lru_cache(maxsize=4)
def code_digest(root: Path = ROOT) -> str:
    """SHA-256 of the Python files under ``root`` (the engine package), with their paths
    relative to it."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode() + b"\0")
        h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()


def _resolved(py_file: str) -> Path | None:
    try:
        return Path(py_file).resolve()
    except (OSError, ValueError):
        return None


def in_engine(py_file: str) -> bool:
    """Whether ``py_file`` is one of the engine package's own files."""
    p = _resolved(py_file)
    return p is not None and p.is_relative_to(ROOT)


def covered(py_file: str) -> bool:
    """Whether the kernels of ``py_file`` get the engine's stamp: the engine's files, and
    those of the checkout's tests and bench folders (when the package sits in a checkout)."""
    p = _resolved(py_file)
    if p is None:
        return False
    return p.is_relative_to(ROOT) or any(p.is_relative_to(d) for d in NEIGHBOURS if d.is_dir())


def _install() -> bool:
    try:
        from numba.core import caching

        def named(name):  # public in recent Numbas, with a leading underscore before
            return getattr(caching, name, None) or getattr(caching, "_" + name)

        stock = tuple(
            named(n)
            for n in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")
        )
        classes = named("CacheImpl")._locator_classes
    except (ImportError, AttributeError):
        return False
    if any(getattr(c, "_wenosph", False) for c in classes):
        return True
    ours = []
    for base in stock:

        class EngineLocator(base):  # one per stock class: the same place, another stamp
            _wenosph = True

            def get_source_stamp(self):
                own = None if in_engine(self._py_file) else super().get_source_stamp()
                return ("wenosph-engine-code", code_digest(), own)

            @classmethod
            def from_function(cls, py_func, py_file):
                if not covered(py_file):
                    return None
                return super().from_function(py_func, py_file)

        EngineLocator.__name__ = EngineLocator.__qualname__ = f"Engine{base.__name__}"
        ours.append(EngineLocator)
    classes[:0] = ours
    return True


if not _install():
    warnings.warn(
        "this Numba has no numba.core.caching locators to extend: a cached engine kernel is "
        "invalidated only when its own file changes (delete the engine's __pycache__ after "
        "changing the code)",
        RuntimeWarning,
        stacklevel=2,
    )
