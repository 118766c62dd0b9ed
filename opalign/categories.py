"""The nine categories of SPEC section 1: part names in label order and their joints.

Canonical object frame: +y up, +z the object's front, +x = y x z, origin at the centre of the
whole object's axis-aligned bounding box at rest (every joint state 0). ``axis`` below is the
joint axis in that frame up to sign and, for axes that may sit on either side (safe, washer), up
to which side: the generator fixes the sign so that a positive state opens the part.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import BadInputError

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
    """One joint: ``parent -> child`` labels, its type, nominal canonical axis and data range.

    ``state_range`` is in radians (revolute) or, for prismatic joints, a fraction of the moving
    part's depth (the generator turns it into metres).
    """

    parent: int
    child: int
    type: str
    axis: tuple[float, float, float]
    state_range: tuple[float, float]


@dataclass(frozen=True)
class Category:
    """A category: its name, part names (label order), joints, and how it is usually seen
    (:data:`VIEWINGS`)."""

    name: str
    parts: tuple[str, ...]
    joints: tuple[JointSpec, ...]
    viewed: str = UPRIGHT

    @property
    def num_parts(self) -> int:
        return len(self.parts)

    @property
    def num_joints(self) -> int:
        return len(self.joints)

    @property
    def joint_types(self) -> tuple[str, ...]:
        return tuple(j.type for j in self.joints)


_X, _Y, _Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)

CATEGORIES: dict[str, Category] = {
    c.name: c
    for c in (
        Category("laptop", ("base", "lid"), (JointSpec(0, 1, REVOLUTE, _X, (0.35, 2.4)),)),
        Category("suitcase", ("body", "lid"), (JointSpec(0, 1, REVOLUTE, _X, (0.2, 1.9)),)),
        Category("drawer", ("cabinet", "drawer"), (JointSpec(0, 1, PRISMATIC, _Z, (0.0, 0.8)),)),
        Category("scissors", ("blade A", "blade B"), (JointSpec(0, 1, REVOLUTE, _Z, (0.05, 1.2)),), FROM_ABOVE),
        Category(
            "basket",
            ("body", "handle A", "handle B"),
            (JointSpec(0, 1, REVOLUTE, _X, (-1.4, 1.4)), JointSpec(0, 2, REVOLUTE, _X, (-1.4, 1.4))),
        ),
        Category("safe", ("box", "door"), (JointSpec(0, 1, REVOLUTE, _Y, (0.2, 2.0)),)),
        Category("oven", ("body", "door"), (JointSpec(0, 1, REVOLUTE, _X, (0.2, 1.57)),)),
        Category("washer", ("body", "door"), (JointSpec(0, 1, REVOLUTE, _Y, (0.2, 1.9)),)),
        Category(
            "eyeglasses",
            ("frame", "left temple", "right temple"),
            (JointSpec(0, 1, REVOLUTE, _Y, (0.0, 1.5)), JointSpec(0, 2, REVOLUTE, _Y, (0.0, 1.5))),
        ),
    )
}


def get_category(name: str) -> Category:
    """The category called ``name``; a :class:`BadInputError` listing the known ones otherwise."""
    try:
        return CATEGORIES[name]
    except KeyError:
        raise BadInputError(
            f"unknown category {name!r}; known: {', '.join(sorted(CATEGORIES))}"
        ) from None
