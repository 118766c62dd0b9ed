"""Calibration of a learned method's part frames to the category's canonical frame.

A self-supervised method learns its own reconstruction frame, consistent across the instances of
a category but unrelated to the canonical frame of SPEC section 1. The paper's evaluation fixes
the relation once from training scans with GT: per part, the common pose of the reconstruction
part in the canonical frame, found by RANSAC over instances. This is the only place GT touches a
learned method.

Frames and the composition (derivation). For instance i and part p:

- the method works on the scan normalised by a factor ``s_i`` (metres per normalised unit) and
  predicts where a point r of the reconstruction part (its rest state, normalised units) lies:
  ``x_norm = R_cam_rec r + t_norm``; in the camera, ``x = s_i R_cam_rec r + t_cam_rec`` with
  ``t_cam_rec`` the predicted translation mapped back to the camera (``s_i t_norm + centre``);
- the GT is ``x = R_cam_canon q + t_cam_canon``: a canonical rest-frame point q (metres) to the
  camera;
- canonical q is ``q / s_i`` in normalised units, and the common offset (what is calibrated) is
  ``r = R_rec_canon (q / s_i) + t_rec_canon``.

Substituting, ``x = (R_cam_rec R_rec_canon) q + s_i R_cam_rec t_rec_canon + t_cam_rec``, hence

    R_cam_canon = R_cam_rec R_rec_canon
    t_cam_canon = t_cam_rec + s_i R_cam_rec t_rec_canon

and each instance's own offset is ``R_rec_canon = R_cam_rec^T R_cam_canon``,
``t_rec_canon = R_cam_rec^T (t_cam_canon - t_cam_rec) / s_i``: the translation difference must be
rotated back into the reconstruction frame (and rescaled) before instances can be averaged.
With ``s_i = 1`` the predicted and GT translations share one unit (pass both normalised, or both
in metres with a metric distance threshold).

Joint type. A revolute joint's axis has a pivot and a direction; a prismatic joint's only a
direction (its pivot is not defined), and its rest-state offset is a shift, not an angle:
:func:`joint_to_canonical` and :func:`joint_rest_offset` treat the two kinds apart.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..categories import JOINT_TYPES, PRISMATIC
from ..errors import BadInputError, ShapeError
from ..kernels.joints import chordal_mean
from .metrics import rotation_error_deg

__all__ = ["Calibration", "apply_calibration", "calibrate_parts", "chordal_mean", "instance_offsets",
           "joint_rest_offset", "joint_to_canonical"]


@dataclass
class Calibration:
    """Per-part offset from the canonical frame to the reconstruction frame of a learned method.

    R_rec_canon       (P, 3, 3) float64  canonical direction -> reconstruction frame
    t_rec_canon       (P, 3) float64     canonical origin in the reconstruction frame,
                                         normalised units (r = R_rec_canon q / s + t_rec_canon)
    inlier_fraction   (P,) float64       share of instances the RANSAC consensus kept, per part
    num_instances     int                training instances it was estimated from
    """

    R_rec_canon: np.ndarray
    t_rec_canon: np.ndarray
    inlier_fraction: np.ndarray
    num_instances: int

    @property
    def num_parts(self) -> int:
        return int(self.R_rec_canon.shape[0])

    def to_dict(self) -> dict:
        """Plain lists and numbers, for a checkpoint or JSON."""
        return {
            "R_rec_canon": np.asarray(self.R_rec_canon, dtype=np.float64).tolist(),
            "t_rec_canon": np.asarray(self.t_rec_canon, dtype=np.float64).tolist(),
            "inlier_fraction": np.asarray(self.inlier_fraction, dtype=np.float64).tolist(),
            "num_instances": int(self.num_instances),
        }

    @classmethod
    def from_dict(cls, obj: dict) -> "Calibration":
        """Inverse of :meth:`to_dict`; :class:`BadInputError` on a malformed object."""
        try:
            R = np.asarray(obj["R_rec_canon"], dtype=np.float64)
            t = np.asarray(obj["t_rec_canon"], dtype=np.float64)
            frac = np.asarray(obj["inlier_fraction"], dtype=np.float64)
            num = int(obj["num_instances"])
        except (KeyError, TypeError, ValueError) as err:
            raise BadInputError(f"not a calibration object ({err})") from None
        P = R.shape[0] if R.ndim == 3 else -1
        if R.shape != (P, 3, 3) or t.shape != (P, 3) or frac.shape != (P,):
            raise BadInputError(
                f"calibration arrays disagree: R_rec_canon {R.shape}, t_rec_canon {t.shape}, "
                f"inlier_fraction {frac.shape}; expected (P, 3, 3), (P, 3), (P,)"
            )
        return cls(R, t, frac, num)

    def __repr__(self) -> str:
        angles = rotation_error_deg(self.R_rec_canon, np.eye(3))
        parts = ", ".join(
            f"part {p}: rot {a:.1f} deg, t {np.round(t, 3).tolist()}, inliers {f:.0%}"
            for p, (a, t, f) in enumerate(zip(angles, self.t_rec_canon, self.inlier_fraction))
        )
        return f"Calibration(num_instances={self.num_instances}, {parts})"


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


def calibrate_parts(
    R_pred: np.ndarray,
    t_pred: np.ndarray,
    R_gt: np.ndarray,
    t_gt: np.ndarray,
    scale_pred: np.ndarray | None = None,
    iterations: int = 100,
    sample_size: int = 5,
    angle_thresh_deg: float = 10.0,
    dist_thresh: float = 0.25,
    seed: int = 0,
) -> Calibration:
    """Each reconstruction part's common pose in the canonical frame, by RANSAC over instances.

    R_pred (S, P, 3, 3), t_pred (S, P, 3): predicted reconstruction -> camera part poses of S
        training instances (``x = s R_pred r + t_pred``, module docstring); R_gt (S, P, 3, 3),
        t_gt (S, P, 3): their GT canonical -> camera part poses (same units as t_pred);
        scale_pred (S,) or None: per-instance normalisation factor s (units of t per
        normalised unit; None = 1).
    iterations, sample_size: RANSAC rounds and instances drawn per round (all if fewer).
    angle_thresh_deg, dist_thresh: an instance is an inlier of a hypothesis when its offset is
        within this angle AND this distance (normalised units; the paper: 10 deg, 0.25 at mean
        radius 0.5).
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
    return Calibration(R_fit, t_fit, fraction, S)


