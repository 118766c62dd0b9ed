"""What the PLY file and the plot both show, computed once: checked inputs and joint-axis segments.

Camera frame (the scan's own frame), metres. A joint axis is an infinite line (SPEC section 1:
``pivot`` is any point on it); it is drawn as the segment of that line centred on the point
nearest the moving (child) part's centroid, so it sits beside the part it moves whatever pivot
the method returned, and long enough to stick out of the object (see :func:`axis_segment`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BadInputError, ShapeError
from ..prediction import JointEstimate, Prediction

AXIS_LENGTH_ALONG = 1.3  # default axis length: this times the object's extent along the axis ...
AXIS_LENGTH_DIAGONAL = 0.5  # ... but at least this times its bounding-box diagonal


@dataclass(frozen=True)
class AxisSegment:
    """One joint axis as drawn: ``start`` -> ``end`` (3,) float64 points along the unit
    ``direction`` (3,), through ``centre`` (3,), the axis point nearest the child's centroid."""

    start: np.ndarray
    end: np.ndarray
    centre: np.ndarray
    direction: np.ndarray

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))


def checked_scene(points, prediction: Prediction) -> tuple[np.ndarray, np.ndarray]:
    """``points`` as (N, 3) float64 and the segmentation as (N,) int64, or BadInputError.

    points      (N, 3) real, finite, N >= 1: the points the prediction was made on, input order
    prediction  its segmentation must hold N labels, each the label of one of its parts; its
                joints need finite pivots and finite nonzero directions
    """
    where = prediction.scan
    points = np.asarray(points)
    if points.dtype.kind not in "iuf" or points.ndim != 2 or points.shape[1] != 3:
        raise ShapeError("points", "(N, 3) of real numbers", points.shape, where)
    points = points.astype(np.float64)
    if points.shape[0] == 0:
        raise BadInputError("no points to draw", where)
    if not np.isfinite(points).all():
        raise BadInputError("points hold NaN or infinite coordinates", where)
    labels = np.asarray(prediction.segmentation)
    if labels.shape != (points.shape[0],) or labels.dtype.kind not in "iu":
        raise BadInputError(
            f"the segmentation must hold one integer label per point ({points.shape[0]}), "
            f"got shape {labels.shape} of {labels.dtype}",
            where,
        )
    if not prediction.parts or any(int(p.label) < 0 for p in prediction.parts):
        raise BadInputError("a prediction needs at least one part, labelled 0 or more", where)
    known = np.array(sorted({int(p.label) for p in prediction.parts}), dtype=np.int64)
    unknown = np.setdiff1d(labels, known)
    if unknown.size:
        raise BadInputError(
            f"segmentation labels {unknown[:5].tolist()} name no part of the prediction "
            f"(parts: {known.tolist()})",
            where,
        )
    for j, joint in enumerate(prediction.joints):
        pivot, direction = np.asarray(joint.pivot, float), np.asarray(joint.direction, float)
        if pivot.shape != (3,) or direction.shape != (3,):
            raise BadInputError(f"joint {j}: pivot and direction must be 3-vectors", where)
        if not (np.isfinite(pivot).all() and np.isfinite(direction).all()):
            raise BadInputError(f"joint {j}: pivot or direction is not finite", where)
        if np.linalg.norm(direction) == 0:
            raise BadInputError(f"joint {j}: the direction is the zero vector", where)
    return points, labels.astype(np.int64)


def object_diagonal(points: np.ndarray) -> float:
    """Diagonal of the axis-aligned bounding box of ``points`` (N, 3), metres."""
    return float(np.linalg.norm(points.max(0) - points.min(0)))


def axis_segment(
    points: np.ndarray, labels: np.ndarray, joint: JointEstimate, length: float | None = None
) -> AxisSegment:
    """The drawn segment of ``joint``'s axis line.

    points (N, 3) float64 and labels (N,) int64 as :func:`checked_scene` returns them. The
    segment is centred on the foot of the child part's centroid on the line (the whole object's
    centroid if the child has no point) and, unless ``length`` (metres) is given, is
    ``max(1.3 x the object's extent along the axis, 0.5 x its bounding-box diagonal)`` long, so it
    sticks out of the object even when the object is thin along the axis (scissors).
    """
    direction = np.asarray(joint.direction, float)
    direction = direction / np.linalg.norm(direction)
    pivot = np.asarray(joint.pivot, float)
    child = points[labels == joint.child]
    anchor = (child if child.shape[0] else points).mean(0)
    centre = pivot + direction * float((anchor - pivot) @ direction)
    if length is None:
        along = points @ direction
        length = max(
            AXIS_LENGTH_ALONG * float(along.max() - along.min()),
            AXIS_LENGTH_DIAGONAL * object_diagonal(points),
        )
    half = 0.5 * float(length) * direction
    return AxisSegment(centre - half, centre + half, centre, direction)


def checked_length(axis_length, where: str | None) -> float | None:
    """``axis_length`` as a positive finite float, None kept (the default); else BadInputError."""
    if axis_length is None:
        return None
    value = float(axis_length)
    if not (np.isfinite(value) and value > 0):
        raise BadInputError(f"axis_length must be a positive number of metres, got {axis_length}", where)
    return value
