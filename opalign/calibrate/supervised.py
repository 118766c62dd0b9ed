"""The supervised stages: every predict stage beyond the paper's, fitted on labelled scans' GT.

Opt-in (``--stages supervised``) and reported apart. In the order they are fitted:

- the second frame mode (:mod:`opalign.inference.frame_modes`): labelled scans whose part is
  more than ``other_mode_deg`` off under the first mode get their own offsets and joints,
  and a classifier that tells the mode; kept where five-fold cross-validation lowers the mean
  part rotation error by ``min_second_mode_gain_deg``;
- the object frame's corrections: the face snap (:mod:`opalign.inference.face_snap`) and the
  viewpoint prior (:mod:`opalign.inference.viewpoint`), kept where instance-grouped
  cross-validation lowers the error by ``min_frame_gain_deg``;
- the part template of the articulation search (:mod:`opalign.calibrate.template`), its label
  margin, search margin and state prior (``label_biases``, ``search_biases``,
  ``state_priors``);
- the search's restarts (``search_steps``), each kept by its gain;
- the state lines (:mod:`opalign.inference.state_lines`).

Every choice is cross-validated on the labelled scans, grouped by instance. The thresholds,
gains and grids are :class:`opalign.calibrate.config.CalibrationConfig`'s.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..categories import PRISMATIC, Category
from ..eval.metrics import matched_part_ious, rotation_error_deg
from ..inference.calibration import NetCalibration, SecondMode, mode_features
from ..inference.frame_modes import ModeClassifier
from ..inference.observe import Observation
from ..inference.search import PartTemplate, fit_articulation, metres_per_unit, part_labels, posed_sqdist
from ..inference.stages import assembled_joints, assembled_parts, snapped_frames, turn_costs, turn_features_of
from ..inference.state_lines import StateCorrection
from ..inference.viewpoint import ViewPrior, block_of
from .config import CalibrationConfig
from .modes import cross_validated_modes, fit_classifier, fit_hidden_classifier
from .paper import canonical_joints, fit_mode, mean_joints, mean_rotation, part_errors, scored
from .states import fit_lines
from .template import joints_in, template_of, template_points


def fit_second_mode(first: NetCalibration, observations, labels_gt, R_gt, t_gt, axes, pivots, groups,
                     seed: int, with_views: bool = False, config: CalibrationConfig = CalibrationConfig()
                     ) -> tuple[SecondMode, np.ndarray, np.ndarray] | None:
    """(the second frame mode, in_second (S,) bool: the training scans in it, chosen (S,) bool:
    the scans its classifier puts in it when fitted without their fold), or None where there is
    none worth keeping (module docstring). R_gt (S, P, 3, 3), t_gt (S, P, 3) network
    units: the scans' GT poses; axes, pivots (S, J, 3): their canonical joints, network units;
    groups (S,) int or None: each scan's object instance, for the cross-validation's folds;
    with_views: whether the classifier reads each mode's distance to the training views too
    (:func:`mode_features`; the scans must show more than one instance); config: the thresholds
    (:class:`CalibrationConfig`, ``other_mode_deg``, ``min_second_mode_*``)."""
    S = R_gt.shape[0]
    first_errors = part_errors(first.parts, first.net_labels, observations, R_gt)
    error_first = first_errors.mean(axis=1)
    other = np.flatnonzero(first_errors.max(axis=1) > config.other_mode_deg)
    if len(other) < max(config.min_second_mode_scans, config.min_second_mode_share * S):
        return None
    labels, parts = fit_mode(observations, labels_gt, R_gt, t_gt, other, seed, config)
    errors = np.stack([error_first, part_errors(parts, labels, observations, R_gt).mean(axis=1)], axis=1)
    # Each scan's views are the other instances' (the other scans', without instances), as a new
    # instance's are all the training scans'.
    group = np.arange(S) if groups is None else np.asarray(groups)
    views = R_gt[:, 0] if with_views else None
    features = np.stack([mode_features(first.parts, first.net_labels, parts, labels, o,
                                        None if views is None else views[group != group[i]])
                         for i, o in enumerate(observations)])
    in_second = errors[:, 1] < errors[:, 0]
    if in_second.all() or not in_second.any():
        return None
    chosen = cross_validated_modes(features, in_second, groups, config.folds, seed, config.classifier_strength)
    error_chosen = np.where(chosen, errors[:, 1], errors[:, 0]).mean()
    if error_chosen > error_first.mean() - config.min_second_mode_gain_deg:
        return None
    second = SecondMode(parts, labels, *mean_joints(axes, pivots, np.flatnonzero(in_second)),
                        fit_classifier(features, in_second, config.classifier_strength), float(in_second.mean()),
                        float(error_first.mean()),
                        float(error_chosen), None if views is None else views.copy())
    return second, in_second, chosen


def _way_name(box: bool, weight: float | None, classifier: str | None = None, sides: int = 1) -> str:
    """A way of correcting the object frame, for the record: "network", "faces", "views",
    "faces, views", "views, template 200", "faces, views, classifier", "faces, views, hidden
    classifier", "faces, views, hidden classifier, two sides"..."""
    words = (["faces"] if box else []) + ([] if weight is None else ["views"])
    words += [f"template {weight:g}"] if weight else []
    words += [] if classifier is None else ["classifier" if classifier == "linear" else f"{classifier} classifier"]
    words += ["two sides"] if sides == 2 else []
    return ", ".join(words) or "network"


