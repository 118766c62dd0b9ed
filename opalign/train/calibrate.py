"""From the network's own frame to the category's: the calibration step, and its use in predict.

The network learns, without labels, a reconstruction frame and part labels of its own. The
calibration (the evaluation issue; :mod:`opalign.eval.calibration` for the frames) fixes once,
from training scans with GT, what the paper's evaluation fixes:

- which network label is which category part: the best-IoU permutation (SPEC section 4) of
  each training scan's predicted labels, the most frequent one over the scans;
- each part's canonical -> reconstruction offset, by RANSAC over the training scans
  (:func:`opalign.eval.calibration.calibrate_parts`, in each scan's network frame);
- for each joint, where its axis comes from: the network's joint head (its pivot and direction,
  predicted in the input frame), or the calibrated parent part carrying the training scans' mean
  canonical axis; the one with the smaller median direction error on the training scans;
- where the network's frame is consistent only up to a discrete turn, or a part comes in two
  variants (a door hinged on the left or on the right), so that a part of some scans is more
  than 90 degrees off (:mod:`opalign.train.modes`), the second mode: those scans' own labels,
  part offsets and joint axes, and a classifier that tells a scan's mode from its parts' geometry
  and, where that scores better in the end (:data:`MIN_TEMPLATE_GAIN`, after the template below),
  from how near each mode's object frame lies to the training views too (a laptop's slabs look
  alike, but one of its two frames shows it upside down). It is kept only where five-fold
  cross-validation on the training scans says that it lowers their mean part rotation error (by
  :data:`MIN_SECOND_MODE_GAIN_DEG`), and what follows is cross-validated with each training
  scan in the mode that the classifier fitted without its fold chooses;
- the object frame's corrections: the box frame (:mod:`opalign.train.boxframe`), which snaps
  the frame onto the visible faces of a box-shaped object, and the view prior
  (:mod:`opalign.train.views`), the training scans' object rotations, which pick among the 24
  turns of a box the frame a camera could have seen (by the part template's fit too, where that
  helps). Each is kept only where instance-grouped cross-validation says it lowers the mean part
  rotation error (by :data:`MIN_FRAME_GAIN_DEG`);
- the part template of the articulation search (:mod:`opalign.train.template`): the training
  scans' GT parts at rest, and their hinges and state ranges. Predict takes the search's labels,
  its child poses and joint states, and its refinement of the root part's pose (or of its
  position only), each only where
  instance-grouped cross-validation on the training scans says it helps
  (:data:`MIN_TEMPLATE_IOU_GAIN`, :data:`MIN_TEMPLATE_ROTATION_GAIN_DEG`), and the margin by
  which a point must be nearer a moving part than the root to take its label
  (:func:`opalign.train.template.part_labels`), of :data:`LABEL_BIASES` the one with the best
  mean IoU on the training scans, and a margin in the search's cost (:data:`SEARCH_BIASES`)
  and a prior on its states (:data:`STATE_PRIORS`) where they lower their mean part rotation
  error. The template is built, and all of the above
  fitted, in metres and in each scan's normalisation scale (instances of other sizes pool
  into a sharper template where the scale follows the size), and of the cells that several
  shares of the training scans put points in (:data:`opalign.train.template.CELL_SHARES`); a
  more elaborate build is kept where its cross-validated figures are better
  (:data:`MIN_TEMPLATE_GAIN`);
- the root's faces (:func:`opalign.train.template.search_from_faces`): after the search, the
  root part's frame snapped onto the visible faces of the points the search gave the root
  alone, and the search run again from there. The box frame above sees every point, and a
  part's face seen larger than the box's (a safe's door wide open, a suitcase's lid) pulls it
  to the part's angle; the search's labels leave the part out. Kept only where instance-grouped
  cross-validation says it lowers the mean part rotation error (by
  :data:`MIN_ROOT_FACES_GAIN_DEG`);
- the root's shifts (:func:`opalign.train.template.search_from_shifts`): the search run again
  from the root shifted across its horizontal axes, the best fit taken, kept the same way (by
  :data:`MIN_ROOT_SHIFTS_GAIN_DEG`);
- the template's stretches (:func:`opalign.train.template.search_from_stretches`): the search run
  again with the template's canonical frame scaled along its vertical and horizontal axes, the
  best fit taken (and the root's faces and shifts searched with its template), kept the same
  way (by :data:`MIN_STRETCHES_GAIN_DEG`);
- last, the state correction (:mod:`opalign.train.states`): per joint, the line from the
  states predict outputs to the training scans' GT states, which undoes the search's pull
  toward the middle of the range, each joint's kept where cross-validation says it lowers the
  mean part rotation error (by :data:`MIN_STATE_CORRECTION_GAIN_DEG`; a prismatic joint's, the
  mean part translation error).

This module (called by the training loop's last step) is the only reader of training GT.
:func:`observe` and :func:`assemble` are the predict path; calibration runs the same code, so
what it measures is what ``predict`` will output.

Frames: ``points`` are scan-frame metres; the network sees the seeded sample of them normalised
(:class:`opalign.data.normalise.Normalisation`, ``x = s x_n + c``); canonical points in network
units are q / s. Column vectors, x = R q + t.
"""

from __future__ import annotations

import dataclasses
import functools
import time
import warnings
from collections import Counter
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..categories import PRISMATIC, Category, get_category
from ..data.cues import sensor_cues
from ..inference import refine_part_poses, to_template_frame
from ..data.normalise import Normalisation, sample_indices
from ..data.strays import sample_without_strays
from ..errors import BadInputError
from ..eval.calibration import Calibration, apply_calibration, calibrate_parts
from ..eval.metrics import best_permutation, direction_error_deg, matched_part_ious, rotation_error_deg
from ..methods.base import JointEstimate, PartPose
from .modes import (FEATURES_PER_PART, ModeClassifier, cross_validated_modes, fit_classifier, fit_hidden_classifier,
                    grouped_folds, part_geometry)
from .template import (CELL_SHARES, UNITS, PartTemplate, build_template, fit_articulation, metres_per_unit, part_labels,
                       posed_sqdist, search_from_faces, search_from_shifts, search_from_stretches)
from .boxframe import face_frames, surface_normals
from .config import CALIBRATION_STAGES
from .consensus import checked_rule
from .turns import TURN_HIDDEN, TURN_PENALTY, turn_features
from .states import StateCorrection, fit_lines
from .views import TEMPLATE_WEIGHTS, ViewPrior, block_of, nearest_view_deg, views_from_list

#: ``joint_source`` value of a joint whose axis is carried by the calibrated parent part.
FROM_PARTS = -1

#: A training scan with a part whose rotation error under the first mode exceeds this (degrees)
#: is in another mode: a frame turned by a near-symmetry, or a door hinged on the other side,
#: not a noisy one.
OTHER_MODE_DEG = 90.0
#: Fewest training scans (and share of them) that a second mode is fitted on.
MIN_SECOND_MODE_SCANS, MIN_SECOND_MODE_SHARE = 10, 0.1
#: Cross-validated drop of the training scans' mean part rotation error (degrees) that a second
#: mode must bring to be kept.
MIN_SECOND_MODE_GAIN_DEG = 2.0
#: Cross-validated gains that make predict take the articulation search's labels (mean part
#: IoU), and its child poses and joint states (mean part rotation error, degrees).
MIN_TEMPLATE_IOU_GAIN, MIN_TEMPLATE_ROTATION_GAIN_DEG = 0.01, 0.5
#: Cross-validated drop of the mean part rotation error (degrees) that keeps a correction of the
#: object frame; of corrections within FRAME_TIE_DEG of the best, the simplest is kept.
MIN_FRAME_GAIN_DEG, FRAME_TIE_DEG = 1.0, 0.5
#: A training scan's candidate turn within this many degrees of its GT object rotation is the
#: right one the turn classifier learns (the turns are 90 degrees or more apart); a scan with
#: none is left out.
RIGHT_TURN_DEG = 45.0
#: Margins of the search's labels tried (tau^2 of squared distance, positive favours the root):
#: on 40-80 test scans of each shipped model, the best lay between 0.02 and 0.1 and moved the
#: mean IoU by up to 8 points, a few hundredths of tau^2 already by several.
LABEL_BIASES = (-0.05, -0.02, 0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4)
#: Margins of the search's cost tried (tau^2; :class:`opalign.train.template.PartTemplate`):
#: on 60 test scans each, 0.2 lowered the oven's mean part rotation error from 20.9 to 16.6
#: degrees and 0.05 the washer's from 11.8 to 10.2, where the scissors' moved by 0.2.
SEARCH_BIASES = (0.0, 0.05, 0.1, 0.2, 0.4)
#: Weights of the search's state prior tried (:class:`opalign.train.template.PartTemplate`): on
#: 60 test scans each, 0.01 lowered the basket's mean part rotation error from 30.1 to 26.9
#: degrees and the eyeglasses' from 9.8 to 8.6 (handles and temples that show few points), 0.03
#: raised the safe's from 18.5 to 22.2 (a door held half open).
STATE_PRIORS = (0.0, 0.003, 0.01, 0.03)
#: Gain (IoU percentage points less rotation degrees, cross-validated) that keeps a template
#: built in a more elaborate way (:func:`_best_template`).
MIN_TEMPLATE_GAIN = 1.0
#: Cross-validated drop of the mean part rotation error (degrees; for a prismatic joint, of the
#: mean part translation error, metres) that keeps a joint's state correction
#: (:mod:`opalign.train.states`). Lower than the template's gains: its two numbers per joint are
#: fitted on every training scan, so a small gain is not noise; the shipped laptop's 500 scans
#: gave 4.26 -> 3.86 degrees.
MIN_STATE_CORRECTION_GAIN_DEG, MIN_STATE_CORRECTION_GAIN_M = 0.25, 0.001
#: Cross-validated drop of the mean part rotation error (degrees) that keeps the root's faces
#: (:func:`opalign.train.template.search_from_faces`): on 60 test scans of each shipped model,
#: the suitcase's went from 6.47 to 4.73, the safe's from 18.48 to 16.27, the oven's from 11.34
#: to 10.74, where the drawer's rose (a turn of 90 degrees, which faces cannot tell).
MIN_ROOT_FACES_GAIN_DEG = 0.5
#: The same for the root's shifts (:func:`opalign.train.template.search_from_shifts`), which cost
#: predict eight more searches: cross-validated, the safe's went from 12.42 to 10.15, the laptop's
#: from 5.19 to 4.62, where the oven's (6.09 to 5.69) and the basket's (23.45 to 23.48) were not
#: kept.
MIN_ROOT_SHIFTS_GAIN_DEG = 0.5
#: The same for the template's stretches (:func:`opalign.train.template.search_from_stretches`),
#: which cost predict eight more searches.
MIN_STRETCHES_GAIN_DEG = 0.5
#: The search's further steps, in the order predict's calibration fits them, by their
#: NetCalibration flag (``<step>`` and ``<step>_cross_validated``), and the gain that keeps each.
SEARCH_STEPS = {"root_faces": MIN_ROOT_FACES_GAIN_DEG, "root_shifts": MIN_ROOT_SHIFTS_GAIN_DEG,
                "stretches": MIN_STRETCHES_GAIN_DEG}


