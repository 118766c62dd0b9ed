"""The calibration's stage sets, and :func:`calibrate_net`, which fits them on labelled scans.

This is the one door for ground truth: a calibration reads at most the labelled scans it is
given, and records how many (``labelled_scans``). What it fits is what predict runs
(:mod:`opalign.inference.stages`), so what it measures is what ``predict`` outputs.
"""

from __future__ import annotations

import dataclasses
import functools
import time
import warnings
from collections import Counter
from typing import Callable, Sequence

import numpy as np

from ..categories import get_category
from ..errors import BadInputError
from ..eval.metrics import direction_error_deg
from ..inference.calibration import FROM_PARTS, NetCalibration, learned_frame
from ..inference.stages import assembled_joints, assembled_parts, find_net_joint
from .paper import canonical_joints, fit_mode, instance_folds, mean_joints, observed
from .supervised import (better_second_mode, best_template, fit_frames, fit_search_steps, fit_second_mode,
                         fit_state_correction)
from .config import CalibrationConfig
from .template import joints_in, template_of, template_points
from ..inference.search import UNITS, metres_per_unit

#: The calibration's stage sets. "paper": the OP-Align paper's own calibration (label
#: permutation, per-part offsets by RANSAC, each joint axis's source); predict reads one plain
#: sample. "default": what ships: the paper's calibration, and three label-free predict steps:
#: the stray filter (:mod:`opalign.data.strays`), the parts posed from the template's frame
#: (:mod:`opalign.inference.template_frame`), and the consensus over samples
#: (``CalibrationConfig.consensus``). "supervised": every stage of :mod:`opalign.calibrate.supervised`
#: too: opt-in, and reported apart.
CALIBRATION_STAGES = ("paper", "default", "supervised")


