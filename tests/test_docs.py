"""Every design reference in the code resolves inside the repository.

The code cites the numerics specification as ``docs/spec.md N.M`` and other notes as
``docs/<name>.md``; each cited file must exist and each cited section must be a heading of
docs/spec.md (``## N.`` or ``### N.M``).
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [
    p
    for folder in ("engine", "service", "wenosph", "tests", "cases", "docs", "bench")
    for p in (ROOT / folder).rglob("*")
    if p.suffix in (".py", ".md", ".toml") and "__pycache__" not in p.parts
] + [ROOT / "README.md"]


def _headings() -> set[str]:
    out = set()
    for line in (ROOT / "docs" / "spec.md").read_text().splitlines():
        m = re.match(r"#{2,3} (\d+(?:\.\d+)?)\.? ", line)
        if m:
            out.add(m.group(1))
    return out


def test_cited_docs_exist_and_spec_sections_resolve():
    sections = _headings()
    assert {"1", "2", "3.3", "6", "7.1"} <= sections
    missing, unresolved = [], []
    for p in SOURCES:
        text = p.read_text()
        for name in re.findall(r"docs/([A-Za-z0-9_-]+\.md)", text):
            if not (ROOT / "docs" / name).is_file():
                missing.append(f"{p.relative_to(ROOT)}: docs/{name}")
        for sec in re.findall(r"docs/spec\.md,? (\d+(?:\.\d+)?)", text):
            sec = sec.rstrip(".")
            if sec not in sections:
                unresolved.append(f"{p.relative_to(ROOT)}: docs/spec.md {sec}")
    assert not missing, missing
    assert not unresolved, unresolved
    assert not [p for p in SOURCES if "SPEC " in p.read_text() and p.name != "test_docs.py"]


def test_every_test_the_readme_names_exists():
    """The README's guarantees each name the test that backs them: those tests must exist."""
    text = (ROOT / "README.md").read_text()
    named = set(re.findall(r"tests/(test_\w+\.py)::(test_\w+)", text))
    assert len(named) >= 25, named
    missing = [
        f"{f}::{t}"
        for f, t in sorted(named)
        if not (ROOT / "tests" / f).is_file()
        or not re.search(rf"^def {t}\(", (ROOT / "tests" / f).read_text(), re.M)
    ]
    assert not missing, missing
