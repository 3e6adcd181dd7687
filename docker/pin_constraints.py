"""Print docker/constraints.txt: the installed version of every package the image needs.

    python docker/pin_constraints.py > docker/constraints.txt

Walks the dependencies of pyproject.toml (and theirs) through the installed distributions, so
the image gets exactly the versions this environment was tested with; the build tools are
pinned by hand below.
"""

from __future__ import annotations

import importlib.metadata as md
import re
import tomllib
from pathlib import Path

from packaging.requirements import Requirement

BUILD_TOOLS = {"pip": "26.3", "setuptools": "84.2.1", "wheel": "0.48.0"}


def closure(names: list[str]) -> dict[str, str]:
    seen: dict[str, str] = {}

    def walk(name: str) -> None:
        key = re.sub(r"[-_.]+", "-", name).lower()
        if key in seen:
            return
        try:
            dist = md.distribution(name)
        except md.PackageNotFoundError:
            return
        seen[key] = dist.version
        for r in dist.requires or []:
            req = Requirement(r)
            if req.marker is None or req.marker.evaluate({"extra": ""}):
                walk(req.name)

    for n in names:
        walk(n)
    return seen


def main() -> None:
    root = Path(__file__).resolve().parents[1]
    deps = tomllib.loads((root / "pyproject.toml").read_text())["project"]["dependencies"]
    pins = closure([Requirement(d).name for d in deps])
    print("# Exact versions of every package the image installs (the dependencies of")
    print("# pyproject.toml and theirs, as tested), and of the build tools. Regenerate after")
    print("# changing a dependency: python docker/pin_constraints.py > docker/constraints.txt")
    for k in sorted(pins):
        print(f"{k}=={pins[k]}")
    for k, v in BUILD_TOOLS.items():
        print(f"{k}=={v}")


if __name__ == "__main__":
    main()
