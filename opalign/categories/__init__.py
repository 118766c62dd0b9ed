"""Categories: part names in label order, their joints, and how the objects are usually seen.

A category is declared in a small JSON or TOML file (:func:`read_category_file`; the format is
docs/categories.md). The nine built-in ones are such files, in ``builtin/``. A category read
from a file, or carried by a model file, joins the ones :func:`get_category` knows for the rest
of the process (:func:`register_category`).

Canonical object frame: +y up, +z the object's front, +x = y x z, origin at the centre of the
whole object's axis-aligned bounding box at rest (every joint state 0). A joint's ``axis`` is
its nominal direction in that frame, up to sign; a positive state opens the part.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from dataclasses import dataclass
from importlib.resources import files

from ..errors import BadInputError

REVOLUTE = "revolute"
PRISMATIC = "prismatic"
JOINT_TYPES = (REVOLUTE, PRISMATIC)

#: How a category is usually captured, which decides what the sensor cues tell
#: (:mod:`opalign.data.cues`). "upright": standing on its base, seen by a roughly level camera
#: from its front side. "from above": lying flat, seen from above at any heading.
UPRIGHT = "upright"
FROM_ABOVE = "from above"
VIEWINGS = (UPRIGHT, FROM_ABOVE)


@dataclass(frozen=True)
class JointSpec:
    """One joint: ``parent -> child`` part labels, its type, nominal canonical axis and state range.

    ``state_range`` (lo, hi): radians (revolute) or metres (prismatic); predict reads only
    whether it is ever negative. The built-in drawer's is a fraction of its depth, as its
    generator reads it. ``axis`` (3,) unit, or (0, 0, 0) where the file gives no hint (the
    calibration then signs the axis as the labelled scans' joints have it).
    """

    parent: int
    child: int
    type: str
    axis: tuple[float, float, float]
    state_range: tuple[float, float]


@dataclass(frozen=True)
class Category:
    """A category: its name, part names (label order), joints, how it is usually seen
    (:data:`VIEWINGS`), and a free note on its symmetries."""

    name: str
    parts: tuple[str, ...]
    joints: tuple[JointSpec, ...]
    viewed: str = UPRIGHT
    symmetry: str = ""

    @property
    def num_parts(self) -> int:
        return len(self.parts)

    @property
    def num_joints(self) -> int:
        return len(self.joints)

    @property
    def joint_types(self) -> tuple[str, ...]:
        return tuple(j.type for j in self.joints)

    def to_dict(self) -> dict:
        """The category file's object (:func:`category_from_dict` reads it back)."""
        return {"name": self.name, "parts": list(self.parts),
                "joints": [{"parent": self.parts[j.parent], "child": self.parts[j.child], "type": j.type,
                            "state_range": list(j.state_range), "axis": list(j.axis)} for j in self.joints],
                "viewed": self.viewed, "symmetry": self.symmetry}


_KEYS, _REQUIRED = {"name", "parts", "joints", "viewed", "symmetry"}, {"name", "parts", "joints"}
_JOINT_KEYS, _JOINT_REQUIRED = {"parent", "child", "type", "state_range", "axis"}, {"parent", "child", "type",
                                                                                    "state_range"}


def _checked_keys(obj, keys: set, required: set, what: str) -> None:
    if not isinstance(obj, dict):
        raise BadInputError(f"{what} must be an object (a table), got {type(obj).__name__}")
    unknown = sorted(set(obj) - keys)
    if unknown:
        raise BadInputError(f"{what} has an unknown key {unknown[0]!r}; known: {', '.join(sorted(keys))}")
    missing = sorted(required - set(obj))
    if missing:
        raise BadInputError(f"{what} lacks the key {missing[0]!r}")


def _joint(obj, k: int, parts: tuple[str, ...]) -> JointSpec:
    what = f"joint {k + 1}"
    _checked_keys(obj, _JOINT_KEYS, _JOINT_REQUIRED, what)
    ends = []
    for end in ("parent", "child"):
        if obj[end] not in parts:
            raise BadInputError(f"{what}'s {end} {obj[end]!r} is not one of the parts ({', '.join(parts)})")
        ends.append(parts.index(obj[end]))
    if obj["type"] not in JOINT_TYPES:
        raise BadInputError(f"{what}'s type must be revolute or prismatic, got {obj['type']!r}")
    state_range = obj["state_range"]
    if (not isinstance(state_range, list) or len(state_range) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                       for v in state_range) or not state_range[0] < state_range[1]):
        raise BadInputError(f"{what}'s state_range must be [lo, hi] with lo < hi, got {state_range!r}")
    axis = obj.get("axis", [0.0, 0.0, 0.0])
    if (not isinstance(axis, list) or len(axis) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in axis)):
        raise BadInputError(f"{what}'s axis must be three numbers, got {axis!r}")
    norm = math.sqrt(sum(v * v for v in axis))
    if norm > 0:
        axis = [v / norm for v in axis]
    return JointSpec(ends[0], ends[1], obj["type"], tuple(float(v) for v in axis),
                     (float(state_range[0]), float(state_range[1])))


