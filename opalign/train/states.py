"""The state correction: the line that takes predicted joint states to the training scans' own.

A part template pooled over instances is blurred, and the states found with it regress toward
the middle of their range. On 100 test scans of the shipped laptop, lids opened 23-49 degrees
were found 12.9 degrees too open and lids opened 110-137 degrees 3.0 too closed (found = 0.85
GT + 16.5 degrees); the suitcase (0.86) and the scissors (0.84) shrink alike. Where that shrink
is systematic, a line per joint undoes it: the calibration (:mod:`opalign.train.calibrate`, the
only reader of GT) fits, on the training scans, GT state = slope x predicted state + offset, each
GT state signed like the predicted direction, and predict moves each child part (with the parts
it carries) about its joint's predicted axis by what the line adds to the state. A joint's
line is kept only where instance-grouped cross-validation says it lowers the training scans'
mean part rotation error (a prismatic joint's: their mean part translation error).

Column vectors, x = R q + t; scan frame, metres; revolute states in radians, prismatic in metres.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..categories import PRISMATIC, Category
from ..errors import BadInputError, ShapeError
from ..kernels.joints import rodrigues

__all__ = ["TRIM", "StateCorrection", "fit_lines", "moved_parts"]

#: The line is fitted again without the scans whose residual exceeds TRIM times the median
#: absolute residual of the first fit: a scan whose object frame is a turn off (a drawer seen
#: from its side) has a state that no line mends.
TRIM = 3.0


def fit_lines(predicted: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(slope (J,), offset (J,)) float64: per joint, the least-squares line target ~ slope x
    predicted + offset over the scans, fitted again without those whose residual exceeds
    :data:`TRIM` times the median absolute residual. predicted, target (S, J) float64, S >= 2;
    a joint whose predicted states barely vary keeps slope 1 and takes the mean shift."""
    predicted, target = np.asarray(predicted, dtype=np.float64), np.asarray(target, dtype=np.float64)
    if predicted.ndim != 2 or predicted.shape != target.shape or len(predicted) < 2:
        raise ShapeError("predicted, target", "(S, J) each, S >= 2", (predicted.shape, target.shape))
    slope, offset = np.ones(predicted.shape[1]), np.zeros(predicted.shape[1])
    for k, (x, y) in enumerate(zip(predicted.T, target.T)):
        keep = np.ones(len(x), dtype=bool)
        for _ in range(2):
            if np.ptp(x[keep]) <= 1e-9 or keep.sum() < 2:
                slope[k], offset[k] = 1.0, float(np.mean(y[keep] - x[keep]))
            else:
                slope[k], offset[k] = np.polyfit(x[keep], y[keep], 1)
            residual = np.abs(y - (slope[k] * x + offset[k]))
            keep = residual <= TRIM * max(float(np.median(residual)), 1e-12)
    return slope, offset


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
    :class:`opalign.methods.base.JointEstimate` in category order. The pivots of the joints it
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
            figures = obj.get("cross_validated")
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

