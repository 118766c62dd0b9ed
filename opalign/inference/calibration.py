"""What a calibration fixed, as a model file holds it: the schema predict reads.

:class:`NetCalibration` maps the network's own frame and part labels to the category's
conventions. The paper's calibration fills its first fields: the network label of each part,
each part's offset, and each joint axis's source. The supervised stages add a second frame
mode, the viewpoint prior, the part template of the articulation search and the state lines.
Predict runs them in the order of :data:`opalign.inference.stages.STAGES`.
Fitting them is :mod:`opalign.calibrate`'s job, the only reader of ground truth.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..categories import Category
from ..errors import BadInputError
from .consensus import checked_rule
from .frame_modes import FEATURES_PER_PART, ModeClassifier, part_geometry
from .observe import Observation
from .offsets import PartOffsets, network_frame_parts
from .search import PartTemplate
from .state_lines import StateCorrection
from .viewpoint import ViewPrior, nearest_view_deg, views_from_list


#: ``joint_source`` value of a joint whose axis is carried by the calibrated parent part.
FROM_PARTS = -1
#: The articulation search's restarts, by their :class:`NetCalibration` flag: from the root's
#: faces, from its shifts, with the template stretched (:mod:`opalign.inference.restarts`).
SEARCH_RESTARTS = ("root_faces", "root_shifts", "stretches")


def _mode_fits(parts: PartOffsets, labels: np.ndarray, axes: np.ndarray, pivots: np.ndarray, P: int, J: int
               ) -> bool:
    """Whether one mode's offsets, labels (a permutation) and finite axes and pivots fit P parts, J joints."""
    return (parts.num_parts == P and sorted(labels.tolist()) == list(range(P)) and axes.shape == (J, 3)
            and pivots.shape == (J, 3) and bool(np.all(np.isfinite(axes))) and bool(np.all(np.isfinite(pivots))))


def num_mode_features(num_parts: int, views) -> int:
    """The length of :func:`mode_features` for P parts, with ``views`` or without (None)."""
    return 2 * num_parts * FEATURES_PER_PART + (0 if views is None else 2)


def mode_features(first_parts: PartOffsets, first_labels: np.ndarray, second_parts: PartOffsets,
                   second_labels: np.ndarray, obs: Observation, views: np.ndarray | None) -> np.ndarray:
    """(:func:`num_mode_features`,) float64: :func:`part_geometry` of the observation's sample
    (network frame) under the first mode's labels and offsets, then under the second's; then,
    where ``views`` (K, 3, 3) are given, the angle (degrees) from each mode's root rotation to
    the nearest of them (:func:`opalign.inference.viewpoint.nearest_view_deg`).

    A near-symmetry that swaps the parts (a laptop's two slabs) leaves the geometry under both
    modes alike, but only one of them stands the object the way a camera sees it: the other
    shows it upside down or from behind, far from every training view."""
    points = obs.norm.to_norm(obs.sample)
    features, roots = [], []
    for cal_parts, net_labels in ((first_parts, first_labels), (second_parts, second_labels)):
        R, t = network_frame_parts(cal_parts, net_labels, obs)
        features.append(part_geometry(points, np.argsort(net_labels)[obs.estimate.labels], R, t))
        roots.append(R[0])
    if views is not None:
        features.append(nearest_view_deg(np.stack(roots), views))
    return np.concatenate(features)



