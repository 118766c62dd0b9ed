"""The paper's per-part offsets, fitted by RANSAC over labelled scans (the frames' derivation:
:mod:`opalign.inference.offsets`).

Each labelled instance gives its own offset, ``R_rec_canon = R_cam_rec^T R_cam_canon``,
``t_rec_canon = R_cam_rec^T (t_cam_canon - t_cam_rec) / s_i``: the translation difference is
rotated back into the reconstruction frame (and rescaled) before instances can be averaged.
RANSAC keeps the offset most instances agree on. A revolute joint's axis has a pivot and a
direction; a prismatic joint's only a direction, and its rest-state offset is a shift:
:func:`joint_to_canonical` and :func:`joint_rest_offset` treat the two kinds apart.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from ..categories import JOINT_TYPES, PRISMATIC
from ..errors import BadInputError, ShapeError
from ..eval.metrics import rotation_error_deg
from ..inference.offsets import PartOffsets
from ..kernels.joints import chordal_mean
from .config import CalibrationConfig


def _check_poses(R_pred, t_pred, R_gt, t_gt, scale_pred):
    R_pred = np.asarray(R_pred, dtype=np.float64)
    if R_pred.ndim != 4 or R_pred.shape[2:] != (3, 3):
        raise ShapeError("R_pred", "(S, P, 3, 3)", R_pred.shape)
    S, P = R_pred.shape[:2]
    if S == 0 or P == 0:
        raise BadInputError(f"calibration needs at least one instance and part, got S={S}, P={P}")
    R_gt = np.asarray(R_gt, dtype=np.float64)
    t_pred = np.asarray(t_pred, dtype=np.float64)
    t_gt = np.asarray(t_gt, dtype=np.float64)
    for name, a, shape in (
        ("R_gt", R_gt, (S, P, 3, 3)),
        ("t_pred", t_pred, (S, P, 3)),
        ("t_gt", t_gt, (S, P, 3)),
    ):
        if a.shape != shape:
            raise ShapeError(name, str(shape), a.shape)
    if scale_pred is None:
        scale = np.ones(S)
    else:
        scale = np.asarray(scale_pred, dtype=np.float64)
        if scale.shape != (S,):
            raise ShapeError("scale_pred", f"({S},)", scale.shape)
        if not np.all(scale > 0) or not np.all(np.isfinite(scale)):
            raise BadInputError("scale_pred must be finite and > 0")
    for name, a in (("R_pred", R_pred), ("t_pred", t_pred), ("R_gt", R_gt), ("t_gt", t_gt)):
        if not np.all(np.isfinite(a)):
            raise BadInputError(f"{name} holds NaN or inf")
    return R_pred, t_pred, R_gt, t_gt, scale


def instance_offsets(
    R_pred: np.ndarray,
    t_pred: np.ndarray,
    R_gt: np.ndarray,
    t_gt: np.ndarray,
    scale_pred: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Each instance's own canonical -> reconstruction offset (module docstring, derivation).

    R_pred (S, P, 3, 3), t_pred (S, P, 3): predicted reconstruction -> camera part poses
    (``x = s R_pred r + t_pred``);
    R_gt (S, P, 3, 3), t_gt (S, P, 3): GT canonical -> camera part poses; scale_pred (S,) or None.
    Returns R_rec_canon (S, P, 3, 3) = R_pred^T R_gt and
    t_rec_canon (S, P, 3) = R_pred^T (t_gt - t_pred) / scale, float64.
    """
    R_pred, t_pred, R_gt, t_gt, scale = _check_poses(R_pred, t_pred, R_gt, t_gt, scale_pred)
    R_off = np.einsum("spji,spjk->spik", R_pred, R_gt)
    t_off = np.einsum("spji,spj->spi", R_pred, t_gt - t_pred) / scale[:, None, None]
    return R_off, t_off


