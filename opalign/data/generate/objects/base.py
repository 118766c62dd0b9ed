"""An articulated object instance: canonical part meshes at rest and joints, plus its kinematics.

Canonical frame (SPEC section 1): +y up, +z front, +x = y x z, metres, origin at the centre of
the whole object's axis-aligned bounding box at rest. Joint pivots and directions are written in
that frame; a positive state opens the part. Poses map canonical rest-frame points to another
frame, ``x = R q + t``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ....categories import REVOLUTE, get_category
from ..meshes import Mesh, merge, rotation_about


@dataclass(frozen=True)
class JointModel:
    """One joint of an instance, in the canonical rest frame.

    pivot        (3,) float64, a point on the axis (for prismatic: on the line through the child)
    direction    (3,) float64 unit, positive state opens the child
    state_range  (lo, hi) radians or metres, the range data are drawn from
    """

    parent: int
    child: int
    type: str
    pivot: np.ndarray
    direction: np.ndarray
    state_range: tuple[float, float]


@dataclass(frozen=True)
class ArticulatedObject:
    """One instance of a category.

    parts        P meshes, canonical rest frame, label order of the category
    joints       the category's joints, in its order
    up_canon     (3,) the canonical direction that points up when the object rests on a table
    front_canon  (3,) the canonical direction the camera's azimuth is measured from
    view         (azimuth half-range deg, elevation min deg, elevation max deg) of the camera
    family       the name of its shape family (:mod:`.families`); set by ``build_object``
    """

    category: str
    instance: int
    parts: tuple[Mesh, ...]
    joints: tuple[JointModel, ...]
    up_canon: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    front_canon: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    view: tuple[float, float, float] = (75.0, 5.0, 60.0)
    family: str = ""

    @property
    def num_parts(self) -> int:
        return len(self.parts)

    @property
    def part_scales(self) -> np.ndarray:
        """(P, 3) float64: each part's canonical bounding-box extents at rest (SPEC part scale)."""
        return np.stack([np.ptp(m.vertices, axis=0) for m in self.parts])

    def joint_motion(self, j: int, state: float) -> tuple[np.ndarray, np.ndarray]:
        """(R (3, 3), t (3,)): the canonical rigid motion of joint ``j``'s child relative to its parent.

        Revolute: rotation by ``state`` about the axis through the pivot; prismatic: translation
        by ``state`` along the direction.
        """
        jm = self.joints[j]
        if jm.type == REVOLUTE:
            R = rotation_about(jm.direction, state)
            return R, jm.pivot - R @ jm.pivot
        return np.eye(3), state * jm.direction

    def part_transforms(self, states) -> tuple[np.ndarray, np.ndarray]:
        """Canonical rest frame -> canonical posed frame of every part at joint ``states`` (J,).

        Returns R (P, 3, 3) and t (P, 3) float64; the base part (label 0) stays fixed.
        """
        P = self.num_parts
        R = np.repeat(np.eye(3)[None], P, 0)
        t = np.zeros((P, 3))
        # Joints are listed parent before child, so one pass composes chains.
        for j, jm in enumerate(self.joints):
            Rj, tj = self.joint_motion(j, float(states[j]))
            R[jm.child] = R[jm.parent] @ Rj
            t[jm.child] = R[jm.parent] @ tj + t[jm.parent]
        return R, t

    def posed_meshes(self, states) -> list[Mesh]:
        """The part meshes moved to joint ``states`` (J,), canonical frame."""
        R, t = self.part_transforms(states)
        return [m.transformed(R[p], t[p]) for p, m in enumerate(self.parts)]


def finish(category: str, instance: int, parts, joints, **kwargs) -> ArticulatedObject:
    """Assemble an instance from parts and joints built in any convenient frame.

    parts   P lists of meshes (each merged into one part mesh), label order
    joints  J tuples (pivot (3,), direction (3,), state_range) in the category's joint order
    Shifts everything so that the origin is the centre of the whole object's bounding box at
    rest, and checks the joint layout against :mod:`opalign.categories`.
    """
    cat = get_category(category)
    meshes = [merge(p) if isinstance(p, (list, tuple)) else p for p in parts]
    if len(meshes) != cat.num_parts or len(joints) != cat.num_joints:
        raise ValueError(f"{category}: built {len(meshes)} parts / {len(joints)} joints")
    lo = np.min([m.vertices.min(0) for m in meshes], axis=0)
    hi = np.max([m.vertices.max(0) for m in meshes], axis=0)
    shift = -(lo + hi) / 2
    meshes = tuple(m.translated(shift) for m in meshes)
    models = []
    for spec, (pivot, direction, state_range) in zip(cat.joints, joints):
        d = np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        if abs(abs(d @ np.asarray(spec.axis)) - 1.0) > 1e-9:
            raise ValueError(f"{category}: joint direction {d} is not along the axis {spec.axis}")
        models.append(JointModel(spec.parent, spec.child, spec.type, np.asarray(pivot, float) + shift, d,
                                 (float(state_range[0]), float(state_range[1]))))
    return ArticulatedObject(category, int(instance), meshes, tuple(models), **kwargs)


__all__ = ["ArticulatedObject", "JointModel", "finish"]
