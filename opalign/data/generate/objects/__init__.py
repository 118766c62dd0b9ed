"""Procedural models of the nine categories: ``build_object(category, instance)``.

The shape of an instance depends on nothing but its category and its instance id, so training and
test sets that use disjoint ids never share an object, and a scan's canonical meshes can be
rebuilt from the two numbers stored in its file. Each category module lists its shape families
(``FAMILIES``, see :mod:`.families`); the instance id also picks the family.
"""

from __future__ import annotations

import importlib
import zlib
from dataclasses import replace
from functools import lru_cache

import numpy as np

from ....categories import get_category
from ....errors import BadInputError
from .base import ArticulatedObject, JointModel
from .families import HELD_OUT_FIRST_INSTANCE, Family, family_of, family_pool
from .shape_rng import ShapeRng


def shape_seed(category: str, instance: int) -> np.random.SeedSequence:
    """The seed of an instance's shape: the category name's CRC-32 and the instance id."""
    return np.random.SeedSequence([zlib.crc32(category.encode()), int(instance)])


def category_families(category: str) -> tuple[Family, ...]:
    """Every shape family of ``category``, training and held-out ones, in their listed order."""
    get_category(category)
    return importlib.import_module(f".{category}", __name__).FAMILIES  # one module per category


def instance_family(category: str, instance: int) -> Family:
    """The shape family that instance ``instance`` of ``category`` shows."""
    return family_of(category_families(category), instance)


@lru_cache(maxsize=256)
def build_object(category: str, instance: int) -> ArticulatedObject:
    """The instance ``instance`` (int >= 0) of ``category``, built deterministically.

    Raises BadInputError for an unknown category. Results are cached (objects are immutable).
    """
    get_category(category)
    if int(instance) < 0:
        raise BadInputError(f"instance id must be >= 0, got {instance}")
    family = instance_family(category, int(instance))
    rng = ShapeRng(np.random.default_rng(shape_seed(category, instance)))
    return replace(family.build(int(instance), rng), family=family.name)


__all__ = ["ArticulatedObject", "Family", "HELD_OUT_FIRST_INSTANCE", "JointModel", "build_object",
           "category_families", "family_pool", "instance_family", "shape_seed"]