def _ransac_part(R_off, t_off, rng, iterations, sample_size, angle_thresh_deg, dist_thresh, counted=None):
    """The inliers (S,) bool of the best hypothesis; ``counted`` (S,) bool: the instances whose
    agreement scores a hypothesis (None: all)."""
    S = R_off.shape[0]
    k = min(sample_size, S)
    best, best_score = np.zeros(S, dtype=bool), 0
    for _ in range(iterations):
        sample = rng.choice(S, size=k, replace=False)
        R_hat = chordal_mean(R_off[sample])
        t_hat = t_off[sample].mean(axis=0)
        inliers = (rotation_error_deg(R_off, R_hat) <= angle_thresh_deg) & (
            np.linalg.norm(t_off - t_hat, axis=-1) <= dist_thresh
        )
        score = int(inliers.sum() if counted is None else (inliers & counted).sum())
        if score > best_score:
            best, best_score = inliers, score
    return best


def fit_part_offsets(
    R_pred: np.ndarray,
    t_pred: np.ndarray,
    R_gt: np.ndarray,
    t_gt: np.ndarray,
    scale_pred: np.ndarray | None = None,
    iterations: int = CalibrationConfig.ransac_iterations,
    sample_size: int = CalibrationConfig.ransac_sample_size,
    angle_thresh_deg: float = CalibrationConfig.ransac_angle_deg,
    dist_thresh: float = CalibrationConfig.ransac_distance,
    seed: int = 0,
) -> PartOffsets:
    """Each reconstruction part's common pose in the canonical frame, by RANSAC over instances.

    R_pred (S, P, 3, 3), t_pred (S, P, 3): predicted reconstruction -> camera part poses of S
        training instances (``x = s R_pred r + t_pred``, module docstring); R_gt (S, P, 3, 3),
        t_gt (S, P, 3): their GT canonical -> camera part poses (same units as t_pred);
        scale_pred (S,) or None: per-instance normalisation factor s (units of t per
        normalised unit; None = 1).
    iterations, sample_size: RANSAC rounds and instances drawn per round (all if fewer).
    angle_thresh_deg, dist_thresh: an instance is an inlier of a hypothesis when its offset is
        within this angle AND this distance (normalised units). The defaults are
        :class:`CalibrationConfig`'s (the paper's).
    seed: the sampling seed; the result is a function of the inputs and the seed.

    Per part: a hypothesis is the chordal mean rotation and mean translation of a sample of the
    instance offsets (:func:`instance_offsets`); the largest inlier set (first found among ties)
    is refitted the same way. A part whose best set is empty (every instance disagrees with every
    hypothesis) is fitted on all instances with a warning.

    The parts' fits are linked through one reference, the part with the largest consensus: the
    other parts' hypotheses are scored by the reference's inliers they agree with. A scan whose
    whole frame is turned (by a box's 180-degree symmetry, say) is wrong for all its parts at
    once, and a part whose offsets spread (a lid at many opening states) could otherwise settle
    on the turned scans' mode while the reference settles on the right one. A hypothesis's
    inliers are still all the instances within the thresholds.
    """
    if iterations < 1 or sample_size < 1:
        raise BadInputError(
            f"iterations and sample_size must be >= 1, got {iterations} and {sample_size}"
        )
    if not angle_thresh_deg >= 0 or not dist_thresh >= 0:
        raise BadInputError("angle_thresh_deg and dist_thresh must be >= 0")
    R_off, t_off = instance_offsets(R_pred, t_pred, R_gt, t_gt, scale_pred)
    S, P = R_off.shape[:2]
    rng = np.random.default_rng(seed)
    R_fit = np.empty((P, 3, 3))
    t_fit = np.empty((P, 3))
    fraction = np.empty(P)
    found = [_ransac_part(R_off[:, p], t_off[:, p], rng, iterations, sample_size, angle_thresh_deg,
                          dist_thresh) for p in range(P)]
    reference = int(np.argmax([f.sum() for f in found]))
    for p in range(P):
        inliers = found[p]
        if p != reference and found[reference].any():
            inliers = _ransac_part(R_off[:, p], t_off[:, p], rng, iterations, sample_size,
                                   angle_thresh_deg, dist_thresh, counted=found[reference])
        fraction[p] = inliers.mean()
        if not inliers.any():
            warnings.warn(
                f"calibration: no instance of part {p} is within {angle_thresh_deg} deg and "
                f"{dist_thresh} of any hypothesis; fitting part {p} on all {S} instances",
                RuntimeWarning,
                stacklevel=2,
            )
            inliers = np.ones(S, dtype=bool)
        R_fit[p] = chordal_mean(R_off[inliers, p])
        t_fit[p] = t_off[inliers, p].mean(axis=0)
    return PartOffsets(R_fit, t_fit, fraction, S)


