"""The error a case's validation raises (a module of its own: every model layer uses it)."""

from __future__ import annotations


class CaseError(ValueError):
    """A case failed validation. ``errors`` lists (key, message) pairs; str() names them all."""

    def __init__(self, errors: list[tuple[str, str]]):
        self.errors = errors
        super().__init__("; ".join(f"{k}: {m}" for k, m in errors))
