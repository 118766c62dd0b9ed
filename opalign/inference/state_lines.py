"""State lines: predict moves each child part by what its joint's line adds to the state.

A template pooled over instances is blurred, and the states found with it regress toward the
middle of their range (laptop lids found as 0.85 GT + 16.5 degrees). Where that shrink is
systematic, a line per joint undoes it: GT state = slope x predicted state + offset, fitted by
:mod:`opalign.calibrate.states` on labelled scans (a supervised stage).

Column vectors, x = R q + t; scan frame, metres; revolute states in radians, prismatic in metres.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..categories import PRISMATIC, Category
from ..errors import BadInputError
from ..kernels.joints import rodrigues


def _carried(category: Category, child: int) -> list[int]:
    """The parts that move with part ``child``: itself and, through the joints, its descendants."""
    carried = [child]
    for spec in category.joints:
        if spec.parent in carried and spec.child not in carried:
            carried.append(spec.child)
    return carried


def moved_parts(category: Category, R: np.ndarray, t: np.ndarray, joints: list, shifts: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, list]:
    """(R (P, 3, 3), t (P, 3), joints) with each joint k's child, and the parts it carries, moved
    by shifts[k] (J,) about (revolute, radians) or along (prismatic, metres) the joint's
    direction through its pivot, and the joint's state raised by it; the joints are
    :class:`opalign.prediction.JointEstimate` in category order. The pivots of the joints it
    carries move with it."""
    R, t = np.array(R, dtype=np.float64), np.array(t, dtype=np.float64)
    joints = list(joints)
    for k, (spec, shift) in enumerate(zip(category.joints, np.asarray(shifts, dtype=np.float64))):
        joint = joints[k]
        moved = _carried(category, spec.child)
        direction = np.asarray(joint.direction, dtype=np.float64)
        if spec.type == PRISMATIC:
            G, shift_t = np.eye(3), shift * direction
        else:
            pivot = np.asarray(joint.pivot, dtype=np.float64)
            G = rodrigues(direction, float(shift))
            shift_t = pivot - G @ pivot
        R[moved] = G @ R[moved]
        t[moved] = t[moved] @ G.T + shift_t
        for j, other in enumerate(category.joints):
            if j != k and other.parent in moved:
                joints[j] = dataclasses.replace(joints[j], pivot=G @ np.asarray(joints[j].pivot) + shift_t,
                                                direction=G @ np.asarray(joints[j].direction))
        joints[k] = dataclasses.replace(joint, state=float(joint.state + shift))
    return R, t, joints


@dataclass
class StateCorrection:
    """Per joint, the line GT state = slope x predicted state + offset (module docstring).

    slope, offset (J,) float64 (offsets in radians or metres); use (J,) bool: the joints whose
    line predict takes (the calibration's cross-validation says); cross_validated: per joint,
    the training scans' mean part error without its line and with it (instance-grouped
    cross-validation; rotation in degrees for a revolute joint, translation in metres for a
    prismatic one, which moves no part's rotation), or None.
    """

    slope: np.ndarray
    offset: np.ndarray
    use: np.ndarray
    cross_validated: list | None = None

    def corrected(self, category: Category, R: np.ndarray, t: np.ndarray, joints: list
                  ) -> tuple[np.ndarray, np.ndarray, list]:
        """:func:`moved_parts` by what the used lines add to the joints' states."""
        states = np.array([joint.state for joint in joints])
        return moved_parts(category, R, t, joints, np.where(self.use, (self.slope - 1.0) * states + self.offset, 0.0))

    def to_dict(self) -> dict:
        return {"slope": [float(v) for v in self.slope], "offset": [float(v) for v in self.offset],
                "use": [bool(v) for v in self.use], "cross_validated": self.cross_validated}

    @classmethod
    def from_dict(cls, obj: dict, num_joints: int) -> "StateCorrection":
        """Inverse of :meth:`to_dict`; BadInputError if malformed or not for ``num_joints`` joints."""
        try:
            slope = np.asarray(obj["slope"], dtype=np.float64)
            offset = np.asarray(obj["offset"], dtype=np.float64)
            use = np.asarray(obj["use"])
            figures = obj["cross_validated"]
            figures = None if figures is None else [[float(v) for v in pair] for pair in figures]
        except (KeyError, TypeError, ValueError) as err:
            raise BadInputError(f"not a state correction ({err})") from None
        if use.dtype != bool or any(a.shape != (num_joints,) for a in (slope, offset, use)) or not (
                np.all(np.isfinite(slope)) and np.all(np.isfinite(offset))):
            raise BadInputError(f"the state correction does not fit {num_joints} joints")
        return cls(slope, offset, use, figures)

    @property
    def used(self) -> bool:
        """Whether predict takes any joint's line."""
        return bool(np.any(self.use))