def joint_to_canonical(
    calibration: PartOffsets,
    base: int,
    joint_type: str,
    direction_rec: np.ndarray,
    pivot_rec: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """A joint axis written in the reconstruction frame, in the canonical frame.

    The axis moves with the base (parent) part, so it goes through that part's offset:
    ``d_canon = R_rec_canon^T d_rec``, ``pivot_canon = R_rec_canon^T (pivot_rec - t_rec_canon)``.
    direction_rec (3,) float, non-zero; pivot_rec (3,) float, normalised units, needed for a
    revolute joint and ignored for a prismatic one. Returns (d_canon (3,) unit float64,
    pivot_canon (3,) float64 in normalised units, or None for a prismatic joint, which has no
    pivot).
    """
    if joint_type not in JOINT_TYPES:
        raise BadInputError(f"joint type must be one of {JOINT_TYPES}, got {joint_type!r}")
    R = calibration.R_rec_canon[base]
    d = np.asarray(direction_rec, dtype=np.float64).reshape(3)
    if not np.linalg.norm(d) > 0:
        raise BadInputError("direction_rec must be non-zero")
    d_canon = R.T @ (d / np.linalg.norm(d))
    if joint_type == PRISMATIC:
        return d_canon, None
    if pivot_rec is None:
        raise BadInputError("a revolute joint needs pivot_rec")
    pivot = np.asarray(pivot_rec, dtype=np.float64).reshape(3)
    return d_canon, R.T @ (pivot - calibration.t_rec_canon[base])


def joint_rest_offset(
    calibration: PartOffsets, parent: int, child: int, joint_type: str, direction_canon: np.ndarray
) -> float:
    """The joint state of the canonical frame at the reconstruction's rest state.

    A state predicted relative to the reconstruction's rest plus this offset is the state from
    the category's rest (SPEC section 1). The reconstruction's rest child sits where the
    canonical child at state ``delta`` sits, so:

    - revolute: ``R_rec_canon[parent]^T R_rec_canon[child] = Rot(direction_canon, delta)``;
      delta (radians, in [-pi, pi)) is the signed angle of that rotation about
      ``direction_canon`` (its twist, when noise tilted it off the axis);
    - prismatic: the rotations agree and
      ``t_rec_canon[child] - t_rec_canon[parent] = delta R_rec_canon[parent] direction_canon``;
      delta is in normalised units (times the scan's scale for metres).

    direction_canon: (3,) float, non-zero, the joint direction in the canonical frame (the sign
    for which a positive state opens the part).
    """
    if joint_type not in JOINT_TYPES:
        raise BadInputError(f"joint type must be one of {JOINT_TYPES}, got {joint_type!r}")
    d = np.asarray(direction_canon, dtype=np.float64).reshape(3)
    if not np.linalg.norm(d) > 0:
        raise BadInputError("direction_canon must be non-zero")
    d = d / np.linalg.norm(d)
    R_parent = calibration.R_rec_canon[parent]
    if joint_type == PRISMATIC:
        shift = calibration.t_rec_canon[child] - calibration.t_rec_canon[parent]
        return float(d @ (R_parent.T @ shift))
    # Swing-twist split of the relative rotation: the twist about d is the joint's rotation,
    # the swing (noise tilting the axis) is dropped.
    x, y, z, w = Rotation.from_matrix(R_parent.T @ calibration.R_rec_canon[child]).as_quat()
    twist = 2.0 * np.arctan2(d @ np.array([x, y, z]), w)
    return float((twist + np.pi) % (2.0 * np.pi) - np.pi)
