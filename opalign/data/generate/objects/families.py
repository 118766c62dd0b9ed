"""Shape families: the constructions a category's instances are built by, and which are held out.

A family is one way real products of a category are made (a chest of drawers, a filing
cabinet, a kitchen base unit with doors under its drawer), not a size range. Each category
module lists its families in ``FAMILIES``. The train, val and test splits draw only from the
families that are not held out; the ``test-families`` split draws only from the held-out ones,
a proxy for objects that someone else modelled.

Which family an instance shows depends on its id alone: ids from HELD_OUT_FIRST_INSTANCE on take
the held-out families, smaller ids the training ones, in turn (id modulo their count), so that a
split of a few objects already shows every family of its pool.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

HELD_OUT_FIRST_INSTANCE = 3_000_000  # instance ids from here on show held-out families only


@dataclass(frozen=True)
class Family:
    """One construction of a category.

    name      short id, recorded in every scan (``family`` key)
    build     (instance id, ShapeRng) -> ArticulatedObject
    summary   what sets it apart, one line for the docs
    held_out  shown only by the ``test-families`` split
    """

    name: str
    build: Callable
    summary: str
    held_out: bool = False


def family_pool(families: tuple[Family, ...], held_out: bool) -> tuple[Family, ...]:
    """The held-out families, or the training ones, in their listed order."""
    return tuple(f for f in families if f.held_out == held_out)


def family_of(families: tuple[Family, ...], instance: int) -> Family:
    """The family that instance ``instance`` (int >= 0) of a category with ``families`` shows."""
    pool = family_pool(families, int(instance) >= HELD_OUT_FIRST_INSTANCE)
    return pool[int(instance) % len(pool)]


__all__ = ["Family", "HELD_OUT_FIRST_INSTANCE", "family_of", "family_pool"]