def category_from_dict(obj) -> Category:
    """The category a file's object declares; a :class:`BadInputError` saying what is wrong
    (an unknown key, a joint on a missing part, a bad range, a part with two parents or none,
    a cycle)."""
    _checked_keys(obj, _KEYS, _REQUIRED, "the category")
    name = obj["name"]
    if not isinstance(name, str) or not name.strip() or name != name.strip():
        raise BadInputError(f"the category's name must be a non-empty string, got {name!r}")
    parts = obj["parts"]
    if (not isinstance(parts, list) or len(parts) < 2 or not all(isinstance(p, str) and p for p in parts)
            or len(set(parts)) != len(parts)):
        raise BadInputError(f"the category's parts must be two or more distinct names, got {parts!r}")
    parts = tuple(parts)
    if not isinstance(obj["joints"], list):
        raise BadInputError("the category's joints must be a list")
    joints = tuple(_joint(j, k, parts) for k, j in enumerate(obj["joints"]))
    parent_of = {}
    for k, j in enumerate(joints):
        if j.child in parent_of:
            raise BadInputError(f"joint {k + 1}: part {parts[j.child]!r} already has a parent")
        parent_of[j.child] = j.parent
    for p in range(len(parts)):
        seen = {p}
        while p in parent_of:
            p = parent_of[p]
            if p in seen:
                raise BadInputError(f"the joints form a cycle through part {parts[p]!r}")
            seen.add(p)
    if 0 in parent_of:
        raise BadInputError(f"the first part ({parts[0]!r}) is the root: it cannot be a joint's child")
    orphans = [parts[p] for p in range(1, len(parts)) if p not in parent_of]
    if orphans:
        raise BadInputError(f"every part but the first (the root) is a joint's child; without a parent: "
                            f"{', '.join(orphans)}")
    viewed = obj.get("viewed", UPRIGHT)
    if viewed not in VIEWINGS:
        raise BadInputError(f"the category's viewed must be one of {', '.join(map(repr, VIEWINGS))}, got {viewed!r}")
    symmetry = obj.get("symmetry", "")
    if not isinstance(symmetry, str):
        raise BadInputError(f"the category's symmetry is a note (a string), got {symmetry!r}")
    return Category(name, parts, joints, viewed, symmetry)


def read_category_file(path: str | os.PathLike) -> Category:
    """The category a ``.json`` or ``.toml`` file declares; BadInputError naming the file."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        raise BadInputError("no such category file", path) from None
    except IsADirectoryError:
        raise BadInputError("is a directory, expected a category file", path) from None
    try:
        if path.lower().endswith(".toml"):
            obj = tomllib.loads(raw.decode("utf-8"))
        elif path.lower().endswith(".json"):
            obj = json.loads(raw.decode("utf-8"))
        else:
            raise BadInputError("a category file ends in .json or .toml")
        return category_from_dict(obj)
    except (UnicodeDecodeError, json.JSONDecodeError, tomllib.TOMLDecodeError) as err:
        raise BadInputError(f"not readable as {os.path.splitext(path)[1][1:].upper()} ({err})", path) from None
    except BadInputError as err:
        raise BadInputError(err.problem, path) from None


def _builtin() -> dict[str, Category]:
    found = {}
    for entry in sorted(files(__name__).joinpath("builtin").iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".json"):
            category = category_from_dict(json.loads(entry.read_text()))
            found[category.name] = category
    return found


#: The built-in categories, by name, in the order of their files (``builtin/NN-<name>.json``).
BUILTIN: dict[str, Category] = _builtin()
#: Every category this process knows: the built-in ones, and those registered since.
CATEGORIES: dict[str, Category] = dict(BUILTIN)


def register_category(category: Category) -> Category:
    """Make ``category`` known to :func:`get_category`; a BadInputError where another category
    of that name is known already (the same one again is fine)."""
    known = CATEGORIES.get(category.name)
    if known is not None and known != category:
        raise BadInputError(f"category {category.name!r} is known already with other parts or joints"
                            + ("; a built-in category's name cannot be reused" if category.name in BUILTIN else ""))
    CATEGORIES[category.name] = category
    return category


def get_category(name: str) -> Category:
    """The category called ``name``; a :class:`BadInputError` listing the known ones otherwise."""
    try:
        return CATEGORIES[name]
    except KeyError:
        raise BadInputError(
            f"unknown category {name!r}; known: {', '.join(sorted(CATEGORIES))} (or declare one in a "
            "category file: --category-file)"
        ) from None