@dataclass
class SecondMode:
    """The network's other frame mode (module docstring; :mod:`opalign.inference.frame_modes`).

    parts: per-part offsets fitted on the training scans in that mode; net_labels (P,) int64:
    the network label of each category part there; axes_canon, pivots_canon (J, 3): the mean
    joint axes and pivots of those scans (:class:`NetCalibration`; a door hinged on the other
    side has its own); classifier: P(second mode) from the features of
    :func:`mode_features`; share: the training scans in the second mode;
    error_first_deg, error_chosen_deg: their mean part rotation error under the first mode
    alone and under the mode the classifier chooses (cross-validated); views (K, 3, 3)
    float64: the training scans' GT root rotations, which the classifier measures each mode's
    object frame against, or None (a model calibrated before them: the geometry alone).
    """

    parts: PartOffsets
    net_labels: np.ndarray
    axes_canon: np.ndarray
    pivots_canon: np.ndarray
    classifier: ModeClassifier
    share: float
    error_first_deg: float
    error_chosen_deg: float
    views: np.ndarray | None = None

    def probability(self, first: "NetCalibration", obs: Observation) -> float:
        """P(the observation is in this mode rather than ``first``'s)."""
        return float(self.classifier.probability(
            mode_features(first.parts, first.net_labels, self.parts, self.net_labels, obs, self.views)))

    def to_dict(self) -> dict:
        return {"parts": self.parts.to_dict(), "net_labels": [int(v) for v in self.net_labels],
                "axes_canon": np.asarray(self.axes_canon, dtype=np.float64).tolist(),
                "pivots_canon": np.asarray(self.pivots_canon, dtype=np.float64).tolist(),
                "classifier": self.classifier.to_dict(), "share": float(self.share),
                "error_first_deg": float(self.error_first_deg), "error_chosen_deg": float(self.error_chosen_deg),
                "views": None if self.views is None else np.asarray(self.views, dtype=np.float64).round(6).tolist()}

    @classmethod
    def from_dict(cls, obj: dict, num_parts: int, num_joints: int) -> "SecondMode":
        try:
            parts = PartOffsets.from_dict(obj["parts"])
            labels = np.asarray(obj["net_labels"], dtype=np.int64)
            axes = np.asarray(obj["axes_canon"], dtype=np.float64)
            pivots = np.asarray(obj["pivots_canon"], dtype=np.float64)
            views = None if obj["views"] is None else views_from_list(obj["views"])
            classifier = ModeClassifier.from_dict(obj["classifier"], num_mode_features(num_parts, views))
            figures = [float(obj[k]) for k in ("share", "error_first_deg", "error_chosen_deg")]
        except (KeyError, TypeError, ValueError) as err:
            raise BadInputError(f"not a second frame mode ({err})") from None
        if not _mode_fits(parts, labels, axes, pivots, num_parts, num_joints):
            raise BadInputError(f"the second frame mode does not have {num_parts} parts and {num_joints} joints")
        return cls(parts, labels, axes, pivots, classifier, *figures, views)


