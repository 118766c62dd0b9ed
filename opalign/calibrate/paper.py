"""The paper's calibration: which network label is which part, each part's offset, each joint's axis.

It reads of the labelled scans only what fixes the network's frame to the category's:
the best-IoU label permutation (the most frequent over the scans), each part's offset by
RANSAC (:mod:`opalign.calibrate.offsets`), and the scans' mean canonical joint axes and pivots.
The helpers here observe labelled scans and score what predict outputs on them, as the
evaluation scores it.
"""

from __future__ import annotations

from collections import Counter
from typing import Callable, Sequence

import numpy as np

from ..categories import PRISMATIC, Category
from ..eval.metrics import best_permutation, matched_part_ious, rotation_error_deg
from ..inference.observe import observe
from ..inference.offsets import PartOffsets, calibrated_parts
from ..inference.stages import twist, unit_vectors
from .config import CalibrationConfig
from .modes import grouped_folds
from .offsets import fit_part_offsets


def _nominal_sign(directions: np.ndarray, nominal: Sequence[float]) -> np.ndarray:
    """(S, 3) directions flipped to agree with the nominal axis (3,)."""
    signs = np.where(directions @ np.asarray(nominal, dtype=np.float64) < 0, -1.0, 1.0)
    return directions * signs[:, None]


def canonical_joints(cat: Category, scans) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
            axis = _nominal_sign(unit_vectors(R_p.T @ np.asarray(scan.gt.joint_directions[k], dtype=np.float64))[None],
                                 spec.axis)[0]
            axes[i, k] = axis
            pivots[i, k] = R_p.T @ (np.asarray(scan.gt.joint_pivots[k], dtype=np.float64) - t_p)
            if spec.type == PRISMATIC:
                states[i, k] = axis @ (R_p.T @ (t[spec.child] - t_p))
            else:
                states[i, k] = twist(R_p.T @ R[spec.child], axis)
    return axes, pivots, states


def mean_joints(axes: np.ndarray, pivots: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(axes (J, 3) unit, pivots (J, 3)): the mean over the scans ``rows`` of per-scan axes and
    pivots (S, J, 3) (:func:`canonical_joints`)."""
    return unit_vectors(axes[rows].mean(axis=0)), pivots[rows].mean(axis=0)


def part_errors(cal_parts: PartOffsets, net_labels: np.ndarray, observations, R_gt: np.ndarray
                 ) -> np.ndarray:
    """(S, P) float64: each scan's part rotation errors (degrees) under these labels and offsets."""
    return np.stack([rotation_error_deg(calibrated_parts(cal_parts, net_labels, o)[0], R)
                     for o, R in zip(observations, R_gt)])


def fit_mode(observations, labels_gt, R_gt: np.ndarray, t_gt: np.ndarray, rows: np.ndarray, seed: int,
             config: CalibrationConfig) -> tuple[np.ndarray, PartOffsets]:
    """(net_labels (P,) int64, part offsets) of the scans ``rows``: the most frequent best-IoU
    label permutation, then RANSAC over those scans under it (``config``'s ``ransac_*``)."""
    P = R_gt.shape[1]
    votes = Counter(best_permutation(observations[i].estimate.labels, labels_gt[i], P) for i in rows)
    labels = np.array(votes.most_common(1)[0][0], dtype=np.int64)
    R_pred = np.stack([observations[i].estimate.R_cam_part[labels] for i in rows])
    t_pred = np.stack([observations[i].estimate.t_cam_part[labels] for i in rows])
    return labels, fit_part_offsets(R_pred, t_pred, R_gt[rows], t_gt[rows], iterations=config.ransac_iterations,
                                    sample_size=config.ransac_sample_size, angle_thresh_deg=config.ransac_angle_deg,
                                    dist_thresh=config.ransac_distance, seed=seed)


def scored(labels: np.ndarray, R: np.ndarray, labels_gt: np.ndarray, R_gt: np.ndarray, P: int
            ) -> tuple[float, float]:
    """(mean part IoU, mean part rotation error, degrees) of one output (labels (n,), R (P, 3, 3))
    as the evaluation scores it (SPEC section 4): under the part correspondence with the best
    mean IoU, which a poor segmentation may make other than the category order."""
    perm, ious = matched_part_ious(labels, labels_gt, P)
    return float(ious.mean()), float(rotation_error_deg(R[list(perm)], R_gt).mean())


def mean_rotation(labels: list, R: list, labels_gt, R_gt: np.ndarray, P: int) -> float:
    """Mean part rotation error (degrees) of the scans' outputs (labels (n,), R (P, 3, 3)), each
    scored as the evaluation scores it (:func:`scored`)."""
    return float(np.mean([scored(lab, rot, gt, R_true, P)[1]
                          for lab, rot, gt, R_true in zip(labels, R, labels_gt, R_gt)]))


def observed(net, scans: Sequence, num_points: int, seed: int, on_scan: Callable[[], None] | None = None,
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


def instance_folds(scans: Sequence, seed: int, folds: int) -> tuple[np.ndarray | None, np.ndarray]:
    """(each scan's instance (S,), or None where a scan does not say; each scan's fold (S,) of
    ``folds``, :func:`opalign.calibrate.modes.grouped_folds` by instance)."""
    instances = [scan.instance for scan in scans]
    groups = None if None in instances else np.array(instances)
    return groups, grouped_folds(len(scans), groups, folds, seed)
