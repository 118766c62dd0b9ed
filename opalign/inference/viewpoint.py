"""The view prior: which of a box's 24 turns of the object frame a camera could have seen.

The network's object frame is equivariant: it is as good from any direction, and so it cannot
tell the faces of a near-box apart. A drawer's cabinet, a safe, an oven or a washer is a box
whose faces differ only in details (a handle, a seam, a door's edge), and training settles many
scans a quarter or a half turn off about one of the box's axes (docs/dev/limitations-0.1.md). No
template cost tells those turns apart: a box's back explains the points as well as its front.

The camera does. Scans are taken the way a user takes them: the object stands on its support,
the camera upright, looking at the object's front hemisphere. The training scans' GT object
rotations (camera frame) sample that distribution, and of the 24 turns of a predicted object
frame (the rotation group of the cube, applied in the canonical frame), the ones a camera could
have seen lie near a training scan's rotation; the others (the object upside down, lying on its
side, seen from behind) lie far from every one. :class:`ViewPrior` keeps the network's frame
unless a turn lies closer to the training views by :data:`TURN_MARGIN_DEG`.

The views cannot tell a quarter turn about the vertical: a camera may stand anywhere in front of
the object, so an object turned by 90 degrees about its up axis is often as plausible. Where the
category's footprint is not square, or its moving part sits on one face, the part template tells
them apart: the turns within :data:`TURN_WINDOW_DEG` of the nearest are scored by their distance
plus ``template_weight`` times the template's fit cost (:meth:`ViewPrior.turn`); the
calibration picks the weight per category (0: the views alone) from
``CalibrationConfig.template_weights``.
Or a turn classifier (:mod:`opalign.inference.turn_features`), which also reads what faces the points show
under each turn, chooses among them, and where the calibration says so among the turns of the
box frames of both the densest and the next densest side direction
(:func:`opalign.inference.face_snap.face_frames`: a door open wide may outweigh the box's faces).

This is a prior on how the scans are taken, learned from the training scans (training GT, read
only by the calibration). :mod:`opalign.calibrate` keeps it only where instance-grouped
cross-validation says it lowers the rotation error; a model trained on scans from every
direction gets none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BadInputError, ShapeError
from .face_snap import TURNS
from .frame_modes import ModeClassifier
from .turn_features import TURN_FEATURES

__all__ = ["TURN_MARGIN_DEG", "TURN_WINDOW_DEG", "ViewPrior", "block_of", "nearest_view_deg",
           "views_from_list"]

#: How much closer to the training views (degrees) a turn must bring the frame to replace the
#: network's. With the nearest view alone choosing, the shipped models' cross-validated errors
#: moved by under 1.5 degrees between 10 and 30 (5 turned too many laptop and eyeglasses scans).
TURN_MARGIN_DEG = 15.0
#: The turns scored by the template: those within this many degrees (margin included) of the nearest.
TURN_WINDOW_DEG = 30.0


def nearest_view_deg(R: np.ndarray, views: np.ndarray) -> np.ndarray:
    """(...,) float64: the geodesic angle (degrees) from each rotation R (..., 3, 3) to the
    nearest of ``views`` (K, 3, 3)."""
    R, views = np.asarray(R, dtype=np.float64), np.asarray(views, dtype=np.float64)
    if R.shape[-2:] != (3, 3):
        raise ShapeError("R", "(..., 3, 3)", R.shape)
    if views.ndim != 3 or views.shape[1:] != (3, 3) or len(views) == 0:
        raise ShapeError("views", "(K, 3, 3) with K >= 1", views.shape)
    # tr(R^T V) over every pair; the nearest view has the largest trace.
    traces = np.einsum("...ij,kij->...k", R, views).max(axis=-1)
    return np.degrees(np.arccos(np.clip((traces - 1.0) / 2.0, -1.0, 1.0)))


def block_of(counts, k: int) -> tuple[int, int]:
    """(f, j): of blocks of ``counts[f]`` items laid end to end, the block f that item k falls
    in and its index j there (the frame and the turn of a choice among several frames' turns)."""
    ends = np.cumsum(counts)
    f = int(np.searchsorted(ends, k, side="right"))
    return f, int(k - (ends[f - 1] if f else 0))


def views_from_list(values) -> np.ndarray:
    """(K, 3, 3) float64: the rotations of a record's nested list (K >= 1); BadInputError
    unless they are rotations."""
    views = np.asarray(values, dtype=np.float64)
    if (views.ndim != 3 or views.shape[1:] != (3, 3) or len(views) == 0 or not np.isfinite(views).all()
            or not np.allclose(np.einsum("kji,kjl->kil", views, views), np.eye(3), atol=1e-4)
            or not np.allclose(np.linalg.det(views), 1.0, atol=1e-4)):
        raise BadInputError("the views are not rotations (K, 3, 3)")
    return views


@dataclass
class ViewPrior:
    """The training scans' object rotations, and the turn of a predicted frame they choose.

    views (K, 3, 3) float64: GT object (root part) rotations of the training scans, canonical ->
    camera. template_weight: degrees per unit of the part template's fit cost added to each
    candidate turn's score (0: the nearest view alone chooses). classifier: the turn classifier
    (:mod:`opalign.inference.turn_features`) that chooses among the candidates instead, or None. sides: the
    box frames whose candidates it chooses among (1, or 2 with a classifier:
    :func:`opalign.inference.face_snap.face_frames`' count, :meth:`turn_among`).
    """

    views: np.ndarray
    template_weight: float = 0.0
    classifier: ModeClassifier | None = None
    sides: int = 1

    def candidates(self, R_root: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(turns (T, 3, 3), scores (T,) float64), T >= 1, best first: the turns of an object
        whose predicted root rotation is R_root (3, 3) within :data:`TURN_WINDOW_DEG` of the
        best, scored by their distance to the nearest view, every turn but the identity charged
        :data:`TURN_MARGIN_DEG`."""
        distance = nearest_view_deg(np.asarray(R_root, dtype=np.float64) @ TURNS, self.views)
        distance[1:] += TURN_MARGIN_DEG
        order = np.argsort(distance, kind="stable")
        order = order[distance[order] <= distance[order[0]] + TURN_WINDOW_DEG]
        return TURNS[order], distance[order]

    def turn(self, R_root: np.ndarray, costs=None, features=None) -> np.ndarray:
        """(3, 3) float64: the turn G to apply to every part's rotation (R -> R G) of an object
        whose predicted root rotation is R_root (3, 3). ``costs(turns (T, 3, 3)) -> (T,)``: the
        template's fit cost of each candidate turn; ``features(turns, scores (T,), costs (T,) or
        None) -> (T, TURN_FEATURES)``: their :func:`opalign.inference.turn_features.turn_features`. Each is
        asked only where there is more than one candidate and :meth:`choose` reads it."""
        turns, scores = self.candidates(R_root)
        if len(turns) == 1:
            return turns[0]
        classify = self.classifier is not None and features is not None
        costs = costs(turns) if costs is not None and (self.template_weight > 0 or classify) else None
        return turns[self.choose(scores, costs, features(turns, scores, costs) if classify else None)]

    def turn_among(self, roots: np.ndarray, costs: list, features: list) -> tuple[int, np.ndarray]:
        """(f, G (3, 3) float64): of the candidate turns of every frame f's predicted root
        rotation roots[f] (F, 3, 3) together, the one the classifier finds most probable, and its
        frame; costs[f], features[f]: :meth:`turn`'s, of frame f (the features are needed)."""
        found = [self.candidates(R) for R in roots]
        blocks = [features_of(turns, scores, None if cost_of is None else cost_of(turns))
                  for (turns, scores), cost_of, features_of in zip(found, costs, features)]
        k = self.choose(np.concatenate([scores for _, scores in found]), None, np.concatenate(blocks))
        f, j = block_of([len(turns) for turns, _ in found], k)
        return f, found[f][0][j]

    def choose(self, scores: np.ndarray, costs=None, features=None) -> int:
        """The index of the best of :meth:`candidates`' turns, given their ``scores`` (T,): the
        classifier's most probable where it and their features (T, TURN_FEATURES) are given,
        else the best score once the template's fit costs (T,), where given, weigh in."""
        if self.classifier is not None and features is not None:
            return int(np.argmax(self.classifier.probability(features)))
        if self.template_weight > 0 and costs is not None:
            scores = scores + self.template_weight * np.asarray(costs, dtype=np.float64)
        return int(np.argmin(scores))

    def to_dict(self) -> dict:
        return {"views": np.asarray(self.views, dtype=np.float64).round(6).tolist(),
                "template_weight": float(self.template_weight),
                "classifier": None if self.classifier is None else self.classifier.to_dict(), "sides": self.sides}

    @classmethod
    def from_dict(cls, obj: dict) -> "ViewPrior":
        """Inverse of :meth:`to_dict`; BadInputError if malformed."""
        try:
            views = views_from_list(obj["views"])
            weight, classifier, sides = float(obj["template_weight"]), obj["classifier"], obj["sides"]
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise BadInputError(f"not a view prior ({err})") from None
        classifier = None if classifier is None else ModeClassifier.from_dict(classifier, TURN_FEATURES)
        if not np.isfinite(weight) or weight < 0:
            raise BadInputError(f"the view prior's template weight must be >= 0, got {weight}")
        if sides not in (1, 2) or (sides == 2 and classifier is None):
            raise BadInputError(f"the view prior's sides must be 1, or 2 with a classifier, got {sides!r}")
        return cls(views, weight, classifier, int(sides))