@dataclass
class NetCalibration:
    """What the calibration fixed (module docstring). P parts, J joints, category order.

    parts: per-part offsets (:class:`opalign.inference.offsets.PartOffsets`, network units).
    net_labels (P,) int64: the network label of each category part.
    joint_source (J,) int64: the network joint giving each category joint's axis, or
        :data:`FROM_PARTS`.
    axes_canon (J, 3) float64: unit mean joint direction in the parent's canonical frame over
        the training scans (signed like the category's nominal axis).
    pivots_canon (J, 3) float64: mean pivot in the parent's canonical frame, network units.
    direction_error_deg (J,) float64: training median direction error of the chosen source.
    second: the second frame mode, or None (one mode, or a model calibrated before modes).
    template: the articulation search's part template (its flags say what predict takes of
        it), or None (a model calibrated before it, or too few instances).
    view_prior: the turn of the object frame chosen by the training views, or None (not kept,
        or a model calibrated before it).
    box_frame: whether the object frame is snapped onto the visible faces first.
    frames_cross_validated: the cross-validated mean part rotation error (degrees) of each way
        of correcting the object frame the calibration tried, by name, or None (not tried).
    state_correction: the line per joint that predict takes its states through
        (:mod:`opalign.inference.state_lines`), or None (not kept, or a model calibrated before it).
    root_faces: whether predict snaps the root onto the faces of the points the search gave
        it and searches again from there (:func:`opalign.inference.restarts.search_from_faces`;
        False for a model calibrated before it); root_faces_cross_validated: the
        cross-validated mean part rotation error (degrees) without it and with it, or None (not
        tried).
    root_shifts, root_shifts_cross_validated: the same for searching again from the root
        shifted across its horizontal axes (:func:`opalign.inference.restarts.search_from_shifts`).
    stretches, stretches_cross_validated: the same for searching again with the template
        stretched (:func:`opalign.inference.restarts.search_from_stretches`), before the root's
        faces and shifts, which then search with the stretched template where it fits better.
    drop_strays: whether the network's sample leaves stray returns out
        (:func:`opalign.data.strays.sample_without_strays`), at predict and in any fit of this
        calibration again. True for a calibration fitted since the filter, though the training
        scans' pools (``TrainConfig.pool_points``, 2048) leave no room for the filter's reference,
        so that it fits on plain samples as the shipped models did (for which a validation split
        chose the filter for eight of nine, all but the suitcase: scripts/train_models.py
        --strays); False for a model
        calibrated before the filter, unless that choice was made again.
    consensus: which of :data:`opalign.inference.consensus.SAMPLES` samples' predictions predict
        keeps where a scan holds more points than a sample (:mod:`opalign.inference.consensus`), a
        rule of :data:`opalign.inference.consensus.CONSENSUS_RULES` chosen on a validation split
        (scripts/train_models.py --consensus); "one" (the first sample alone) for a model
        calibrated before it, or where no rule gained.
    labelled_scans: how many labelled scans the calibration read (0: none; see
        :func:`learned_frame`).
    part_icp: whether predict refines the network's part poses against its own
        reconstruction (:func:`opalign.inference.refine_part_poses`) before the rest.
    template_frame: whether predict poses the parts from the shared template's frame rather
        than the instance's reconstruction's (:func:`opalign.inference.to_template_frame`).
    """

    parts: PartOffsets
    net_labels: np.ndarray
    joint_source: np.ndarray
    axes_canon: np.ndarray
    pivots_canon: np.ndarray
    direction_error_deg: np.ndarray
    second: SecondMode | None = None
    template: PartTemplate | None = None
    view_prior: ViewPrior | None = None
    box_frame: bool = False
    frames_cross_validated: dict | None = None
    state_correction: StateCorrection | None = None
    root_faces: bool = False
    root_faces_cross_validated: list | None = None
    drop_strays: bool = True
    root_shifts: bool = False
    root_shifts_cross_validated: list | None = None
    stretches: bool = False
    stretches_cross_validated: list | None = None
    consensus: str = "one"
    labelled_scans: int | None = None
    part_icp: bool = False
    template_frame: bool = False

    @property
    def learned_frame(self) -> bool:
        """Whether predict reports the network's own learned frame and part labels (no labelled
        scan was read), with parts named ``part0``, ``part1``..."""
        return self.labelled_scans == 0

    def to_dict(self) -> dict:
        return {
            "parts": self.parts.to_dict(),
            "net_labels": [int(v) for v in self.net_labels],
            "joint_source": [int(v) for v in self.joint_source],
            "axes_canon": np.asarray(self.axes_canon, dtype=np.float64).tolist(),
            "pivots_canon": np.asarray(self.pivots_canon, dtype=np.float64).tolist(),
            "direction_error_deg": np.asarray(self.direction_error_deg, dtype=np.float64).tolist(),
            "second_mode": None if self.second is None else self.second.to_dict(),
            "template": None if self.template is None else self.template.to_dict(),
            "view_prior": None if self.view_prior is None else self.view_prior.to_dict(),
            "box_frame": bool(self.box_frame),
            "frames_cross_validated": self.frames_cross_validated,
            "state_correction": None if self.state_correction is None else self.state_correction.to_dict(),
            "drop_strays": bool(self.drop_strays),
            "consensus": str(self.consensus),
            "labelled_scans": self.labelled_scans,
            "part_icp": bool(self.part_icp),
            "template_frame": bool(self.template_frame),
            **{step: bool(getattr(self, step)) for step in SEARCH_RESTARTS},
            **{f"{step}_cross_validated": getattr(self, f"{step}_cross_validated") for step in SEARCH_RESTARTS},
        }

    def for_observation(self, obs: Observation) -> "NetCalibration":
        """The one-mode calibration this observation is in (:meth:`in_mode`), as the second
        mode's classifier says."""
        return self.in_mode(self.second is not None and self.second.probability(self, obs) > 0.5)

    def in_mode(self, second: bool) -> "NetCalibration":
        """The one-mode calibration of the first mode (itself) or, where ``second`` (and there is
        one), of the second: its labels, offsets and joints."""
        mode = self.second
        if mode is None or not second:
            return self
        return dataclasses.replace(self, parts=mode.parts, net_labels=mode.net_labels,
                                   axes_canon=mode.axes_canon, pivots_canon=mode.pivots_canon, second=None)

    @classmethod
    def from_dict(cls, obj: dict, category: Category) -> "NetCalibration":
        """Inverse of :meth:`to_dict`, checked against ``category``; BadInputError if malformed."""
        try:
            parts = PartOffsets.from_dict(obj["parts"])
            labels = np.asarray(obj["net_labels"], dtype=np.int64)
            source = np.asarray(obj["joint_source"], dtype=np.int64)
            axes = np.asarray(obj["axes_canon"], dtype=np.float64)
            pivots = np.asarray(obj["pivots_canon"], dtype=np.float64)
            errors = np.asarray(obj["direction_error_deg"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as err:
            raise BadInputError(f"not a calibration of the opalign method ({err})") from None
        P, J = category.num_parts, category.num_joints
        if (not _mode_fits(parts, labels, axes, pivots, P, J) or source.shape != (J,)
                or source.min(initial=FROM_PARTS) < FROM_PARTS or source.max(initial=0) >= J
                or errors.shape != (J,)):
            raise BadInputError(f"the calibration does not fit category {category.name!r} "
                                f"({P} parts, {J} joints)")
        try:
            second, template, views, states, figures = (
                obj[k] for k in ("second_mode", "template", "view_prior", "state_correction", "frames_cross_validated"))
            steps = {key: obj[f"{key}_cross_validated"] for key in SEARCH_RESTARTS}
            flags = {k: bool(obj[k]) for k in ("box_frame", "drop_strays", "part_icp", "template_frame", *SEARCH_RESTARTS)}
            labelled, consensus = obj["labelled_scans"], obj["consensus"]
        except KeyError as err:
            raise BadInputError(f"not a calibration of the opalign method (no {err})") from None
        second = None if second is None else SecondMode.from_dict(second, P, J)
        template = None if template is None else PartTemplate.from_dict(template, category)
        views = None if views is None else ViewPrior.from_dict(views)
        try:
            figures = None if figures is None else {str(k): float(v) for k, v in figures.items()}
            steps = {key: None if v is None else [float(x) for x in v] for key, v in steps.items()}
        except (AttributeError, TypeError, ValueError) as err:
            raise BadInputError(f"not a calibration of the opalign method ({err})") from None
        states = None if states is None else StateCorrection.from_dict(states, J)
        for key, v in steps.items():
            if v is not None and len(v) != 2:
                raise BadInputError(f"not a calibration of the opalign method ({key}_cross_validated holds two "
                                    "figures)")
        try:
            consensus = checked_rule(consensus)
        except BadInputError as err:
            raise BadInputError(f"not a calibration of the opalign method ({err.problem})") from None
        return cls(parts, labels, source, axes, pivots, errors, second, template, views,
                   frames_cross_validated=figures, state_correction=states, **flags,
                   **{f"{step}_cross_validated": v for step, v in steps.items()}, consensus=consensus,
                   labelled_scans=_labelled_count(labelled))


def _labelled_count(value) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise BadInputError(f"not a calibration of the opalign method (labelled_scans {value!r})")
    return value


def learned_frame(category: Category) -> NetCalibration:
    """The calibration of a network trained without any labelled scan: every part's pose is
    the network's own (its reconstruction frame, identity offsets, normalised units), its
    labels are the network's, and each joint's axis is the network's joint between them."""
    P, J = category.num_parts, category.num_joints
    parts = PartOffsets(np.tile(np.eye(3), (P, 1, 1)), np.zeros((P, 3)), np.ones(P), 0)
    return NetCalibration(parts, np.arange(P, dtype=np.int64), np.arange(J, dtype=np.int64), np.zeros((J, 3)),
                          np.zeros((J, 3)), np.full(J, np.nan), drop_strays=False, labelled_scans=0)