def calibrate_net(net, scans: Sequence, category: str, num_points: int, seed: int = 0,
                  on_scan: Callable[[], None] | None = None, second_mode: bool = True,
                  frames: bool = True, template: bool = True, units_tried: Sequence[str] = UNITS,
                  deadline: float | None = None, states: bool = True, drop_strays: bool = True,
                  part_icp: bool = False, template_frame: bool = False,
                  config: CalibrationConfig = CalibrationConfig()) -> NetCalibration:
    """Calibrate a trained network on training scans with GT (the module docstring's steps).

    scans: :class:`opalign.train.data.CalibrationScan` records (points (K, 3) scan frame, rows
    into the scan's points, its GT); num_points, seed: the predict sampling. ``on_scan`` is
    called after each scan's prediction. ``second_mode``: look for a second frame mode;
    ``frames``: fit the object frame's corrections (box frame, view prior); ``template``: fit the
    articulation search's part template, built in each of ``units_tried``
    (:data:`opalign.inference.search.UNITS`) at each of ``config.cell_shares``, the first of
    each the incumbent, and whether to search again (``config.search_steps``: from the root's
    faces, from its shifts, with the template stretched); ``states``: fit the state correction
    (all four False: the paper's calibration); ``config``: the thresholds, gains and grids of
    those four (:class:`CalibrationConfig`). ``drop_strays``, ``part_icp``, ``template_frame``: how predict observes a scan
    (:func:`observe`), which the calibration observes its scans with and keeps.
    ``deadline``: the :func:`time.monotonic` time by which the template's builds must end (a
    training run's time budget): a build after the first is tried only where the longest one
    so far would end before it, and a warning says how many were left out (None: all of them).
    """
    cat = get_category(category)
    if not scans:
        raise BadInputError("the calibration needs at least one training scan with ground truth")
    observations, labels_gt, R_gt = observed(net, scans, num_points, seed, on_scan, drop_strays, part_icp,
                                              template_frame)
    t_gt = np.stack([o.norm.to_norm(s.gt.part_translations) for o, s in zip(observations, scans)])
    net_labels, parts = fit_mode(observations, labels_gt, R_gt, t_gt, np.arange(len(scans)), seed, config)

    J = cat.num_joints
    joints = canonical_joints(cat, scans)
    # Pivots in each scan's network units (t_gt's), as predict scales them back.
    scan_axes = joints[0]
    scan_pivots = joints[1] / np.array([o.norm.scale for o in observations])[:, None, None]
    axes, pivots = mean_joints(scan_axes, scan_pivots, np.arange(len(scans)))

    if np.min(parts.inlier_fraction) < 0.2:
        warnings.warn(f"calibration: only {np.min(parts.inlier_fraction):.0%} of the training scans agree "
                      f"on a part's frame; the network's frame is not yet consistent", RuntimeWarning,
                      stacklevel=2)
    calibration = NetCalibration(parts, net_labels, np.full(J, FROM_PARTS, dtype=np.int64), axes, pivots,
                                 np.zeros(J), drop_strays=drop_strays, part_icp=part_icp,
                                 template_frame=template_frame)
    S = len(scans)
    groups, fold = instance_folds(scans, seed, config.folds)
    cross_validated = len(np.unique(fold)) > 1
    # The second mode told by the geometry alone, and by the views too: each with its own joints,
    # since each mode keeps the joint axes and pivots of its own scans (a door hinged on the other
    # side). The first is the incumbent. Each comes with the training scans' modes as its
    # classifier chooses them without their fold, under which the frames are cross-validated.
    seconds, modes = [], None
    # The views' second mode measures each scan against the other instances' views: it needs several.
    for with_views in ((False, True) if cross_validated else (False,)) if second_mode else ():
        found = fit_second_mode(calibration, observations, labels_gt, R_gt, t_gt, scan_axes, scan_pivots,
                                 groups, seed, with_views, config)
        if found is not None:
            second, in_second, chosen = found
            seconds.append((dataclasses.replace(
                calibration, second=second, joint_source=calibration.joint_source.copy(),
                direction_error_deg=calibration.direction_error_deg.copy(),
                **dict(zip(("axes_canon", "pivots_canon"),
                           mean_joints(scan_axes, scan_pivots, np.flatnonzero(~in_second))))), chosen))
    if seconds:
        calibration, modes = seconds[0]
    if template and cross_validated:
        @functools.cache
        def pooled(units: str) -> tuple:
            # The GT parts and joints in ``units``, whatever the build's cell share.
            scales = np.array([metres_per_unit(units, o.norm.scale) for o in observations])
            return template_points(cat, scans, R_gt, scales), joints_in(cat, joints, scales)

        def fitted(base: NetCalibration, modes: np.ndarray | None, units: str, share: float) -> NetCalibration:
            # The template built, its uses all off until its cross-validation (the view prior may
            # choose its turns by its fit), and fitted with the frames.
            points, in_units = pooled(units)
            templates = {k: template_of(cat, points, in_units, np.flatnonzero(fold != k), seed, units, share, config)
                         for k in np.unique(fold)}
            trial = dataclasses.replace(base, template=template_of(cat, points, in_units, np.arange(S), seed,
                                                                    units, share, config))
            fit_frames(trial, cat, observations, labels_gt, R_gt, fold, templates, frames, modes, config)
            return trial

        builds = [(units, share) for units in units_tried for share in config.cell_shares]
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
        calibration = best_template(trials, config.min_template_gain)
        tried = len(trials)
        if len(seconds) > 1:
            # The views' second mode, with the template built the chosen way.
            trial = timed(*seconds[1], calibration.template.units, calibration.template.cell_share)
            if trial is not None:
                calibration, tried = better_second_mode(calibration, trial, config.min_template_gain), tried + 1
        if tried < total:
            warnings.warn(f"calibration: the time budget left room for {tried} of the part template's {total} "
                          f"builds; a longer time limit tries them all", RuntimeWarning, stacklevel=2)
    elif cross_validated:
        fit_frames(calibration, cat, observations, labels_gt, R_gt, fold, None, frames, modes, config)

    # Score both axis sources on the training scans with the frames just fitted (the parts, and the
    # search where it is kept, do not depend on them).
    assembled = [assembled_parts(calibration, cat, o) for o in observations]
    for k in range(J):
        spec = cat.joints[k]
        found = [find_net_joint(o.estimate, net_labels[spec.parent], net_labels[spec.child])
                 for o in observations]
        usable = [j for j in found if j is not None]
        candidates = [FROM_PARTS] + ([Counter(usable).most_common(1)[0][0]] if usable else [])
        medians = []
        for candidate in candidates:
            calibration.joint_source[k] = candidate
            errs = [direction_error_deg(assembled_joints(posed, cat, o)[k].direction, s.gt.joint_directions[k])
                    for posed, o, s in zip(assembled, observations, scans)]
            medians.append(float(np.median(errs)))
        best = int(np.argmin(medians))
        calibration.joint_source[k], calibration.direction_error_deg[k] = candidates[best], medians[best]
    if template and cross_validated:
        calibration = fit_search_steps(calibration, cat, observations, scans, labels_gt, R_gt, fold, seed, config)
    if states and cross_validated:
        calibration.state_correction = fit_state_correction(calibration, cat, observations, scans, labels_gt, R_gt,
                                                             fold, seed, config)
    return calibration


def check_stages(stages: str) -> str:
    """``stages`` if it names one of :data:`CALIBRATION_STAGES`, else a BadInputError."""
    if stages not in CALIBRATION_STAGES:
        raise BadInputError(f"calibration stages must be one of {', '.join(CALIBRATION_STAGES)}, got {stages!r}")
    return stages


def calibrate_stages(net, scans: Sequence, category: str, num_points: int, stages: str, seed: int = 0,
                     on_scan: Callable[[], None] | None = None, deadline: float | None = None,
                     config: CalibrationConfig = CalibrationConfig()) -> NetCalibration:
    """:func:`calibrate_net` with the stage set ``stages`` (:data:`CALIBRATION_STAGES`) and the
    settings ``config`` on the labelled scans ``scans``; without any, the network's
    :func:`learned_frame`."""
    full = check_stages(stages) == "supervised"
    if not scans:
        return learned_frame(get_category(category))
    observed = {"paper": {"drop_strays": False},
                "default": {"template_frame": True}}.get(stages, {})
    calibration = calibrate_net(net, scans, category, num_points, seed, on_scan=on_scan, second_mode=full,
                                frames=full, template=full, states=full, deadline=deadline, config=config,
                                **observed)
    consensus = config.consensus if stages == "default" else calibration.consensus
    return dataclasses.replace(calibration, labelled_scans=len(scans), consensus=consensus)
