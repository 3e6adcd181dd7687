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
cache), and only for the engine's own files, but their source stamp is one digest of every
``.py`` file of the package: any change to the code invalidates every engine kernel, which
then recompiles once (about 70 s on 2 cores). Docstrings and comments are left out of the
digest (triple-quoted strings and ``#`` to the end of a line, removed before hashing), so
editing prose recompiles nothing (blank lines are left out too; indentation is kept). The digest is computed once a process (a few milliseconds).
The locators are Numba's own classes with one method replaced (``numba.core.caching``); if a
Numba lacks them, the engine keeps Numba's behaviour and says so. ``NUMBA_CACHE_LOCATOR_CLASSES``,
if set, replaces every locator list, this one included.
"""

from __future__ import annotations

import functools
import hashlib
import re
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent

_PROSE = re.compile(rb'""".*?"""|\'\'\'.*?\'\'\'', re.S)
_COMMENT = re.compile(rb"(?m)[ \t]*#[^\n]*$")
_BLANK = re.compile(rb"(?m)^[ \t]*\n")


@functools.lru_cache(maxsize=4)
def code_digest(root: Path = ROOT) -> str:
    """SHA-256 of the Python files under ``root`` (the engine package) without their
    docstrings and comments, with their paths relative to it."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        code = _BLANK.sub(b"", _COMMENT.sub(b"", _PROSE.sub(b"", path.read_bytes())))
        h.update(path.relative_to(root).as_posix().encode() + b"\0")
        h.update(hashlib.sha256(code).digest())
    return h.hexdigest()


def in_engine(py_file: str) -> bool:
    """Whether ``py_file`` is one of the engine package's own files."""
    try:
        return Path(py_file).resolve().is_relative_to(ROOT)
    except (OSError, ValueError):
        return False


def _install() -> bool:
    try:
        from numba.core import caching

        def named(name):  # public in recent Numbas, with a leading underscore before
            return getattr(caching, name, None) or getattr(caching, "_" + name)

        stock = tuple(
            named(n) for n in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")
        )
        classes = named("CacheImpl")._locator_classes
    except AttributeError:
        return False
    if any(getattr(c, "_wenosph", False) for c in classes):
        return True
    ours = []
    for base in stock:

        class EngineLocator(base):  # one per stock class: the same place, another stamp
            _wenosph = True

            def get_source_stamp(self):
                return ("wenosph-engine-code", code_digest())

            @classmethod
            def from_function(cls, py_func, py_file):
                if not in_engine(py_file):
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
