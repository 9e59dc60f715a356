"""The errors an experiment raises about the values it was given.

Why a class of its own: an experiment is called from the CLI, from tests and from a
notebook, so it names the value in its own terms (``seeds``, ``plot``) and says why it
is refused; the caller maps the name to what its user typed (the CLI to its flag).
"""

from __future__ import annotations

__all__ = ["BadValue"]


class BadValue(ValueError):
    """A value an experiment refuses: ``name`` (the parameter), ``why`` (one line)."""

    def __init__(self, name: str, why: str) -> None:
        super().__init__(f"{name}: {why}")
        self.name = name
        self.why = why