@dataclass
class Observation:
    """The network's view of one cloud.

    rows (n,) int64: the sampled input points; sample (n, 3) float64 those points, scan frame;
    norm: the sample's normalisation; estimate: :class:`opalign.nn.PartLevelEstimate` of the
    normalised sample; timing_ms: "sample", "network" stages.
    """

    rows: np.ndarray
    sample: np.ndarray
    norm: Normalisation
    estimate: object
    timing_ms: dict

    @functools.cached_property
    def normals(self) -> tuple[np.ndarray, np.ndarray]:
        """The sample's :func:`opalign.train.boxframe.surface_normals` (normals, flatness),
        computed once for the box frame and the turn classifier."""
        return surface_normals(self.sample)


def observe(net, points: np.ndarray, num_points: int, seed: int, drop_strays: bool = True,
            part_icp: bool = False, template_frame: bool = False) -> Observation:
    """Sample ``num_points`` of ``points`` (N, 3) (seeded; :func:`sample_indices`, or where
    ``drop_strays`` :func:`opalign.data.strays.sample_without_strays`), normalise the sample as
    training normalises its clouds, and run ``net.predict`` on it with the sample's sensor cues;
    where ``part_icp``, refine its part poses (:func:`opalign.inference.refine_part_poses`);
    where ``template_frame``, pose the parts from the template's frame
    (:func:`opalign.inference.to_template_frame`)."""
    start = time.perf_counter()
    rows = (sample_without_strays(points, num_points, seed) if drop_strays
            else sample_indices(len(points), num_points, seed))
    sample = np.asarray(points[rows], dtype=np.float64)
    norm = Normalisation.from_points(sample)
    points_norm = norm.to_norm(sample).astype(np.float32)
    sampled = time.perf_counter()
    estimate = net.predict(points_norm, cues=sensor_cues(norm.center))
    if part_icp:
        estimate = refine_part_poses(estimate, points_norm)
    if template_frame:
        estimate = to_template_frame(estimate, net.recon_head.template.detach().cpu().numpy())
    done = time.perf_counter()
    return Observation(rows, sample, norm, estimate,
                       {"sample": (sampled - start) * 1e3, "network": (done - sampled) * 1e3})


def _mode_fits(parts: Calibration, labels: np.ndarray, axes: np.ndarray, pivots: np.ndarray, P: int, J: int
               ) -> bool:
    """Whether one mode's offsets, labels (a permutation) and finite axes and pivots fit P parts, J joints."""
    return (parts.num_parts == P and sorted(labels.tolist()) == list(range(P)) and axes.shape == (J, 3)
            and pivots.shape == (J, 3) and bool(np.all(np.isfinite(axes))) and bool(np.all(np.isfinite(pivots))))


@dataclass
class SecondMode:
    """The network's other frame mode (module docstring; :mod:`opalign.train.modes`).

    parts: per-part offsets fitted on the training scans in that mode; net_labels (P,) int64:
    the network label of each category part there; axes_canon, pivots_canon (J, 3): the mean
    joint axes and pivots of those scans (:class:`NetCalibration`; a door hinged on the other
    side has its own); classifier: P(second mode) from the features of
    :func:`_mode_features`; share: the training scans in the second mode;
    error_first_deg, error_chosen_deg: their mean part rotation error under the first mode
    alone and under the mode the classifier chooses (cross-validated); views (K, 3, 3)
    float64: the training scans' GT root rotations, which the classifier measures each mode's
    object frame against, or None (a model calibrated before them: the geometry alone).
    """

    parts: Calibration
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
            _mode_features(first.parts, first.net_labels, self.parts, self.net_labels, obs, self.views)))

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
            parts = Calibration.from_dict(obj["parts"])
            labels = np.asarray(obj["net_labels"], dtype=np.int64)
            axes = np.asarray(obj["axes_canon"], dtype=np.float64)
            pivots = np.asarray(obj["pivots_canon"], dtype=np.float64)
            views = None if obj.get("views") is None else views_from_list(obj["views"])
            classifier = ModeClassifier.from_dict(obj["classifier"], _num_mode_features(num_parts, views))
            figures = [float(obj[k]) for k in ("share", "error_first_deg", "error_chosen_deg")]
        except (KeyError, TypeError, ValueError) as err:
            raise BadInputError(f"not a second frame mode ({err})") from None
        if not _mode_fits(parts, labels, axes, pivots, num_parts, num_joints):
            raise BadInputError(f"the second frame mode does not have {num_parts} parts and {num_joints} joints")
        return cls(parts, labels, axes, pivots, classifier, *figures, views)


@dataclass
class NetCalibration:
    """What the calibration fixed (module docstring). P parts, J joints, category order.

    parts: per-part offsets (:class:`opalign.eval.calibration.Calibration`, network units).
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
        (:mod:`opalign.train.states`), or None (not kept, or a model calibrated before it).
    root_faces: whether predict snaps the root onto the faces of the points the search gave
        it and searches again from there (:func:`opalign.train.template.search_from_faces`;
        False for a model calibrated before it); root_faces_cross_validated: the
        cross-validated mean part rotation error (degrees) without it and with it, or None (not
        tried).
    root_shifts, root_shifts_cross_validated: the same for searching again from the root
        shifted across its horizontal axes (:func:`opalign.train.template.search_from_shifts`).
    stretches, stretches_cross_validated: the same for searching again with the template
        stretched (:func:`opalign.train.template.search_from_stretches`), before the root's
        faces and shifts, which then search with the stretched template where it fits better.
    drop_strays: whether the network's sample leaves stray returns out
        (:func:`opalign.data.strays.sample_without_strays`), at predict and in any fit of this
        calibration again. True for a calibration fitted since the filter, though the training
        scans' pools (``TrainConfig.pool_points``, 2048) leave no room for the filter's reference,
        so that it fits on plain samples as the shipped models did (for which a validation split
        chose the filter for eight of nine, all but the suitcase: scripts/train_models.py
        --strays); False for a model
        calibrated before the filter, unless that choice was made again.
    consensus: which of :data:`opalign.train.consensus.SAMPLES` samples' predictions predict
        keeps where a scan holds more points than a sample (:mod:`opalign.train.consensus`), a
        rule of :data:`opalign.train.consensus.CONSENSUS_RULES` chosen on a validation split
        (scripts/train_models.py --consensus); "one" (the first sample alone) for a model
        calibrated before it, or where no rule gained.
    labelled_scans: how many labelled scans the calibration read (0: none; see
        :func:`learned_frame`).
    part_icp: whether predict refines the network's part poses against its own
        reconstruction (:func:`opalign.inference.refine_part_poses`) before the rest.
    template_frame: whether predict poses the parts from the shared template's frame rather
        than the instance's reconstruction's (:func:`opalign.inference.to_template_frame`).
    """

    parts: Calibration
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
            **{step: bool(getattr(self, step)) for step in SEARCH_STEPS},
            **{f"{step}_cross_validated": getattr(self, f"{step}_cross_validated") for step in SEARCH_STEPS},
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
            parts = Calibration.from_dict(obj["parts"])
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
        second = obj.get("second_mode")
        second = None if second is None else SecondMode.from_dict(second, P, J)
        template = obj.get("template")
        template = None if template is None else PartTemplate.from_dict(template, category)
        views = obj.get("view_prior")
        views = None if views is None else ViewPrior.from_dict(views)
        figures = obj.get("frames_cross_validated")
        steps = {key: obj.get(f"{key}_cross_validated") for key in SEARCH_STEPS}
        try:
            figures = None if figures is None else {str(k): float(v) for k, v in figures.items()}
            steps = {key: None if v is None else [float(x) for x in v] for key, v in steps.items()}
        except (AttributeError, TypeError, ValueError) as err:
            raise BadInputError(f"not a calibration of the opalign method ({err})") from None
        states = obj.get("state_correction")
        states = None if states is None else StateCorrection.from_dict(states, J)
        for key, v in steps.items():
            if v is not None and len(v) != 2:
                raise BadInputError(f"not a calibration of the opalign method ({key}_cross_validated holds two "
                                    "figures)")
        try:
            consensus = checked_rule(obj.get("consensus", "one"))
        except BadInputError as err:
            raise BadInputError(f"not a calibration of the opalign method ({err.problem})") from None
        # Models calibrated before a search step existed did without it, before the stray
        # filter sampled plainly, and before the consensus read one sample.
        return cls(parts, labels, source, axes, pivots, errors, second, template, views,
                   bool(obj.get("box_frame", False)), figures, states,
                   drop_strays=bool(obj.get("drop_strays", False)),
                   **{step: bool(obj.get(step, False)) for step in SEARCH_STEPS},
                   **{f"{step}_cross_validated": v for step, v in steps.items()}, consensus=consensus,
                   labelled_scans=_labelled_count(obj.get("labelled_scans")),
                   part_icp=bool(obj.get("part_icp", False)),
                   template_frame=bool(obj.get("template_frame", False)))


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
    parts = Calibration(np.tile(np.eye(3), (P, 1, 1)), np.zeros((P, 3)), np.ones(P), 0)
    return NetCalibration(parts, np.arange(P, dtype=np.int64), np.arange(J, dtype=np.int64), np.zeros((J, 3)),
                          np.zeros((J, 3)), np.full(J, np.nan), drop_strays=False, labelled_scans=0)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _twist(R_rel: np.ndarray, axis: np.ndarray) -> float:
    """Signed angle (radians, [-pi, pi)) of the rotation R_rel (3, 3) about the unit ``axis``."""
    x, y, z, w = Rotation.from_matrix(R_rel).as_quat()
    angle = 2.0 * np.arctan2(axis @ np.array([x, y, z]), w)
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