def _turn_classifier(candidates: list, rows: np.ndarray, kind: str = "linear",
                     config: CalibrationConfig = CalibrationConfig()) -> ModeClassifier | None:
    """The turn classifier of ``kind`` (``CalibrationConfig.classifiers``: a logistic regression on the
    features, or over ``config.turn_hidden`` hidden units, which tells more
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
        return fit_classifier(np.concatenate(X), np.concatenate(y), config.classifier_strength)
    return fit_hidden_classifier(np.concatenate(X), np.concatenate(y), config.turn_hidden, config.turn_penalty)


def _fit_label_bias(sqdists: list, taus: Sequence[float], labels_gt, fold: np.ndarray, P: int,
                    biases: Sequence[float]) -> tuple[float, float]:
    """(the margin of ``biases`` with the best mean part IoU over all the scans, that
    mean cross-validated: each fold scored at the margin best on the other folds). sqdists:
    each scan's (P, n) squared distances to its posed template parts, its template's tau in
    ``taus``; labels_gt, each scan's GT labels of the sample; fold (S,) each scan's fold."""
    ious = np.array([[matched_part_ious(part_labels(sqdist, tau, bias), gt, P)[1].mean()
                      for bias in biases] for sqdist, tau, gt in zip(sqdists, taus, labels_gt)])
    held_out = np.empty(len(sqdists))
    for k in np.unique(fold):
        held_out[fold == k] = ious[fold == k, int(np.argmax(ious[fold != k].mean(axis=0)))]
    return biases[int(np.argmax(ious.mean(axis=0)))], float(held_out.mean())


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
                        chosen: list, rotation: float, name: str, values: Sequence[float], gain_deg: float
                        ) -> tuple[float, list, float]:
    """(the value of the search's setting ``name`` (a :class:`PartTemplate` field) among ``values``,
    each scan's (network parts, :func:`_searches`) at it, their mean error): the value whose best
    search lowers the training scans' mean part rotation error most, where it does so by
    ``gain_deg`` over the templates' own (``values[0]``). chosen: each
    scan's (network parts, searches) with its fold's template at its own value, from the frame the
    chosen correction gives; rotation: their mean error at the best of the searches."""
    P = cat.num_parts
    # A value must beat the templates' own by the gain, and any value before it.
    best, threshold = (values[0], chosen, rotation), rotation - gain_deg
    for value in values[1:]:
        at_value = {k: dataclasses.replace(template, **{name: value}) for k, template in templates.items()}
        tried = []
        for i, ((R, t), _) in enumerate(chosen):
            tried.append(((R, t), _searches(at_value[fold[i]], cat, R[0], t[0], observations[i])))
        error = min(mean_rotation([found[u].labels for _, found in tried], [found[u].R for _, found in tried],
                                   labels_gt, R_gt, P) for u in (0, 1, 2))
        if error <= threshold:
            best, threshold = (value, tried, error), error
    return best


@dataclass
class _SnappedFrame:
    """One of a scan's snapped object frames in :func:`fit_frames`: R (P, 3, 3), t (P, 3); the
    view prior's candidate turns (T, 3, 3) and their scores (T,); where the template chooses
    among them too, each turn's cost (T,) and features (T, F) and the template's fits by turn
    (:func:`turn_costs`), else None, None and {}."""

    R: np.ndarray
    t: np.ndarray
    turns: np.ndarray
    scores: np.ndarray
    costs: np.ndarray | None = None
    features: np.ndarray | None = None
    fits: dict = dataclasses.field(default_factory=dict)


def fit_frames(cal: NetCalibration, cat: Category, observations, labels_gt, R_gt: np.ndarray, fold: np.ndarray,
                templates: dict | None, frames: bool, modes: np.ndarray | None = None,
                config: CalibrationConfig = CalibrationConfig()) -> None:
    """Fit ``cal``'s object frame corrections (the box frame, the view prior) and its template's
    uses (module docstring) by instance-grouped cross-validation, each fold turned by the other
    folds' views and searched with their template. R_gt (S, P, 3, 3): the scans' GT part
    rotations; fold (S,): each scan's fold; templates: each fold's template, built without it, or
    None (no template: the frame corrections alone); frames: whether to try the corrections;
    modes (S,) bool: each scan's frame mode as the second mode's classifier fitted without its
    fold chooses it (:func:`fit_second_mode`), or None (no second mode); config: the gains and
    grids (:class:`CalibrationConfig`).

    The choices are made together, since the search moves the parts that a frame correction
    leaves wrong: each way of correcting the frame (none; the box frame or not, times no view
    prior, the nearest view, the views and the template's fit at each of
    ``config.template_weights``, or a turn classifier of each of ``config.classifiers``, fitted on the
    other folds' candidates) is
    scored with its best use of the search; the simplest within ``frame_tie_deg`` of the
    best is kept where it beats none by ``min_frame_gain_deg``. Under the chosen way, the
    search's uses are kept as ``min_template_iou_gain`` and ``min_template_rotation_gain_deg``
    say; the root refinement (the better of turning and
    shifting the root, or shifting it only) where it beats both the network and the search
    alone, each at the search margin and state prior that serve it best
    (:func:`_fit_search_setting`), and each output scored with its labels: those of the template
    posed at its parts, at their margin (:func:`_fit_label_bias`), where they raise the mean
    part IoU by ``min_template_iou_gain``, or lose less than that and lower the rotation error
    (scored under the correspondence the labels give) by ``min_template_rotation_gain_deg``,
    else the network's.
    """
    S, P = len(observations), cat.num_parts
    weights = [None] + ([0.0, *config.template_weights] if templates is not None else [0.0])
    # (box frame, template weight or None: no view prior, turn classifier or None, the side
    # directions whose frames it chooses among), simple to elaborate.
    ways = [(False, None, None, 1)]
    if frames:
        ways += [(box, w, None, 1) for box in (False, True) for w in weights][1:]
        if templates is not None:
            ways += [(box, 0.0, kind, 1) for kind in config.classifiers for box in (False, True)]
            ways += [(True, 0.0, kind, 2) for kind in config.classifiers]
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
            for R, t in snapped_frames(mode, obs, box, most):
                turns, scores = ViewPrior(R_gt[fold != fold[i], 0]).candidates(R[0])
                found.append(_SnappedFrame(R, t, turns, scores))
            if template is not None and sum(len(snap.turns) for snap in found) > 1:
                for snap in found:
                    cost_of, snap.fits = turn_costs(template, cat, snap.R, snap.t, obs)
                    snap.costs = cost_of(snap.turns)
                    snap.features = turn_features_of(snap.R, snap.t, obs)(snap.turns, snap.scores, snap.costs)
                for sides in range(1, most + 1):
                    used = found[:sides]
                    if sum(len(snap.turns) for snap in used) > 1:
                        errors = np.concatenate([rotation_error_deg(snap.R[0] @ snap.turns, R_gt[i, 0])
                                                 for snap in used])
                        right = int(np.argmin(errors)) if errors.min() < config.right_turn_deg else -1
                        candidates[box, sides][i] = np.concatenate([snap.features for snap in used]), right
            snapped[i][box] = found
    folds = np.unique(fold)
    classifiers = {(box, kind, sides): {k: _turn_classifier(candidates[box, sides], np.flatnonzero(fold != k), kind,
                                                            config)
                                        for k in folds}
                   for box, _, kind, sides in ways if kind is not None}
    uses = 1 if templates is None else 4  # the network; the search; with the root refined; shifted
    iou, rotation = np.zeros((S, len(ways), uses)), np.zeros((S, len(ways), uses))
    # Per scan, by pose: the network's parts and the searches (:func:`_searches`); each way's pose.
    searches, pose_of = [{} for _ in range(S)], [[None] * len(ways) for _ in range(S)]
    for i, obs in enumerate(observations):
        template = None if templates is None else templates[fold[i]]
        views = R_gt[fold != fold[i], 0]
        by_key = {}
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
            if key not in by_key:
                R_w = R @ turn
                searched = fits.get(turn.tobytes())
                tried = [] if template is None else _searches(template, cat, R_w[0], t[0], obs, searched)
                outputs = [(net_labels[i], R_w)] + [(f.labels, f.R) for f in tried]
                by_key[key] = np.array([scored(*out, labels_gt[i], R_gt[i], P) for out in outputs]).T
                searches[i][key] = (R_w, t), tried
            iou[i, w], rotation[i, w] = by_key[key]
            pose_of[i][w] = key
    iou, rotation = iou.mean(axis=0), rotation.mean(axis=0)
    best = rotation.min(axis=1)
    # The simplest way (``ways`` runs from simple to elaborate) within frame_tie_deg of the best.
    w = int(np.flatnonzero(best <= best.min() + config.frame_tie_deg)[0])
    if best[w] > best[0] - config.min_frame_gain_deg:
        w = 0
    box, weight, kind, sides = ways[w]
    cal.box_frame = box
    cal.frames_cross_validated = {_way_name(*way): float(v) for way, v in zip(ways, best)}
    if weight is not None:
        classifier = None if kind is None else _turn_classifier(candidates[box, sides], np.arange(S), kind, config)
        cal.view_prior = ViewPrior(R_gt[:, 0].copy(), weight, classifier, sides)
    if templates is None:
        return
    iou, rotation = iou[w], rotation[w]
    chosen = [searches[i][pose_of[i][w]] for i in range(S)]
    # The search's cost margin, then its state prior at that margin.
    search_bias, chosen, error = _fit_search_setting(cat, observations, R_gt, labels_gt, fold, templates, chosen,
                                                     float(np.min(rotation[1:])), "search_bias", config.search_biases,
                                                     config.min_template_rotation_gain_deg)
    templates = {k: dataclasses.replace(template, search_bias=search_bias) for k, template in templates.items()}
    state_prior, chosen, _ = _fit_search_setting(cat, observations, R_gt, labels_gt, fold, templates, chosen, error,
                                                 "state_prior", config.state_priors,
                                                 config.min_template_rotation_gain_deg)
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
        bias, labels_iou = _fit_label_bias([sq for _, sq in out], taus, labels_gt, fold, P, config.label_biases)
        template_labels = [part_labels(sq, tau, bias) for (_, sq), tau in zip(out, taus)]
        by_labels = [mean_rotation(options, [R for R, _ in out], labels_gt, R_gt, P)
                     for options in (net_labels, template_labels)]
        take = bool(labels_iou >= iou[0] + config.min_template_iou_gain or (
            labels_iou > iou[0] - config.min_template_iou_gain
            and by_labels[1] <= by_labels[0] - config.min_template_rotation_gain_deg))
        labelled.append((take, bias, labels_iou, by_labels, by_labels[int(take)]))
    rotation = np.array([rot for *_, rot in labelled])
    root = 2 if rotation[2] <= rotation[3] else 3  # the root turned and shifted, or shifted only
    use_root = bool(rotation[root] <= min(rotation[0], rotation[1]) - config.min_template_rotation_gain_deg)
    use_poses = use_root or bool(rotation[1] <= rotation[0] - config.min_template_rotation_gain_deg)
    use_labels, bias, labels_iou, label_rotation, chosen_rotation = labelled[(root if use_root else 1) if use_poses else 0]
    cal.template = dataclasses.replace(
        cal.template, use_labels=use_labels, use_poses=use_poses, use_root=use_root,
        root_turns=not use_root or root == 2, label_bias=bias,
        search_bias=search_bias if use_poses else 0.0, state_prior=state_prior if use_poses else 0.0,
        cross_validated={"iou": [float(iou[0])] + [labelled[u][2] for u in (1, 2, 0, 3)],
                         "rotation_deg": rotation.tolist(), "labels_rotation_deg": label_rotation,
                         "chosen": [labels_iou if use_labels else float(iou[0]), float(chosen_rotation)]})


def best_template(trials: list, gain: float) -> NetCalibration:
    """Of calibrations fitted with templates built in different ways (simple to elaborate), the
    first, or a later one whose cross-validated outputs' mean part IoU (percentage points) less
    their mean part rotation error (degrees) beats the best before it by ``gain``
    (``CalibrationConfig.min_template_gain``); its template records every trial's score."""
    scores = [_template_score(trial) for trial in trials]
    best = 0
    for u in range(1, len(trials)):
        if scores[u] >= scores[best] + gain:
            best = u
    chosen = trials[best]
    chosen.template.cross_validated["trials"] = scores
    return chosen


def _template_score(cal: NetCalibration) -> float:
    """The cross-validated mean part IoU (percentage points) less the mean part rotation error
    (degrees) of a calibration's chosen outputs, by which :func:`best_template` ranks them."""
    iou, rotation = cal.template.cross_validated["chosen"]
    return 100.0 * iou - rotation


def better_second_mode(incumbent: NetCalibration, with_views: NetCalibration, gain: float) -> NetCalibration:
    """Of two calibrations alike but for their second mode, told by the geometry alone
    (``incumbent``) or by the views too, the second where its :func:`_template_score` beats the
    first's by ``gain``; the one kept records both scores."""
    scores = [_template_score(incumbent), _template_score(with_views)]
    chosen = with_views if scores[1] >= scores[0] + gain else incumbent
    chosen.template.cross_validated["trials"] = incumbent.template.cross_validated["trials"]
    chosen.template.cross_validated["second_mode_trials"] = scores
    return chosen


def _held_out_parts(cal: NetCalibration, cat: Category, observations, scans, R_gt: np.ndarray, fold: np.ndarray,
                     seed: int, config: CalibrationConfig) -> list:
    """Each training scan's :func:`assembled_parts` under ``cal``, its template (where it has one)
    built the same way (with ``config``'s sizes) but without the scan's fold: the template holds the GT parts of the very
    instances it is searched on, where they fit better than on an instance it never saw."""
    if cal.template is None:
        return [assembled_parts(cal, cat, o) for o in observations]
    units, share = cal.template.units, cal.template.cell_share
    scales = np.array([metres_per_unit(units, o.norm.scale) for o in observations])
    points, joints = template_points(cat, scans, R_gt, scales), joints_in(cat, canonical_joints(cat, scans), scales)
    assembled = [None] * len(observations)
    for k in np.unique(fold):
        built = template_of(cat, points, joints, np.flatnonzero(fold != k), seed, units, share, config)
        held_out = dataclasses.replace(cal, template=dataclasses.replace(
            cal.template, parts=built.parts, axes=built.axes, pivots=built.pivots, states=built.states, _setup=None))
        for i in np.flatnonzero(fold == k):
            assembled[i] = assembled_parts(held_out, cat, observations[i])
    return assembled


def _fit_search_step(step: str, gain: float, cal: NetCalibration, cat: Category, observations, scans, labels_gt,
                     R_gt: np.ndarray, fold: np.ndarray, seed: int, config: CalibrationConfig = CalibrationConfig()
                     ) -> tuple[bool, list | None]:
    """(whether predict takes the search's step ``step`` (``CalibrationConfig.search_steps``), the others as
    ``cal`` has them; the training scans' mean part rotation error without and with it, degrees,
    or None where predict takes no search's poses): each scan searched with a template built
    without its fold (:func:`_held_out_parts`) and scored as the evaluation scores it
    (:func:`scored`); kept where the error drops by ``gain``."""
    if cal.template is None or not cal.template.use_poses:
        return False, None
    figures = []
    for used in (False, True):
        assembled = _held_out_parts(dataclasses.replace(cal, **{step: used}), cat, observations, scans, R_gt,
                                    fold, seed, config)
        figures.append(round(mean_rotation([posed[4] for posed in assembled], [posed[1] for posed in assembled],
                                            labels_gt, R_gt, cat.num_parts), 4))
    return figures[1] <= figures[0] - gain, figures


def fit_search_steps(cal: NetCalibration, cat: Category, observations, scans, labels_gt, R_gt: np.ndarray,
                      fold: np.ndarray, seed: int, config: CalibrationConfig = CalibrationConfig()) -> NetCalibration:
    """``cal`` with each of ``config.search_steps`` fitted in turn (:func:`_fit_search_step`), each
    with the ones before it as fitted and the ones after it off (as a first fit has them, so that
    fitting again makes the same choices): its flag and its cross-validated figures."""
    cal = dataclasses.replace(cal, **{step: False for step in config.search_steps})
    for step, gain in config.search_steps.items():
        used, figures = _fit_search_step(step, gain, cal, cat, observations, scans, labels_gt, R_gt, fold, seed,
                                         config)
        cal = dataclasses.replace(cal, **{step: used, f"{step}_cross_validated": figures})
    return cal


def fit_state_correction(cal: NetCalibration, cat: Category, observations, scans, labels_gt, R_gt: np.ndarray,
                          fold: np.ndarray, seed: int, config: CalibrationConfig = CalibrationConfig()
                          ) -> StateCorrection | None:
    """The state correction (:mod:`opalign.inference.state_lines`) of what predict outputs on the training
    scans, each searched with a template built without its fold (:func:`_held_out_parts`); each
    joint's line used where, each fold corrected by the lines of the other folds, their mean part
    rotation error drops by ``config.min_state_correction_gain_deg`` (a prismatic joint's: their
    translation error, by ``config.min_state_correction_gain_m``), each scored as the evaluation
    scores it (:func:`scored`'s part correspondence); None for a category without joints. The GT
    states are signed like the predicted directions (a door hinged on the other side opens the
    other way)."""
    P, J = cat.num_parts, cat.num_joints
    if J == 0:
        return None
    assembled = _held_out_parts(cal, cat, observations, scans, R_gt, fold, seed, config)
    joints = [assembled_joints(posed, cat, o) for posed, o in zip(assembled, observations)]
    predicted = np.array([[joint.state for joint in found] for found in joints])
    signs = np.array([[1.0 if joint.direction @ np.asarray(d) >= 0 else -1.0
                       for joint, d in zip(found, scan.gt.joint_directions)] for found, scan in zip(joints, scans)])
    target = signs * np.array([np.asarray(scan.gt.joint_states, dtype=np.float64) for scan in scans])
    t_gt = [np.asarray(scan.gt.part_translations, dtype=np.float64) for scan in scans]
    lines = {k: fit_lines(predicted[fold != k], target[fold != k], config.state_trim) for k in np.unique(fold)}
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
        measure, gain = ((1, config.min_state_correction_gain_m) if spec.type == PRISMATIC
                         else (0, config.min_state_correction_gain_deg))
        after = errors(k)[measure]
        use[k] = after <= before[measure] - gain
        figures.append([round(float(before[measure]), 4), round(float(after), 4)])
    return StateCorrection(*fit_lines(predicted, target, config.state_trim), use, figures)
