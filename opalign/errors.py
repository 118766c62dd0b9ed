"""The project's error types.

Bad input raises :class:`BadInputError` naming the file (when there is one) and the problem;
the CLI turns it into one line on stderr and exit status 2. Never ``assert`` for input checks:
asserts vanish under ``python -O``.
"""

from __future__ import annotations

import dataclasses


def one_line(err: object, limit: int = 200) -> str:
    """An exception's text fit for a one-line error message: whitespace collapsed, shortened."""
    text = " ".join(str(err).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_fields(record_type, keys, owner: str) -> None:
    """Raise :class:`BadInputError` naming the keys that are not fields of the dataclass
    ``record_type`` (and the fields it has); ``owner`` starts the message."""
    names = {f.name for f in dataclasses.fields(record_type)}
    unknown = set(keys) - names
    if unknown:
        raise BadInputError(f"{owner}: unknown fields {sorted(unknown)}; known: {sorted(names)}")


class OpalignError(Exception):
    """Base class of every error this library raises on purpose."""


class BadInputError(OpalignError, ValueError):
    """A scan, model or argument the user gave cannot be used.

    ``str(err)`` is one line: ``"<path>: <problem>"`` when a path is known, else ``"<problem>"``.
    """

    def __init__(self, problem: str, path: str | None = None):
        self.problem = problem
        self.path = None if path is None else str(path)
        super().__init__(problem if self.path is None else f"{self.path}: {problem}")


class ShapeError(BadInputError):
    """An array has the wrong shape or dtype; the message shows expected and actual."""

    def __init__(self, name: str, expected: str, actual: tuple, path: str | None = None):
        super().__init__(f"{name} must have shape {expected}, got {tuple(actual)}", path)


class MethodNotAvailableError(OpalignError):
    """A method name that is not registered, or whose plugin failed to load."""