def apply_calibration(
    calibration: Calibration,
    R_pred: np.ndarray,
    t_pred: np.ndarray,
    scale_pred: np.ndarray | float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Canonical -> camera part poses from predicted reconstruction -> camera part poses.

    R_pred (..., P, 3, 3), t_pred (..., P, 3) float; scale_pred (...) or a float or None (= 1),
    the normalisation factor of each scan as in :func:`calibrate_parts`.
    Returns R (..., P, 3, 3) = R_pred R_rec_canon and
    t (..., P, 3) = t_pred + scale R_pred t_rec_canon, float64.
    """
    R_pred = np.asarray(R_pred, dtype=np.float64)
    t_pred = np.asarray(t_pred, dtype=np.float64)
    P = calibration.num_parts
    if R_pred.ndim < 3 or R_pred.shape[-3:] != (P, 3, 3):
        raise ShapeError("R_pred", f"(..., {P}, 3, 3)", R_pred.shape)
    if t_pred.shape != R_pred.shape[:-1]:
        raise ShapeError("t_pred", str(R_pred.shape[:-1]), t_pred.shape)
    scale = np.ones(R_pred.shape[:-3]) if scale_pred is None else np.asarray(scale_pred, float)
    try:
        scale = np.broadcast_to(scale, R_pred.shape[:-3])
    except ValueError:
        raise ShapeError("scale_pred", str(R_pred.shape[:-3]), scale.shape) from None
    R = R_pred @ calibration.R_rec_canon
    t_offset = np.einsum("...ij,...j->...i", R_pred, calibration.t_rec_canon)
    t = t_pred + scale[..., None, None] * t_offset
    return R, t


def joint_to_canonical(
    calibration: Calibration,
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
    calibration: Calibration, parent: int, child: int, joint_type: str, direction_canon: np.ndarray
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