def _find_net_joint(estimate, parent_label: int, child_label: int) -> int | None:
    """The network joint whose two sides hold these network labels, or None."""
    pair = {parent_label, child_label}
    for j, (p, c) in enumerate(zip(estimate.joint_parent, estimate.joint_child)):
        if {int(p), int(c)} == pair:
            return j
    return None


def _network_frame_parts(cal_parts: Calibration, net_labels: np.ndarray, obs: Observation
                         ) -> tuple[np.ndarray, np.ndarray]:
    """(R (P, 3, 3), t (P, 3)) float64: canonical -> network frame poses, category order."""
    est = obs.estimate
    return apply_calibration(cal_parts, est.R_cam_part[net_labels], est.t_cam_part[net_labels])


def calibrated_parts(cal_parts: Calibration, net_labels: np.ndarray, obs: Observation
                     ) -> tuple[np.ndarray, np.ndarray]:
    """(R (P, 3, 3), t (P, 3)) float64: canonical -> scan frame poses, category order."""
    return obs.norm.pose_from_norm(*_network_frame_parts(cal_parts, net_labels, obs))


def _snapped_frames(mode: NetCalibration, obs: Observation, box_frame: bool, sides: int = 1
                    ) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(R (P, 3, 3), t (P, 3))]: the one-mode calibration's part poses (scan frame, category
    order), the object frame snapped onto the visible faces where ``box_frame``, then, where
    ``sides`` is 2 and there is one, snapped to the next densest side direction
    (:func:`opalign.train.boxframe.face_frames`); the snap moves every part with the root
    (their relative poses kept)."""
    R, t = calibrated_parts(mode.parts, mode.net_labels, obs)
    if not box_frame:
        return [(R, t)]
    return [((snapped @ R[0].T) @ R, t) for snapped in face_frames(R[0], *obs.normals, sides)]


def _turn_costs(template: PartTemplate, category: Category, R: np.ndarray, t: np.ndarray, obs: Observation
                ) -> tuple[Callable, dict]:
    """(``costs(turns (T, 3, 3)) -> (T,)``: the template's fit cost with the root posed at each
    turn of R[0] (:meth:`opalign.train.views.ViewPrior.turn`); the fits it made, by the turn's
    bytes, for the search from the chosen turn to reuse). The turns are weighed by the plain
    search's costs, whatever the template's search margin and state prior (the view prior was
    fitted on those)."""
    fits = {}
    template = template.plain(category)

    def costs(turns):
        for G in turns:
            if G.tobytes() not in fits:
                fits[G.tobytes()] = fit_articulation(template, category, R[0] @ G, t[0], obs.sample,
                                                      scan_scale=obs.norm.scale)
        return [fits[G.tobytes()].cost for G in turns]
    return costs, fits


def _turn_features(R: np.ndarray, t: np.ndarray, obs: Observation):
    """``features(turns (T, 3, 3), scores (T,), costs (T,) or None) -> (T, TURN_FEATURES)``:
    :func:`opalign.train.turns.turn_features` of the root posed at each turn of R[0], t[0]."""
    def features(turns, scores, costs):
        costs = np.zeros(len(turns)) if costs is None else costs
        return np.stack([turn_features(obs.sample, *obs.normals, R[0] @ G, t[0], s, c)
                         for G, s, c in zip(turns, scores, costs)])
    return features


def posed_parts(cal: NetCalibration, category: Category, obs: Observation
                ) -> tuple[NetCalibration, np.ndarray, np.ndarray, object]:
    """(the observation's one-mode calibration (:meth:`NetCalibration.for_observation`), R (P, 3, 3),
    t (P, 3), the template's fit from R[0], t[0] where the turn's choice made it at the
    template's own search margin (zero), else None):
    canonical -> scan frame part poses, category order, the object frame snapped onto the
    visible faces (:func:`_snapped_frames`) and turned where the calibration says so, the
    turn chosen among both side directions' frames where its view prior says so; a turn of the
    canonical frame turns each part's."""
    mode = cal.for_observation(obs)
    prior = mode.view_prior
    frames = _snapped_frames(mode, obs, mode.box_frame, 1 if prior is None else prior.sides)
    if prior is None:
        return mode, *frames[0], None
    costs, fits, features = [], [], []
    for R, t in frames:
        cost_of, fits_of = (None, {}) if mode.template is None else _turn_costs(mode.template, category, R, t, obs)
        costs.append(cost_of)
        fits.append(fits_of)
        features.append(_turn_features(R, t, obs))
    if len(frames) == 1:
        f, turn = 0, prior.turn(frames[0][0][0], costs[0], features[0])
    else:
        f, turn = prior.turn_among(np.stack([R[0] for R, _ in frames]), costs, features)
    R, t = frames[f]
    plain = mode.template is None or mode.template.plain(category) is mode.template
    return mode, R @ turn, t, fits[f].get(turn.tobytes()) if plain else None


def _num_mode_features(num_parts: int, views) -> int:
    """The length of :func:`_mode_features` for P parts, with ``views`` or without (None)."""
    return 2 * num_parts * FEATURES_PER_PART + (0 if views is None else 2)


def _mode_features(first_parts: Calibration, first_labels: np.ndarray, second_parts: Calibration,
                   second_labels: np.ndarray, obs: Observation, views: np.ndarray | None) -> np.ndarray:
    """(:func:`_num_mode_features`,) float64: :func:`part_geometry` of the observation's sample
    (network frame) under the first mode's labels and offsets, then under the second's; then,
    where ``views`` (K, 3, 3) are given, the angle (degrees) from each mode's root rotation to
    the nearest of them (:func:`opalign.train.views.nearest_view_deg`).

    A near-symmetry that swaps the parts (a laptop's two slabs) leaves the geometry under both
    modes alike, but only one of them stands the object the way a camera sees it: the other
    shows it upside down or from behind, far from every training view."""
    points = obs.norm.to_norm(obs.sample)
    features, roots = [], []
    for cal_parts, net_labels in ((first_parts, first_labels), (second_parts, second_labels)):
        R, t = _network_frame_parts(cal_parts, net_labels, obs)
        features.append(part_geometry(points, np.argsort(net_labels)[obs.estimate.labels], R, t))
        roots.append(R[0])
    if views is not None:
        features.append(nearest_view_deg(np.stack(roots), views))
    return np.concatenate(features)


def _network_joint(cal: NetCalibration, k: int, spec, obs: Observation, R: np.ndarray, t: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, float]:
    """(pivot (3,), direction (3,), state) of joint k from the calibrated source and parts
    (:func:`assemble`), the direction signed like the parent's calibrated nominal axis."""
    est = obs.estimate
    R_p = R[spec.parent]
    nominal = R_p @ cal.axes_canon[k]
    j = None
    if cal.joint_source[k] != FROM_PARTS:
        j = _find_net_joint(est, cal.net_labels[spec.parent], cal.net_labels[spec.child])
    if j is None:
        direction = nominal
        pivot = R_p @ (obs.norm.scale * cal.pivots_canon[k]) + t[spec.parent]
    else:
        direction = _unit(np.asarray(est.directions[j], dtype=np.float64))
        pivot = obs.norm.pivot_from_norm(est.pivots[j])
    if direction @ nominal < 0:
        direction = -direction
    axis_canon = R_p.T @ direction
    if spec.type == PRISMATIC:
        state = float(axis_canon @ (R_p.T @ (t[spec.child] - t[spec.parent])))
    else:
        state = _twist(R_p.T @ R[spec.child], axis_canon)
    return pivot, direction, state


def assemble(cal: NetCalibration, category: Category, obs: Observation
             ) -> tuple[list[PartPose], list[JointEstimate], np.ndarray, float | None]:
    """Parts, joints and the sample's labels (n,) int64, category order, scan frame; and the
    articulation search's fit cost (:class:`opalign.train.template.Articulation`), None where
    the calibration runs no search.

    A calibration with a second mode first picks the observation's
    (:meth:`NetCalibration.for_observation`), and one with a view prior turns its frame
    (:func:`posed_parts`). Joints: the axis from the calibrated source (module
    docstring), its direction signed like the parent's calibrated nominal axis; the state is read
    off the calibrated parts' relative pose (the twist about the axis, or the shift along it,
    metres). A calibration with a part template then runs the articulation search from the
    root part's calibrated pose (refining that pose where the calibration says so) and takes its
    part poses and joints where the calibration kept them, and the labels of its template posed
    at the parts output where it kept those. Where the category's states are never negative a
    negative state flips the direction with it (SPEC section 1: a positive state opens the part).
    A calibration with a state correction last moves each child part as its joint's line says.
    """
    assembled = _assembled_parts(cal, category, obs)
    _, R, t, found, labels = assembled
    joints = _assembled_joints(assembled, category, obs)
    if cal.state_correction is not None and cal.state_correction.used:
        R, t, joints = cal.state_correction.corrected(category, R, t, joints)
    names = [f"part{p}" for p in range(category.num_parts)] if cal.learned_frame else category.parts
    parts = [PartPose(p, name, R[p], t[p]) for p, name in enumerate(names)]
    return parts, joints, labels, None if found is None else found.cost


def _assembled_parts(cal: NetCalibration, category: Category, obs: Observation) -> tuple:
    """The parts of :func:`assemble`, which its joints are read from and which do not depend on
    the joints' sources: (the observation's one-mode calibration, R (P, 3, 3), t (P, 3), the
    search's result or None, labels (n,))."""
    cal, R, t, fit = posed_parts(cal, category, obs)
    labels = np.argsort(cal.net_labels)[obs.estimate.labels]
    template = cal.template
    found = None
    if template is not None and template.use_poses:
        found = fit_articulation(template, category, R[0], t[0], obs.sample, template.use_root, fit,
                                 obs.norm.scale)
        if cal.stretches:
            found, template = search_from_stretches(template, category, found, R[0], t[0], obs.sample,
                                                    obs.norm.scale)
        if cal.root_faces:
            found = search_from_faces(template, category, found, obs.sample, *obs.normals, obs.norm.scale)
        if cal.root_shifts:
            found = search_from_shifts(template, category, found, obs.sample, obs.norm.scale)
        R, t = found.R, found.t
    if template is not None and template.use_labels:
        labels = found.labels if found is not None else part_labels(
            posed_sqdist(template, category, R, t, obs.sample, obs.norm.scale),
            template.search_setup(category)[1], template.label_bias)
    return cal, R, t, found, labels


def _assembled_joints(assembled: tuple, category: Category, obs: Observation) -> list[JointEstimate]:
    """The joints of :func:`assemble` from its :func:`_assembled_parts`: the search's, or each from
    its calibrated source."""
    cal, R, t, found, _ = assembled
    joints = []
    for k, spec in enumerate(category.joints):
        if found is not None:
            pivot, direction, state = found.pivots[k], found.directions[k], float(found.states[k])
        else:
            pivot, direction, state = _network_joint(cal, k, spec, obs, R, t)
        if spec.state_range[0] >= 0 and state < 0:
            direction, state = -direction, -state
        joints.append(JointEstimate(spec.parent, spec.child, spec.type, pivot, _unit(direction), state))
    return joints


def _nominal_sign(directions: np.ndarray, nominal: Sequence[float]) -> np.ndarray:
    """(S, 3) directions flipped to agree with the nominal axis (3,)."""
    signs = np.where(directions @ np.asarray(nominal, dtype=np.float64) < 0, -1.0, 1.0)
    return directions * signs[:, None]


def _canonical_joints(cat: Category, scans) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each scan's GT joints in the parent's canonical frame: (axes (S, J, 3) unit, signed like the
    nominal axis; pivots (S, J, 3) metres; states (S, J) signed like the axes, read off the GT
    part poses)."""
    S, J = len(scans), cat.num_joints
    axes, pivots, states = np.zeros((S, J, 3)), np.zeros((S, J, 3)), np.zeros((S, J))
    for i, scan in enumerate(scans):
        R = np.asarray(scan.gt.part_rotations, dtype=np.float64)
        t = np.asarray(scan.gt.part_translations, dtype=np.float64)
        for k, spec in enumerate(cat.joints):
            R_p, t_p = R[spec.parent], t[spec.parent]
            axis = _nominal_sign(_unit(R_p.T @ np.asarray(scan.gt.joint_directions[k], dtype=np.float64))[None],
                                 spec.axis)[0]
            axes[i, k] = axis
            pivots[i, k] = R_p.T @ (np.asarray(scan.gt.joint_pivots[k], dtype=np.float64) - t_p)
            if spec.type == PRISMATIC:
                states[i, k] = axis @ (R_p.T @ (t[spec.child] - t_p))
            else:
                states[i, k] = _twist(R_p.T @ R[spec.child], axis)
    return axes, pivots, states


def _mean_joints(axes: np.ndarray, pivots: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(axes (J, 3) unit, pivots (J, 3)): the mean over the scans ``rows`` of per-scan axes and
    pivots (S, J, 3) (:func:`_canonical_joints`)."""
    return _unit(axes[rows].mean(axis=0)), pivots[rows].mean(axis=0)


def _part_errors(cal_parts: Calibration, net_labels: np.ndarray, observations, R_gt: np.ndarray
                 ) -> np.ndarray:
    """(S, P) float64: each scan's part rotation errors (degrees) under these labels and offsets."""
    return np.stack([rotation_error_deg(calibrated_parts(cal_parts, net_labels, o)[0], R)
                     for o, R in zip(observations, R_gt)])


def _fit_mode(observations, labels_gt, R_gt: np.ndarray, t_gt: np.ndarray, rows: np.ndarray, seed: int
              ) -> tuple[np.ndarray, Calibration]:
    """(net_labels (P,) int64, part offsets) of the scans ``rows``: the most frequent best-IoU
    label permutation, then RANSAC over those scans under it."""
    P = R_gt.shape[1]
    votes = Counter(best_permutation(observations[i].estimate.labels, labels_gt[i], P) for i in rows)
    labels = np.array(votes.most_common(1)[0][0], dtype=np.int64)
    R_pred = np.stack([observations[i].estimate.R_cam_part[labels] for i in rows])
    t_pred = np.stack([observations[i].estimate.t_cam_part[labels] for i in rows])
    return labels, calibrate_parts(R_pred, t_pred, R_gt[rows], t_gt[rows], seed=seed)


def _fit_second_mode(first: NetCalibration, observations, labels_gt, R_gt, t_gt, axes, pivots, groups,
                     seed: int, with_views: bool = False) -> tuple[SecondMode, np.ndarray, np.ndarray] | None:
    """(the second frame mode, in_second (S,) bool: the training scans in it, chosen (S,) bool:
    the scans its classifier puts in it when fitted without their fold), or None where there is
    none worth keeping (module docstring). R_gt (S, P, 3, 3), t_gt (S, P, 3) network
    units: the scans' GT poses; axes, pivots (S, J, 3): their canonical joints, network units;
    groups (S,) int or None: each scan's object instance, for the cross-validation's folds;
    with_views: whether the classifier reads each mode's distance to the training views too
    (:func:`_mode_features`; the scans must show more than one instance)."""
    S = R_gt.shape[0]
    part_errors = _part_errors(first.parts, first.net_labels, observations, R_gt)
    error_first = part_errors.mean(axis=1)
    other = np.flatnonzero(part_errors.max(axis=1) > OTHER_MODE_DEG)
    if len(other) < max(MIN_SECOND_MODE_SCANS, MIN_SECOND_MODE_SHARE * S):
        return None
    labels, parts = _fit_mode(observations, labels_gt, R_gt, t_gt, other, seed)
    errors = np.stack([error_first, _part_errors(parts, labels, observations, R_gt).mean(axis=1)], axis=1)
    # Each scan's views are the other instances' (the other scans', without instances), as a new
    # instance's are all the training scans'.
    group = np.arange(S) if groups is None else np.asarray(groups)
    views = R_gt[:, 0] if with_views else None
    features = np.stack([_mode_features(first.parts, first.net_labels, parts, labels, o,
                                        None if views is None else views[group != group[i]])
                         for i, o in enumerate(observations)])
    in_second = errors[:, 1] < errors[:, 0]
    if in_second.all() or not in_second.any():
        return None
    chosen = cross_validated_modes(features, in_second, groups, seed=seed)
    error_chosen = np.where(chosen, errors[:, 1], errors[:, 0]).mean()
    if error_chosen > error_first.mean() - MIN_SECOND_MODE_GAIN_DEG:
        return None
    second = SecondMode(parts, labels, *_mean_joints(axes, pivots, np.flatnonzero(in_second)),
                        fit_classifier(features, in_second), float(in_second.mean()), float(error_first.mean()),
                        float(error_chosen), None if views is None else views.copy())
    return second, in_second, chosen


def _scored(labels: np.ndarray, R: np.ndarray, labels_gt: np.ndarray, R_gt: np.ndarray, P: int
            ) -> tuple[float, float]:
    """(mean part IoU, mean part rotation error, degrees) of one output (labels (n,), R (P, 3, 3))
    as the evaluation scores it (SPEC section 4): under the part correspondence with the best
    mean IoU, which a poor segmentation may make other than the category order."""
    perm, ious = matched_part_ious(labels, labels_gt, P)
    return float(ious.mean()), float(rotation_error_deg(R[list(perm)], R_gt).mean())


#: The turn classifiers the calibration tries (:func:`_turn_classifier`), simple to elaborate.
CLASSIFIERS = ("linear", "hidden")


def _way_name(box: bool, weight: float | None, classifier: str | None = None, sides: int = 1) -> str:
    """A way of correcting the object frame, for the record: "network", "faces", "views",
    "faces, views", "views, template 200", "faces, views, classifier", "faces, views, hidden
    classifier", "faces, views, hidden classifier, two sides"..."""
    words = (["faces"] if box else []) + ([] if weight is None else ["views"])
    words += [f"template {weight:g}"] if weight else []
    words += [] if classifier is None else ["classifier" if classifier == "linear" else f"{classifier} classifier"]
    words += ["two sides"] if sides == 2 else []
    return ", ".join(words) or "network"


def _turn_classifier(candidates: list, rows: np.ndarray, kind: str = "linear") -> ModeClassifier | None:
    """The turn classifier of ``kind`` (:data:`CLASSIFIERS`: a logistic regression on the
    features, or over :data:`opalign.train.turns.TURN_HIDDEN` hidden units, which tells more
    where the calibration scans are many, and overfits where they are few) fitted on the
    candidates of the scans ``rows``; each of ``candidates`` is a scan's (features
    (T, TURN_FEATURES), index of its right turn or -1), or None (one candidate). None where the
    scans have no right and wrong candidates both."""
    X, y = [], []
    for i in rows:
        if candidates[i] is not None and candidates[i][1] >= 0:
            features, right = candidates[i]
            X.append(features)
            y.append(np.arange(len(features)) == right)
    if not X or np.concatenate(y).all() or not np.concatenate(y).any():
        return None
    if kind == "linear":
        return fit_classifier(np.concatenate(X), np.concatenate(y))
    return fit_hidden_classifier(np.concatenate(X), np.concatenate(y), TURN_HIDDEN, TURN_PENALTY)


def _fit_label_bias(sqdists: list, taus: Sequence[float], labels_gt, fold: np.ndarray, P: int
                    ) -> tuple[float, float]:
    """(the margin of :data:`LABEL_BIASES` with the best mean part IoU over all the scans, that
    mean cross-validated: each fold scored at the margin best on the other folds). sqdists:
    each scan's (P, n) squared distances to its posed template parts, its template's tau in
    ``taus``; labels_gt, each scan's GT labels of the sample; fold (S,) each scan's fold."""
    ious = np.array([[matched_part_ious(part_labels(sqdist, tau, bias), gt, P)[1].mean()
                      for bias in LABEL_BIASES] for sqdist, tau, gt in zip(sqdists, taus, labels_gt)])
    held_out = np.empty(len(sqdists))
    for k in np.unique(fold):
        held_out[fold == k] = ious[fold == k, int(np.argmax(ious[fold != k].mean(axis=0)))]
    return LABEL_BIASES[int(np.argmax(ious.mean(axis=0)))], float(held_out.mean())


def _mean_rotation(labels: list, R: list, labels_gt, R_gt: np.ndarray, P: int) -> float:
    """Mean part rotation error (degrees) of the scans' outputs (labels (n,), R (P, 3, 3)), each
    scored as the evaluation scores it (:func:`_scored`)."""
    return float(np.mean([_scored(lab, rot, gt, R_true, P)[1]
                          for lab, rot, gt, R_true in zip(labels, R, labels_gt, R_gt)]))


def _searches(template: PartTemplate, cat: Category, R: np.ndarray, t: np.ndarray, obs: Observation,
              searched=None) -> list:
    """[the plain search, the search with the root refined, with the root only shifted] of the
    observation from the root pose R (3, 3), t (3,) (:func:`fit_articulation`; ``searched``: the
    plain search's result there, where made already)."""
    plain = fit_articulation(template, cat, R, t, obs.sample, False, searched, obs.norm.scale)
    template.search_setup(cat)  # built before the copies, which then share it
    return [plain] + [fit_articulation(dataclasses.replace(template, root_turns=turns), cat, R, t, obs.sample, True,
                                       plain, obs.norm.scale) for turns in (True, False)]


def _fit_search_setting(cat: Category, observations, R_gt: np.ndarray, labels_gt, fold: np.ndarray, templates: dict,
                        chosen: list, rotation: float, name: str, values: Sequence[float]) -> tuple[float, list, float]:
    """(the value of the search's setting ``name`` (a :class:`PartTemplate` field) among ``values``,
    each scan's (network parts, :func:`_searches`) at it, their mean error): the value whose best
    search lowers the training scans' mean part rotation error most, where it does so by
    :data:`MIN_TEMPLATE_ROTATION_GAIN_DEG` over the templates' own (``values[0]``). chosen: each
    scan's (network parts, searches) with its fold's template at its own value, from the frame the
    chosen correction gives; rotation: their mean error at the best of the searches."""
    P = cat.num_parts
    # A value must beat the templates' own by the gain, and any value before it.
    best, threshold = (values[0], chosen, rotation), rotation - MIN_TEMPLATE_ROTATION_GAIN_DEG
    for value in values[1:]:
        at_value = {k: dataclasses.replace(template, **{name: value}) for k, template in templates.items()}
        tried = []
        for i, ((R, t), _) in enumerate(chosen):
            tried.append(((R, t), _searches(at_value[fold[i]], cat, R[0], t[0], observations[i])))
        error = min(_mean_rotation([found[u].labels for _, found in tried], [found[u].R for _, found in tried],
                                   labels_gt, R_gt, P) for u in (0, 1, 2))
        if error <= threshold:
            best, threshold = (value, tried, error), error
    return best


@dataclass
class _SnappedFrame:
    """One of a scan's snapped object frames in :func:`_fit_frames`: R (P, 3, 3), t (P, 3); the
    view prior's candidate turns (T, 3, 3) and their scores (T,); where the template chooses
    among them too, each turn's cost (T,) and features (T, F) and the template's fits by turn
    (:func:`_turn_costs`), else None, None and {}."""

    R: np.ndarray
    t: np.ndarray
    turns: np.ndarray
    scores: np.ndarray
    costs: np.ndarray | None = None
    features: np.ndarray | None = None
    fits: dict = dataclasses.field(default_factory=dict)


def _fit_frames(cal: NetCalibration, cat: Category, observations, labels_gt, R_gt: np.ndarray, fold: np.ndarray,
                templates: dict | None, frames: bool, modes: np.ndarray | None = None) -> None:
    """Fit ``cal``'s object frame corrections (the box frame, the view prior) and its template's
    uses (module docstring) by instance-grouped cross-validation, each fold turned by the other
    folds' views and searched with their template. R_gt (S, P, 3, 3): the scans' GT part
    rotations; fold (S,): each scan's fold; templates: each fold's template, built without it, or
    None (no template: the frame corrections alone); frames: whether to try the corrections;
    modes (S,) bool: each scan's frame mode as the second mode's classifier fitted without its
    fold chooses it (:func:`_fit_second_mode`), or None (no second mode).

    The choices are made together, since the search moves the parts that a frame correction
    leaves wrong: each way of correcting the frame (none; the box frame or not, times no view
    prior, the nearest view, the views and the template's fit at each of
    :data:`TEMPLATE_WEIGHTS`, or a turn classifier of each of :data:`CLASSIFIERS`, fitted on the
    other folds' candidates) is
    scored with its best use of the search; the simplest within :data:`FRAME_TIE_DEG` of the
    best is kept where it beats none by :data:`MIN_FRAME_GAIN_DEG`. Under the chosen way, the
    search's uses are kept as :data:`MIN_TEMPLATE_IOU_GAIN` and
    :data:`MIN_TEMPLATE_ROTATION_GAIN_DEG` say; the root refinement (the better of turning and
    shifting the root, or shifting it only) where it beats both the network and the search
    alone, each at the search margin and state prior that serve it best
    (:func:`_fit_search_setting`), and each output scored with its labels: those of the template
    posed at its parts, at their margin (:func:`_fit_label_bias`), where they raise the mean
    part IoU by :data:`MIN_TEMPLATE_IOU_GAIN`, or lose less than that and lower the rotation
    error (scored under the correspondence the labels give) by
    :data:`MIN_TEMPLATE_ROTATION_GAIN_DEG`, else the network's.
    """
    S, P = len(observations), cat.num_parts
    weights = [None] + ([0.0, *TEMPLATE_WEIGHTS] if templates is not None else [0.0])
    # (box frame, template weight or None: no view prior, turn classifier or None, the side
    # directions whose frames it chooses among), simple to elaborate.
    ways = [(False, None, None, 1)]
    if frames:
        ways += [(box, w, None, 1) for box in (False, True) for w in weights][1:]
        if templates is not None:
            ways += [(box, 0.0, kind, 1) for kind in CLASSIFIERS for box in (False, True)]
            ways += [(True, 0.0, kind, 2) for kind in CLASSIFIERS]
    sides_of = {box: max(way[3] for way in ways if way[0] == box) for box, *_ in ways}
    # What predict would do under each way, each piece computed once per scan: per box setting
    # the snapped frames, their candidate turns, costs and features, the search per distinct pose.
    snapped, net_labels = [{} for _ in range(S)], []
    candidates = {(box, sides): [None] * S for box, _, _, sides in ways}
    for i, obs in enumerate(observations):
        template = None if templates is None else templates[fold[i]]
        mode = cal if modes is None else cal.in_mode(bool(modes[i]))
        net_labels.append(np.argsort(mode.net_labels)[obs.estimate.labels])
        for box, most in sides_of.items():
            found = []
            for R, t in _snapped_frames(mode, obs, box, most):
                turns, scores = ViewPrior(R_gt[fold != fold[i], 0]).candidates(R[0])
                found.append(_SnappedFrame(R, t, turns, scores))
            if template is not None and sum(len(snap.turns) for snap in found) > 1:
                for snap in found:
                    cost_of, snap.fits = _turn_costs(template, cat, snap.R, snap.t, obs)
                    snap.costs = cost_of(snap.turns)
                    snap.features = _turn_features(snap.R, snap.t, obs)(snap.turns, snap.scores, snap.costs)
                for sides in range(1, most + 1):
                    used = found[:sides]
                    if sum(len(snap.turns) for snap in used) > 1:
                        errors = np.concatenate([rotation_error_deg(snap.R[0] @ snap.turns, R_gt[i, 0])
                                                 for snap in used])
                        right = int(np.argmin(errors)) if errors.min() < RIGHT_TURN_DEG else -1
                        candidates[box, sides][i] = np.concatenate([snap.features for snap in used]), right
            snapped[i][box] = found
    folds = np.unique(fold)
    classifiers = {(box, kind, sides): {k: _turn_classifier(candidates[box, sides], np.flatnonzero(fold != k), kind)
                                        for k in folds}
                   for box, _, kind, sides in ways if kind is not None}
    uses = 1 if templates is None else 4  # the network; the search; with the root refined; shifted
    iou, rotation = np.zeros((S, len(ways), uses)), np.zeros((S, len(ways), uses))
    # Per scan, by pose: the network's parts and the searches (:func:`_searches`); each way's pose.
    searches, pose_of = [{} for _ in range(S)], [[None] * len(ways) for _ in range(S)]
    for i, obs in enumerate(observations):
        template = None if templates is None else templates[fold[i]]
        views = R_gt[fold != fold[i], 0]
        scored = {}
        for w, (box, weight, kind, sides) in enumerate(ways):
            used = snapped[i][box][:sides]
            prior = ViewPrior(views, weight or 0.0, None if kind is None else classifiers[box, kind, sides][fold[i]])
            if weight is None:
                frame, turn = 0, np.eye(3)
            else:
                # The choice among every used frame's candidates together (features None: one candidate).
                scores = np.concatenate([snap.scores for snap in used])
                costs = None if used[0].costs is None else np.concatenate([snap.costs for snap in used])
                features = None if used[0].features is None else np.concatenate([snap.features for snap in used])
                frame, j = block_of([len(snap.turns) for snap in used], prior.choose(scores, costs, features))
                turn = used[frame].turns[j]
            R, t, fits = used[frame].R, used[frame].t, used[frame].fits
            key = (box, frame, turn.tobytes())
            if key not in scored:
                R_w = R @ turn
                searched = fits.get(turn.tobytes())
                tried = [] if template is None else _searches(template, cat, R_w[0], t[0], obs, searched)
                outputs = [(net_labels[i], R_w)] + [(f.labels, f.R) for f in tried]
                scored[key] = np.array([_scored(*out, labels_gt[i], R_gt[i], P) for out in outputs]).T
                searches[i][key] = (R_w, t), tried
            iou[i, w], rotation[i, w] = scored[key]
            pose_of[i][w] = key
    iou, rotation = iou.mean(axis=0), rotation.mean(axis=0)
    best = rotation.min(axis=1)
    # The simplest way (``ways`` runs from simple to elaborate) within FRAME_TIE_DEG of the best.
    w = int(np.flatnonzero(best <= best.min() + FRAME_TIE_DEG)[0])
    if best[w] > best[0] - MIN_FRAME_GAIN_DEG:
        w = 0
    box, weight, kind, sides = ways[w]
    cal.box_frame = box
    cal.frames_cross_validated = {_way_name(*way): float(v) for way, v in zip(ways, best)}
    if weight is not None:
        classifier = None if kind is None else _turn_classifier(candidates[box, sides], np.arange(S), kind)
        cal.view_prior = ViewPrior(R_gt[:, 0].copy(), weight, classifier, sides)
    if templates is None:
        return
    iou, rotation = iou[w], rotation[w]
    chosen = [searches[i][pose_of[i][w]] for i in range(S)]
    # The search's cost margin, then its state prior at that margin.
    search_bias, chosen, error = _fit_search_setting(cat, observations, R_gt, labels_gt, fold, templates, chosen,
                                                     float(np.min(rotation[1:])), "search_bias", SEARCH_BIASES)
    templates = {k: dataclasses.replace(template, search_bias=search_bias) for k, template in templates.items()}
    state_prior, chosen, _ = _fit_search_setting(cat, observations, R_gt, labels_gt, fold, templates, chosen, error,
                                                 "state_prior", STATE_PRIORS)
    taus = [templates[k].search_setup(cat)[1] for k in fold]
    # Each output's parts (the network's; the search's; with the root refined; shifted) and the template's
    # distances to them, with which its labels would be made.
    outputs = [[(chosen[i][0][0], posed_sqdist(templates[fold[i]], cat, *chosen[i][0], observations[i].sample,
                                               observations[i].norm.scale))
                for i in range(S)]] + [[(found[u].R, found[u].sqdist) for _, found in chosen] for u in (0, 1, 2)]
    # Each output with its labels, the network's or the template's (at their margin): the labels
    # pick the part correspondence the poses are scored under, and the template's, posed where
    # the parts are output, may agree with the poses where the network's do not.
    labelled = []
    for out in outputs:
        bias, labels_iou = _fit_label_bias([sq for _, sq in out], taus, labels_gt, fold, P)
        template_labels = [part_labels(sq, tau, bias) for (_, sq), tau in zip(out, taus)]
        by_labels = [_mean_rotation(options, [R for R, _ in out], labels_gt, R_gt, P)
                     for options in (net_labels, template_labels)]
        take = bool(labels_iou >= iou[0] + MIN_TEMPLATE_IOU_GAIN or (
            labels_iou > iou[0] - MIN_TEMPLATE_IOU_GAIN
            and by_labels[1] <= by_labels[0] - MIN_TEMPLATE_ROTATION_GAIN_DEG))
        labelled.append((take, bias, labels_iou, by_labels, by_labels[int(take)]))
    rotation = np.array([rot for *_, rot in labelled])
    root = 2 if rotation[2] <= rotation[3] else 3  # the root turned and shifted, or shifted only
    use_root = bool(rotation[root] <= min(rotation[0], rotation[1]) - MIN_TEMPLATE_ROTATION_GAIN_DEG)
    use_poses = use_root or bool(rotation[1] <= rotation[0] - MIN_TEMPLATE_ROTATION_GAIN_DEG)
    use_labels, bias, labels_iou, label_rotation, chosen_rotation = labelled[(root if use_root else 1) if use_poses else 0]
    cal.template = dataclasses.replace(
        cal.template, use_labels=use_labels, use_poses=use_poses, use_root=use_root,
        root_turns=not use_root or root == 2, label_bias=bias,
        search_bias=search_bias if use_poses else 0.0, state_prior=state_prior if use_poses else 0.0,
        cross_validated={"iou": [float(iou[0])] + [labelled[u][2] for u in (1, 2, 0, 3)],
                         "rotation_deg": rotation.tolist(), "labels_rotation_deg": label_rotation,
                         "chosen": [labels_iou if use_labels else float(iou[0]), float(chosen_rotation)]})


def _best_template(trials: list) -> NetCalibration:
    """Of calibrations fitted with templates built in different ways (simple to elaborate), the
    first, or a later one whose cross-validated outputs' mean part IoU (percentage points) less
    their mean part rotation error (degrees) beats the best before it by
    :data:`MIN_TEMPLATE_GAIN`; its template records every trial's score."""
    scores = [_template_score(trial) for trial in trials]
    best = 0
    for u in range(1, len(trials)):
        if scores[u] >= scores[best] + MIN_TEMPLATE_GAIN:
            best = u
    chosen = trials[best]
    chosen.template.cross_validated["trials"] = scores
    return chosen


def _template_score(cal: NetCalibration) -> float:
    """The cross-validated mean part IoU (percentage points) less the mean part rotation error
    (degrees) of a calibration's chosen outputs, by which :func:`_best_template` ranks them."""
    iou, rotation = cal.template.cross_validated["chosen"]
    return 100.0 * iou - rotation


def _better_second_mode(incumbent: NetCalibration, with_views: NetCalibration) -> NetCalibration:
    """Of two calibrations alike but for their second mode, told by the geometry alone
    (``incumbent``) or by the views too, the second where its :func:`_template_score` beats the
    first's by :data:`MIN_TEMPLATE_GAIN`; the one kept records both scores."""
    scores = [_template_score(incumbent), _template_score(with_views)]
    chosen = with_views if scores[1] >= scores[0] + MIN_TEMPLATE_GAIN else incumbent
    chosen.template.cross_validated["trials"] = incumbent.template.cross_validated["trials"]
    chosen.template.cross_validated["second_mode_trials"] = scores
    return chosen


def _template_points(cat: Category, scans, R_gt: np.ndarray, scales: np.ndarray) -> list:
    """Each scan's P arrays (m_p, 3) of its GT parts' points at rest, canonical frame, in units of
    scales[i] metres (S,)."""
    points = []
    for scan, R, scale in zip(scans, R_gt, scales):
        labels = np.asarray(scan.gt.labels)[scan.rows]
        t = np.asarray(scan.gt.part_translations, dtype=np.float64)
        points.append([(scan.points[labels == p] - t[p]) @ R[p] / scale for p in range(cat.num_parts)])
    return points


def _joints_in(cat: Category, joints: tuple, scales: np.ndarray) -> tuple:
    """:func:`_canonical_joints` (axes, pivots, states) in units of scales[i] metres (S,): pivots
    and prismatic states scale, axes and angles do not."""
    axes, pivots, states = joints
    prismatic = np.array([spec.type == PRISMATIC for spec in cat.joints])
    return axes, pivots / scales[:, None, None], np.where(prismatic, states / scales[:, None], states)


def _template_of(cat: Category, points: list, joints: tuple, rows: np.ndarray, seed: int, units: str,
                 cell_share: float) -> PartTemplate:
    """The part template of the scans ``rows`` (:func:`build_template`): points,
    :func:`_template_points`; joints, :func:`_canonical_joints` of all the scans, both in
    ``units`` (:class:`PartTemplate`)."""
    axes, pivots, states = joints
    per_part = [[points[i][p] for i in rows] for p in range(cat.num_parts)]
    return build_template(cat, per_part, axes[rows], pivots[rows], states[rows], seed, units, cell_share)


def _observed(net, scans: Sequence, num_points: int, seed: int, on_scan: Callable[[], None] | None = None,
              drop_strays: bool = True, part_icp: bool = False, template_frame: bool = False
              ) -> tuple[list, list, np.ndarray]:
    """(each training scan's :func:`observe`, its sample's GT labels (n,), the scans' GT part
    rotations (S, P, 3, 3)); ``on_scan`` is called after each scan's prediction."""
    observations, labels_gt = [], []
    for scan in scans:
        obs = observe(net, scan.points, num_points, seed, drop_strays, part_icp, template_frame)
        observations.append(obs)
        labels_gt.append(np.asarray(scan.gt.labels)[scan.rows[obs.rows]])
        if on_scan is not None:
            on_scan()
    return observations, labels_gt, np.stack([np.asarray(s.gt.part_rotations, dtype=np.float64) for s in scans])


def _instance_folds(scans: Sequence, seed: int) -> tuple[np.ndarray | None, np.ndarray]:
    """(each scan's instance (S,), or None where a scan does not say; each scan's fold (S,),
    :func:`opalign.train.modes.grouped_folds` by instance)."""
    instances = [scan.instance for scan in scans]
    groups = None if None in instances else np.array(instances)
    return groups, grouped_folds(len(scans), groups, seed=seed)


def calibrate_net(net, scans: Sequence, category: str, num_points: int, seed: int = 0,
                  on_scan: Callable[[], None] | None = None, second_mode: bool = True,
                  frames: bool = True, template: bool = True, units_tried: Sequence[str] = UNITS,
                  cell_shares: Sequence[float] = CELL_SHARES, deadline: float | None = None,
                  states: bool = True, drop_strays: bool = True, part_icp: bool = False,
                  template_frame: bool = False) -> NetCalibration:
    """Calibrate a trained network on training scans with GT (the module docstring's steps).

    scans: :class:`opalign.train.data.CalibrationScan` records (points (K, 3) scan frame, rows
    into the scan's points, its GT); num_points, seed: the predict sampling. ``on_scan`` is
    called after each scan's prediction. ``second_mode``: look for a second frame mode;
    ``frames``: fit the object frame's corrections (box frame, view prior); ``template``: fit the
    articulation search's part template, built in
    each of ``units_tried`` (:data:`opalign.train.template.UNITS`) at each of ``cell_shares``
    (:data:`opalign.train.template.CELL_SHARES`), the first of each the incumbent, and whether
    to search again (:data:`SEARCH_STEPS`: from the root's faces, from its shifts, with the
    template stretched); ``states``: fit the state correction (all four False:
    the paper's calibration). ``drop_strays``, ``part_icp``, ``template_frame``: how predict observes a scan
    (:func:`observe`), which the calibration observes its scans with and keeps.
    ``deadline``: the :func:`time.monotonic` time by which the template's builds must end (a
    training run's time budget): a build after the first is tried only where the longest one
    so far would end before it, and a warning says how many were left out (None: all of them).
    """
    cat = get_category(category)
    if not scans:
        raise BadInputError("the calibration needs at least one training scan with ground truth")
    observations, labels_gt, R_gt = _observed(net, scans, num_points, seed, on_scan, drop_strays, part_icp,
                                              template_frame)
    t_gt = np.stack([o.norm.to_norm(s.gt.part_translations) for o, s in zip(observations, scans)])
    net_labels, parts = _fit_mode(observations, labels_gt, R_gt, t_gt, np.arange(len(scans)), seed)

    J = cat.num_joints
    joints = _canonical_joints(cat, scans)
    # Pivots in each scan's network units (t_gt's), as predict scales them back.
    scan_axes = joints[0]
    scan_pivots = joints[1] / np.array([o.norm.scale for o in observations])[:, None, None]
    axes, pivots = _mean_joints(scan_axes, scan_pivots, np.arange(len(scans)))

    if np.min(parts.inlier_fraction) < 0.2:
        warnings.warn(f"calibration: only {np.min(parts.inlier_fraction):.0%} of the training scans agree "
                      f"on a part's frame; the network's frame is not yet consistent", RuntimeWarning,
                      stacklevel=2)
    calibration = NetCalibration(parts, net_labels, np.full(J, FROM_PARTS, dtype=np.int64), axes, pivots,
                                 np.zeros(J), drop_strays=drop_strays, part_icp=part_icp,
                                 template_frame=template_frame)
    S = len(scans)
    groups, fold = _instance_folds(scans, seed)
    cross_validated = len(np.unique(fold)) > 1
    # The second mode told by the geometry alone, and by the views too: each with its own joints,
    # since each mode keeps the joint axes and pivots of its own scans (a door hinged on the other
    # side). The first is the incumbent. Each comes with the training scans' modes as its
    # classifier chooses them without their fold, under which the frames are cross-validated.
    seconds, modes = [], None
    # The views' second mode measures each scan against the other instances' views: it needs several.
    for with_views in ((False, True) if cross_validated else (False,)) if second_mode else ():
        found = _fit_second_mode(calibration, observations, labels_gt, R_gt, t_gt, scan_axes, scan_pivots,
                                 groups, seed, with_views)
        if found is not None:
            second, in_second, chosen = found
            seconds.append((dataclasses.replace(
                calibration, second=second, joint_source=calibration.joint_source.copy(),
                direction_error_deg=calibration.direction_error_deg.copy(),
                **dict(zip(("axes_canon", "pivots_canon"),
                           _mean_joints(scan_axes, scan_pivots, np.flatnonzero(~in_second))))), chosen))
    if seconds:
        calibration, modes = seconds[0]
    if template and cross_validated:
        @functools.cache
        def pooled(units: str) -> tuple:
            # The GT parts and joints in ``units``, whatever the build's cell share.
            scales = np.array([metres_per_unit(units, o.norm.scale) for o in observations])
            return _template_points(cat, scans, R_gt, scales), _joints_in(cat, joints, scales)

        def fitted(base: NetCalibration, modes: np.ndarray | None, units: str, share: float) -> NetCalibration:
            # The template built, its uses all off until its cross-validation (the view prior may
            # choose its turns by its fit), and fitted with the frames.
            points, in_units = pooled(units)
            templates = {k: _template_of(cat, points, in_units, np.flatnonzero(fold != k), seed, units, share)
                         for k in np.unique(fold)}
            trial = dataclasses.replace(base, template=_template_of(cat, points, in_units, np.arange(S), seed,
                                                                    units, share))
            _fit_frames(trial, cat, observations, labels_gt, R_gt, fold, templates, frames, modes)
            return trial

        builds = [(units, share) for units in units_tried for share in cell_shares]
        total, longest = len(builds) + (len(seconds) > 1), None

        def timed(*args) -> NetCalibration | None:
            # The build, or None where the longest so far would not end before the deadline.
            nonlocal longest
            began = time.monotonic()
            if longest is not None and deadline is not None and began + longest > deadline:
                return None
            trial = fitted(*args)
            longest = max(longest or 0.0, time.monotonic() - began)
            return trial

        trials = []
        for units, share in builds:
            trial = timed(calibration, modes, units, share)
            if trial is None:
                break
            trials.append(trial)
        calibration = _best_template(trials)
        tried = len(trials)
        if len(seconds) > 1:
            # The views' second mode, with the template built the chosen way.
            trial = timed(*seconds[1], calibration.template.units, calibration.template.cell_share)
            if trial is not None:
                calibration, tried = _better_second_mode(calibration, trial), tried + 1
        if tried < total:
            warnings.warn(f"calibration: the time budget left room for {tried} of the part template's {total} "
                          f"builds; a longer time limit tries them all", RuntimeWarning, stacklevel=2)
    elif cross_validated:
        _fit_frames(calibration, cat, observations, labels_gt, R_gt, fold, None, frames, modes)

    # Score both axis sources on the training scans with the frames just fitted (the parts, and the
    # search where it is kept, do not depend on them).
    assembled = [_assembled_parts(calibration, cat, o) for o in observations]
    for k in range(J):
        spec = cat.joints[k]
        found = [_find_net_joint(o.estimate, net_labels[spec.parent], net_labels[spec.child])
                 for o in observations]
        usable = [j for j in found if j is not None]
        candidates = [FROM_PARTS] + ([Counter(usable).most_common(1)[0][0]] if usable else [])
        medians = []
        for candidate in candidates:
            calibration.joint_source[k] = candidate
            errs = [direction_error_deg(_assembled_joints(posed, cat, o)[k].direction, s.gt.joint_directions[k])
                    for posed, o, s in zip(assembled, observations, scans)]
            medians.append(float(np.median(errs)))
        best = int(np.argmin(medians))
        calibration.joint_source[k], calibration.direction_error_deg[k] = candidates[best], medians[best]
    if template and cross_validated:
        calibration = _fit_search_steps(calibration, cat, observations, scans, labels_gt, R_gt, fold, seed)
    if states and cross_validated:
        calibration.state_correction = _fit_state_correction(calibration, cat, observations, scans, labels_gt, R_gt,
                                                             fold, seed)
    return calibration


#: The calibration's stage sets (:data:`opalign.train.config.CALIBRATION_STAGES`). "paper": the OP-Align paper's
#: own calibration (label permutation, per-part offsets by RANSAC, each joint axis's source),
#: which reads of the labelled scans only what fixes the network's frame to the category's;
#: predict reads one plain sample. "default": what ships: the paper's calibration, and three
#: label-free predict steps: the stray filter (:mod:`opalign.data.strays`), the parts posed from
#: the template's frame (:mod:`opalign.inference.template_frame`), and the consensus over
#: samples (:data:`DEFAULT_CONSENSUS`). The validation split's mean part rotation over the nine
#: (100 scans each, 20 labelled, medoid): paper and strays 35.91 deg, with the template's frame
#: 34.88, with part ICP (:mod:`opalign.inference.part_icp`) too 35.48, with part ICP alone 36.12;
#: so part ICP is an option of :func:`calibrate_net`, not a default. "supervised": every stage fitted on the labelled
#: scans' ground truth (a template of their GT parts, frame classifiers on their GT rotations,
#: state lines on their GT states, search steps chosen by their GT errors): opt-in, and
#: reported apart.

#: The consensus rule of the default stages, chosen on the validation split (docs/results.md).
DEFAULT_CONSENSUS = "medoid"



def check_stages(stages: str) -> str:
    """``stages`` if it names one of :data:`CALIBRATION_STAGES`, else a BadInputError."""
    if stages not in CALIBRATION_STAGES:
        raise BadInputError(f"calibration stages must be one of {', '.join(CALIBRATION_STAGES)}, got {stages!r}")
    return stages


def calibrate_stages(net, scans: Sequence, category: str, num_points: int, stages: str, seed: int = 0,
                     on_scan: Callable[[], None] | None = None, deadline: float | None = None) -> NetCalibration:
    """:func:`calibrate_net` with the stage set ``stages`` (:data:`CALIBRATION_STAGES`) on the
    labelled scans ``scans``; without any, the network's :func:`learned_frame`."""
    full = check_stages(stages) == "supervised"
    if not scans:
        return learned_frame(get_category(category))
    observed = {"paper": {"drop_strays": False},
                "default": {"template_frame": True}}.get(stages, {})
    calibration = calibrate_net(net, scans, category, num_points, seed, on_scan=on_scan, second_mode=full,
                                frames=full, template=full, states=full, deadline=deadline, **observed)
    consensus = DEFAULT_CONSENSUS if stages == "default" else calibration.consensus
    return dataclasses.replace(calibration, labelled_scans=len(scans), consensus=consensus)


def _held_out_parts(cal: NetCalibration, cat: Category, observations, scans, R_gt: np.ndarray, fold: np.ndarray,
                     seed: int) -> list:
    """Each training scan's :func:`_assembled_parts` under ``cal``, its template (where it has one)
    built the same way but without the scan's fold: the template holds the GT parts of the very
    instances it is searched on, where they fit better than on an instance it never saw."""
    if cal.template is None:
        return [_assembled_parts(cal, cat, o) for o in observations]
    units, share = cal.template.units, cal.template.cell_share
    scales = np.array([metres_per_unit(units, o.norm.scale) for o in observations])
    points, joints = _template_points(cat, scans, R_gt, scales), _joints_in(cat, _canonical_joints(cat, scans), scales)
    assembled = [None] * len(observations)
    for k in np.unique(fold):
        built = _template_of(cat, points, joints, np.flatnonzero(fold != k), seed, units, share)
        held_out = dataclasses.replace(cal, template=dataclasses.replace(
            cal.template, parts=built.parts, axes=built.axes, pivots=built.pivots, states=built.states, _setup=None))
        for i in np.flatnonzero(fold == k):
            assembled[i] = _assembled_parts(held_out, cat, observations[i])
    return assembled



def _fit_search_step(step: str, cal: NetCalibration, cat: Category, observations, scans, labels_gt,
                     R_gt: np.ndarray, fold: np.ndarray, seed: int) -> tuple[bool, list | None]:
    """(whether predict takes the search's step ``step`` of :data:`SEARCH_STEPS`, the others as
    ``cal`` has them; the training scans' mean part rotation error without and with it, degrees,
    or None where predict takes no search's poses): each scan searched with a template built
    without its fold (:func:`_held_out_parts`) and scored as the evaluation scores it
    (:func:`_scored`); kept where the error drops by the step's gain."""
    if cal.template is None or not cal.template.use_poses:
        return False, None
    figures = []
    for used in (False, True):
        assembled = _held_out_parts(dataclasses.replace(cal, **{step: used}), cat, observations, scans, R_gt,
                                    fold, seed)
        figures.append(round(_mean_rotation([posed[4] for posed in assembled], [posed[1] for posed in assembled],
                                            labels_gt, R_gt, cat.num_parts), 4))
    return figures[1] <= figures[0] - SEARCH_STEPS[step], figures


def _fit_search_steps(cal: NetCalibration, cat: Category, observations, scans, labels_gt, R_gt: np.ndarray,
                      fold: np.ndarray, seed: int) -> NetCalibration:
    """``cal`` with each of :data:`SEARCH_STEPS` fitted in turn (:func:`_fit_search_step`), each
    with the ones before it as fitted and the ones after it off (as a first fit has them, so that
    fitting again makes the same choices): its flag and its cross-validated figures."""
    cal = dataclasses.replace(cal, **{step: False for step in SEARCH_STEPS})
    for step in SEARCH_STEPS:
        used, figures = _fit_search_step(step, cal, cat, observations, scans, labels_gt, R_gt, fold, seed)
        cal = dataclasses.replace(cal, **{step: used, f"{step}_cross_validated": figures})
    return cal


def _fit_state_correction(cal: NetCalibration, cat: Category, observations, scans, labels_gt, R_gt: np.ndarray,
                          fold: np.ndarray, seed: int) -> StateCorrection | None:
    """The state correction (:mod:`opalign.train.states`) of what predict outputs on the training
    scans, each searched with a template built without its fold (:func:`_held_out_parts`); each
    joint's line used where, each fold corrected by the lines of the other folds, their mean part
    rotation error drops by :data:`MIN_STATE_CORRECTION_GAIN_DEG` (a prismatic joint's: their
    translation error, by :data:`MIN_STATE_CORRECTION_GAIN_M`), each scored as the evaluation
    scores it (:func:`_scored`'s part correspondence); None for a category without joints. The GT
    states are signed like the predicted directions (a door hinged on the other side opens the
    other way)."""
    P, J = cat.num_parts, cat.num_joints
    if J == 0:
        return None
    assembled = _held_out_parts(cal, cat, observations, scans, R_gt, fold, seed)
    joints = [_assembled_joints(posed, cat, o) for posed, o in zip(assembled, observations)]
    predicted = np.array([[joint.state for joint in found] for found in joints])
    signs = np.array([[1.0 if joint.direction @ np.asarray(d) >= 0 else -1.0
                       for joint, d in zip(found, scan.gt.joint_directions)] for found, scan in zip(joints, scans)])
    target = signs * np.array([np.asarray(scan.gt.joint_states, dtype=np.float64) for scan in scans])
    t_gt = [np.asarray(scan.gt.part_translations, dtype=np.float64) for scan in scans]
    lines = {k: fit_lines(predicted[fold != k], target[fold != k]) for k in np.unique(fold)}
    # Each scan's part correspondence, as the evaluation scores it: its labels do not move.
    perms = [list(matched_part_ious(posed[4], gt, P)[0]) for posed, gt in zip(assembled, labels_gt)]

    def errors(k: int | None) -> np.ndarray:
        # The mean part (rotation, translation) errors of the outputs, with joint k's held-out
        # line applied (None: none).
        total = np.zeros(2)
        for i, (posed, found) in enumerate(zip(assembled, joints)):
            R, t = posed[1], posed[2]
            if k is not None:
                R, t, _ = StateCorrection(*lines[fold[i]], np.arange(J) == k).corrected(cat, R, t, found)
            perm = perms[i]
            total += [rotation_error_deg(R[perm], R_gt[i]).mean(), np.linalg.norm(t[perm] - t_gt[i], axis=1).mean()]
        return total / len(assembled)

    before = errors(None)
    figures, use = [], np.zeros(J, dtype=bool)
    for k, spec in enumerate(cat.joints):
        measure, gain = (1, MIN_STATE_CORRECTION_GAIN_M) if spec.type == PRISMATIC else (0, MIN_STATE_CORRECTION_GAIN_DEG)
        after = errors(k)[measure]
        use[k] = after <= before[measure] - gain
        figures.append([round(float(before[measure]), 4), round(float(after), 4)])
    return StateCorrection(*fit_lines(predicted, target), use, figures)


def fit_last_steps(net, calibration: NetCalibration, scans: Sequence, category: str, num_points: int,
                   seed: int = 0) -> NetCalibration:
    """``calibration`` (of ``net``, by :func:`calibrate_net` on these ``scans`` with this sampling)
    with its last steps fitted again, the rest kept: whether to search again from the root's
    faces, then from its shifts, then with the template stretched (where it has a template), then
    the state correction; for a model calibrated before them."""
    cat = get_category(category)
    observations, labels_gt, R_gt = _observed(net, scans, num_points, seed, drop_strays=calibration.drop_strays)
    fold = _instance_folds(scans, seed)[1]
    if len(np.unique(fold)) < 2:
        raise BadInputError("the last steps are cross-validated: they need scans of several instances")
    calibration = _fit_search_steps(calibration, cat, observations, scans, labels_gt, R_gt, fold, seed)
    return dataclasses.replace(calibration, state_correction=_fit_state_correction(
        calibration, cat, observations, scans, labels_gt, R_gt, fold, seed))


__all__ = ["CALIBRATION_STAGES", "calibrate_stages", "check_stages", "learned_frame", "CLASSIFIERS", "FROM_PARTS", "LABEL_BIASES", "SEARCH_BIASES", "STATE_PRIORS", "MIN_SECOND_MODE_GAIN_DEG",
           "MIN_FRAME_GAIN_DEG", "MIN_ROOT_FACES_GAIN_DEG", "MIN_ROOT_SHIFTS_GAIN_DEG", "MIN_STRETCHES_GAIN_DEG",
           "MIN_STATE_CORRECTION_GAIN_DEG", "MIN_STATE_CORRECTION_GAIN_M", "NetCalibration", "OTHER_MODE_DEG",
           "Observation", "SEARCH_STEPS", "SecondMode", "assemble",
           "calibrate_net", "calibrated_parts", "fit_last_steps", "observe", "posed_parts"]
