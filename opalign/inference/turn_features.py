"""The turn classifier: which of the view prior's candidate turns shows the category's front.

The view prior (:mod:`opalign.inference.viewpoint`) cannot tell a quarter turn about the vertical: a
camera may stand anywhere in front of the object, so a drawer seen 60 degrees from its front
is also a drawer seen 30 degrees from its side. The part template's fit, pooled over instances
whose drawer sits in any slot and whose door hinges on either side, rarely tells them either
(its cost differed by under 0.001 between the right and the wrong turn on the drawer test scans
the view prior got wrong).

The points do. A box's front is not like its side: drawer fronts with gaps and handles, an open
slot or a drawer standing out of it, a door and its window, where a side is one plain panel.
Under each candidate turn, :func:`turn_features` summarises where the points fall in the turned
canonical frame (a coarse occupancy histogram) and what faces they show along each axis (the
share of flat points whose normal lies along it, on each side), beside the candidate's view
distance and its template cost. A classifier (:class:`opalign.inference.frame_modes.ModeClassifier`: a
logistic regression on the features, or over one hidden layer of rectified units
(``CalibrationConfig.turn_hidden``), since whether a face shows a door depends on where the points fall and which way the
face looks together; the calibration keeps the one that cross-validates better) fitted on the
calibration scans' candidates (training GT, read only by the calibration) scores
each candidate as the right turn or not, and the best scoring one is taken
(:meth:`opalign.inference.viewpoint.ViewPrior.choose`). On the shipped models' 500 calibration scans
each, cross-validated by instance, the hidden layer picked the right turn among the candidates
on 88-99 % of the safe, drawer, oven and washer scans, against 75-93 % for the views and the
template.

Column vectors, x = R q + t; metres.
"""

from __future__ import annotations

import numpy as np

from ..errors import ShapeError
from .face_snap import FLATNESS_MAX, normal_rows

__all__ = ["HISTOGRAM_BINS", "TURN_FEATURES", "turn_features"]

#: Bins along each canonical axis of the occupancy histogram (a 4 x 4 x 4 grid; 3 was within
#: 2-3 points of it on the module docstring's probes, 4 ahead on the drawer).
HISTOGRAM_BINS = 4
#: A normal lies along an axis within this angle (its cosine is cos 30 deg).
FACE_COS = np.cos(np.radians(30.0))
#: Features per candidate: the histogram; per signed axis, the share of the normals' points on
#: that side whose normal lies along it, the flat share of those and their mean flatness; then the
#: view distance and the template cost.
TURN_FEATURES = HISTOGRAM_BINS ** 3 + 6 * 3 + 2


def turn_features(points: np.ndarray, normals: np.ndarray, flatness: np.ndarray, R: np.ndarray, t: np.ndarray,
                  view_deg: float, cost: float) -> np.ndarray:
    """(TURN_FEATURES,) float64 of one candidate pose R (3, 3), t (3,) (canonical -> scan frame)
    of the points (n, 3), whose normals (m, 3) and flatness (m,) are
    :func:`opalign.inference.face_snap.surface_normals` of them (at :func:`normal_rows` (n)).

    The points' canonical coordinates are scaled by their 98th percentile of absolute value, so
    the histogram does not change with the object's size, nor with a rigid motion of the points
    and the pose together. view_deg: the candidate's view prior score (degrees); cost: its
    template fit cost (0 without a template).
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ShapeError("points", "(n, 3)", points.shape)
    rows = normal_rows(len(points), len(normals))
    if np.shape(normals) != (len(rows), 3) or np.shape(flatness) != (len(rows),):
        raise ShapeError("normals, flatness", f"({len(rows)}, 3), ({len(rows)},)",
                         (np.shape(normals), np.shape(flatness)))
    q = (points - t) @ R
    scale = max(float(np.percentile(np.abs(q), 98)), 1e-9)
    cells = np.clip(((q / scale + 1.0) * (HISTOGRAM_BINS / 2.0)).astype(np.int64), 0, HISTOGRAM_BINS - 1)
    flat_index = (cells[:, 0] * HISTOGRAM_BINS + cells[:, 1]) * HISTOGRAM_BINS + cells[:, 2]
    histogram = np.bincount(flat_index, minlength=HISTOGRAM_BINS ** 3) / len(q)
    along = np.abs(np.asarray(normals) @ R) >= FACE_COS  # (m, 3): each normal along each axis
    side = q[rows] > 0
    flat = np.asarray(flatness) <= FLATNESS_MAX
    faces = []
    for axis in range(3):
        for on_side in (side[:, axis], ~side[:, axis]):
            on = along[:, axis] & on_side
            faces += [on.mean(), flat[on].mean(), np.mean(flatness[on])] if on.any() else [0.0, 0.0, 0.0]
    return np.concatenate([histogram, faces, [view_deg, cost]])
