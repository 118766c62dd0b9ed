"""Evaluation metrics of SPEC section 4 (as in OP-Align, ECCV 2024, sec. 4, ambiguities settled).

Frames and units: everything is in the scan's (camera) frame and metres; a part pose maps
canonical rest-frame points to the camera, ``x = R q + t``. Angles are reported in degrees.

Conventions settled here (the SPEC leaves them open):

- Part correspondence. ``perm[i]`` is the PREDICTED label matched with GT part ``i``; it is the
  permutation of ``0..P-1`` with the largest mean IoU, the first in lexicographic order
  (identity first) among ties. It is applied to every metric of the scan.
- IoU of a part whose GT and predicted point sets are both empty is 1 (the usual per-shape
  part-segmentation convention), so the mean IoU is always defined. GT background (label -1) is
  left out; a predicted label -1 means "no part".
- Joint correspondence. GT joint ``k`` (parent ``a``, child ``b`` in the category) is matched with
  the predicted joint joining the predicted parts ``{perm[a], perm[b]}`` in either order (a joint
  between two parts is one physical axis; direction signs and which side is "parent" do not
  matter to the scores); failing that, the predicted joint whose child is ``perm[b]``. For the
  star-shaped joint trees of every category here this always finds a distinct joint; a GT joint
  that finds none gets NaN errors, is left out of the means and fails the rates.
- The joint TYPE scored is the GT one: prismatic joints get a direction error only; their pivot
  error is NaN and is left out of means and rates.
- Thresholds are inclusive ("within 5 deg & 5 cm" is ``<= 5`` and ``<= 0.05``).
- Means in :func:`summarise` are over all part (joint) instances of all scans pooled; within a
  category every scan has the same number of parts, so this equals the mean of per-scan means.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Sequence

import numpy as np

from ..categories import PRISMATIC, REVOLUTE, Category, get_category
from ..errors import BadInputError, ShapeError

if TYPE_CHECKING:
    from ..data.scan import GroundTruth
    from ..prediction import Prediction

THRESHOLDS = (5, 10, 15)
"""Degree / centimetre thresholds of the part and joint rates."""

IOU_THRESHOLDS = (75, 50)
"""Mean-IoU thresholds (percent) of the segmentation rates."""

# Slack when comparing mean IoUs of two permutations: sums of the same IoUs in another
# order may differ in the last bit, and a tie must keep the earlier permutation.
_TIE_TOL = 1e-12


def _check_trailing(name: str, a: np.ndarray, trailing: tuple[int, ...], text: str) -> None:
    if a.ndim < len(trailing) or a.shape[a.ndim - len(trailing):] != trailing:
        raise ShapeError(name, text, a.shape)


def rotation_error_deg(R_pred: np.ndarray, R_gt: np.ndarray) -> np.ndarray:
    """Geodesic angle between rotations, ``arccos((tr(R_gt^T R_pred) - 1) / 2)``, in degrees.

    R_pred, R_gt: (..., 3, 3) float, broadcastable. Returns (...) float64 in [0, 180].
    Evaluated as ``atan2(sin, cos)`` of the relative rotation M = R_gt^T R_pred, with
    ``cos = (tr M - 1) / 2`` and ``sin = |vee(M - M^T)| / 2``: on rotations this is the arccos
    above, but it keeps full precision near 0 and 180 degrees (arccos loses half the digits
    there: identical matrices would score ~1e-6 degree) and needs no clipping for matrices a
    rounding away from orthogonal.
    """
    R_pred = np.asarray(R_pred, dtype=np.float64)
    R_gt = np.asarray(R_gt, dtype=np.float64)
    _check_trailing("R_pred", R_pred, (3, 3), "(..., 3, 3)")
    _check_trailing("R_gt", R_gt, (3, 3), "(..., 3, 3)")
    M = np.swapaxes(R_gt, -1, -2) @ R_pred
    cos = (np.trace(M, axis1=-2, axis2=-1) - 1.0) / 2.0
    skew = np.stack(
        [M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]],
        axis=-1,
    )
    sin = np.linalg.norm(skew, axis=-1) / 2.0
    return np.degrees(np.arctan2(sin, cos))


def translation_error(t_pred: np.ndarray, t_gt: np.ndarray) -> np.ndarray:
    """``|t_pred - t_gt|``: t_pred, t_gt (..., 3) float, broadcastable -> (...) float64 (metres)."""
    t_pred = np.asarray(t_pred, dtype=np.float64)
    t_gt = np.asarray(t_gt, dtype=np.float64)
    _check_trailing("t_pred", t_pred, (3,), "(..., 3)")
    _check_trailing("t_gt", t_gt, (3,), "(..., 3)")
    return np.linalg.norm(t_pred - t_gt, axis=-1)


def _unit(name: str, d: np.ndarray) -> np.ndarray:
    _check_trailing(name, d, (3,), "(..., 3)")
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    if not np.all(norm > 0):
        raise BadInputError(f"{name} has a zero-length (or non-finite) direction")
    return d / norm


def direction_error_deg(d_pred: np.ndarray, d_gt: np.ndarray) -> np.ndarray:
    """Sign-free angle between axis directions, ``arccos(|d_pred . d_gt|)``, in degrees.

    d_pred, d_gt: (..., 3) float, any non-zero length (normalised here), broadcastable.
    Returns (...) float64 in [0, 90].
    """
    d_pred = _unit("d_pred", np.asarray(d_pred, dtype=np.float64))
    d_gt = _unit("d_gt", np.asarray(d_gt, dtype=np.float64))
    cos = np.abs(np.sum(d_pred * d_gt, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))


def pivot_error(p_pred: np.ndarray, p_gt: np.ndarray, d_gt: np.ndarray) -> np.ndarray:
    """Distance from the predicted pivot to the GT axis line through ``p_gt`` along ``d_gt``.

    p_pred, p_gt: (..., 3) float (metres); d_gt: (..., 3) float, non-zero (normalised here).
    Returns (...) float64, ``|(p_pred - p_gt) x d_gt|``.
    """
    p_pred = np.asarray(p_pred, dtype=np.float64)
    p_gt = np.asarray(p_gt, dtype=np.float64)
    _check_trailing("p_pred", p_pred, (3,), "(..., 3)")
    _check_trailing("p_gt", p_gt, (3,), "(..., 3)")
    d_gt = _unit("d_gt", np.asarray(d_gt, dtype=np.float64))
    return np.linalg.norm(np.cross(p_pred - p_gt, d_gt), axis=-1)


def _check_labels(labels_pred, labels_gt, num_parts: int) -> tuple[np.ndarray, np.ndarray]:
    labels_pred = np.asarray(labels_pred)
    labels_gt = np.asarray(labels_gt)
    if labels_pred.ndim != 1:
        raise ShapeError("labels_pred", "(N,)", labels_pred.shape)
    if labels_gt.shape != labels_pred.shape:
        raise ShapeError("labels_gt", f"{labels_pred.shape} like labels_pred", labels_gt.shape)
    if num_parts < 1:
        raise BadInputError(f"num_parts must be at least 1, got {num_parts}")
    for name, labels in (("labels_pred", labels_pred), ("labels_gt", labels_gt)):
        if labels.size and not np.issubdtype(labels.dtype, np.integer):
            raise BadInputError(f"{name} must hold integer labels, got dtype {labels.dtype}")
        if labels.size and (labels.min() < -1 or labels.max() >= num_parts):
            raise BadInputError(
                f"{name} must lie in -1..{num_parts - 1}, got {labels.min()}..{labels.max()}"
            )
    return labels_pred.astype(np.int64), labels_gt.astype(np.int64)


def iou_matrix(labels_pred: np.ndarray, labels_gt: np.ndarray, num_parts: int) -> np.ndarray:
    """IoU of every (predicted label, GT label) pair over the points whose GT is not background.

    labels_pred, labels_gt: (N,) int in -1..P-1 (GT -1 = background, left out; predicted -1 = no
    part). Returns (P, P) float64, ``[i, j]`` = IoU of predicted part i with GT part j; 1 where
    both sets are empty.
    """
    labels_pred, labels_gt = _check_labels(labels_pred, labels_gt, num_parts)
    keep = labels_gt >= 0
    pred, gt = labels_pred[keep], labels_gt[keep]
    assigned = pred >= 0
    inter = np.zeros((num_parts, num_parts), dtype=np.int64)
    np.add.at(inter, (pred[assigned], gt[assigned]), 1)
    count_pred = np.bincount(pred[assigned], minlength=num_parts)
    count_gt = np.bincount(gt, minlength=num_parts)
    union = count_pred[:, None] + count_gt[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1), 1.0)


def part_ious(labels_pred: np.ndarray, labels_gt: np.ndarray, num_parts: int) -> np.ndarray:
    """IoU of predicted part p with GT part p, for each p: (N,), (N,) int -> (P,) float64.

    Same conventions as :func:`iou_matrix` (its diagonal).
    """
    return np.diagonal(iou_matrix(labels_pred, labels_gt, num_parts)).copy()


def best_permutation(
    labels_pred: np.ndarray, labels_gt: np.ndarray, num_parts: int
) -> tuple[int, ...]:
    """The part correspondence of SPEC section 4: ``perm[i]`` = predicted label matched to GT i.

    Tries every permutation of ``0..P-1`` in lexicographic order (identity first) and keeps the
    first one with the largest mean IoU. Inputs as :func:`iou_matrix`.
    """
    return _best_of(iou_matrix(labels_pred, labels_gt, num_parts))


def matched_part_ious(labels_pred: np.ndarray, labels_gt: np.ndarray,
                      num_parts: int) -> tuple[tuple[int, ...], np.ndarray]:
    """(:func:`best_permutation`, the IoU (P,) float64 of each GT part with its matched
    predicted part). Inputs as :func:`iou_matrix`."""
    ious = iou_matrix(labels_pred, labels_gt, num_parts)
    perm = _best_of(ious)
    return perm, ious[list(perm), np.arange(num_parts)]


def _best_of(ious: np.ndarray) -> tuple[int, ...]:
    """The first permutation in lexicographic order with the largest mean of ``ious[perm[i], i]``."""
    gt_index = np.arange(ious.shape[0])
    best, best_mean = None, -np.inf
    for perm in itertools.permutations(range(ious.shape[0])):
        mean = float(ious[list(perm), gt_index].mean())
        if mean > best_mean + _TIE_TOL:
            best, best_mean = perm, mean
    return best


def _match_joints(
    category: Category, pred_joints: Sequence, perm: tuple[int, ...]
) -> list[int | None]:
    """Index into ``pred_joints`` of the joint matched with each GT joint (see module docstring)."""
    matched = []
    for spec in category.joints:
        pair = {perm[spec.parent], perm[spec.child]}
        found = next(
            (i for i, j in enumerate(pred_joints) if {int(j.parent), int(j.child)} == pair), None
        )
        if found is None:
            found = next(
                (i for i, j in enumerate(pred_joints) if int(j.child) == perm[spec.child]), None
            )
        matched.append(found)
    return matched


def score_scan(
    pred: "Prediction", gt: "GroundTruth", category: Category | str | None = None
) -> dict:
    """Every SPEC section 4 metric of one scan, under the scan's best part permutation.

    pred: the method's prediction, segmentation (N,) in the same point order as ``gt.labels``.
    gt: the scan's ground truth (its joints in the category's joint order).
    category: the category (or its name) giving part count, joint parents/children and types;
        defaults to ``pred.category``.

    Returns a dict of plain Python values (JSON-ready apart from NaN):
      permutation  list of P int, ``permutation[i]`` = predicted label matched to GT part i
      part_iou     list of P float in [0, 1], IoU of GT part i with its matched predicted part
      miou         float in [0, 1], mean of ``part_iou``
      rot_err_deg  list of P float, geodesic error of each GT part's matched predicted rotation
      trans_err_m  list of P float, metres
      joint_types  list of J str, the GT (category) joint types
      dir_err_deg  list of J float, sign-free direction error (NaN: no predicted joint matched)
      pivot_err_m  list of J float, point-to-GT-line distance (NaN for prismatic or unmatched)
    """
    if not isinstance(category, Category):
        category = get_category(pred.category if category is None else category)
    num_parts = category.num_parts
    if gt.num_parts != num_parts or gt.num_joints != category.num_joints:
        raise BadInputError(
            f"ground truth has {gt.num_parts} parts and {gt.num_joints} joints, category "
            f"{category.name} has {num_parts} and {category.num_joints}"
        )
    pred_labels = sorted(int(p.label) for p in pred.parts)
    if pred_labels != list(range(num_parts)):
        raise BadInputError(
            f"prediction must have one pose per part label 0..{num_parts - 1}, got {pred_labels}"
        )
    if gt.joint_types is not None and tuple(gt.joint_types) != category.joint_types:
        raise BadInputError(
            f"ground-truth joint types {tuple(gt.joint_types)} differ from category "
            f"{category.name}'s {category.joint_types}"
        )
    labels_pred = np.asarray(pred.segmentation)
    labels_gt = np.asarray(gt.labels)
    if labels_pred.shape != labels_gt.shape:
        raise ShapeError(
            "prediction segmentation", f"{labels_gt.shape} like the GT labels", labels_pred.shape
        )

    perm, part_iou = matched_part_ious(labels_pred, labels_gt, num_parts)

    by_label = {int(p.label): p for p in pred.parts}
    R_pred = np.stack([by_label[perm[i]].rotation for i in range(num_parts)]).astype(np.float64)
    t_pred = np.stack([by_label[perm[i]].translation for i in range(num_parts)]).astype(np.float64)
    rot_err = rotation_error_deg(R_pred, gt.part_rotations)
    trans_err = translation_error(t_pred, gt.part_translations)

    dir_err, piv_err = [], []
    for k, (spec, m) in enumerate(zip(category.joints, _match_joints(category, pred.joints, perm))):
        if m is None:
            dir_err.append(float("nan"))
            piv_err.append(float("nan"))
            continue
        joint = pred.joints[m]
        dir_err.append(float(direction_error_deg(joint.direction, gt.joint_directions[k])))
        if spec.type == REVOLUTE:
            piv_err.append(
                float(pivot_error(joint.pivot, gt.joint_pivots[k], gt.joint_directions[k]))
            )
        else:
            piv_err.append(float("nan"))

    return {
        "permutation": [int(p) for p in perm],
        "part_iou": [float(v) for v in part_iou],
        "miou": float(part_iou.mean()),
        "rot_err_deg": [float(v) for v in rot_err],
        "trans_err_m": [float(v) for v in trans_err],
        "joint_types": list(category.joint_types),
        "dir_err_deg": dir_err,
        "pivot_err_m": piv_err,
    }


def _pooled(per_scan: list[dict], key: str) -> np.ndarray:
    values = [v for s in per_scan for v in s[key]]
    return np.asarray(values, dtype=np.float64)


def _mean_or_none(values: np.ndarray) -> float | None:
    values = values[np.isfinite(values)]
    return float(values.mean()) if values.size else None


def _median_or_none(values: np.ndarray) -> float | None:
    values = values[np.isfinite(values)]
    return float(np.median(values)) if values.size else None


def _parts_within(scan: dict, deg: float) -> bool:
    rot = np.asarray(scan["rot_err_deg"], dtype=np.float64)
    trans = np.asarray(scan["trans_err_m"], dtype=np.float64)
    return bool(np.all((rot <= deg) & (trans <= deg / 100.0)))


def _joints_within(scan: dict, deg: float) -> bool:
    for kind, d, p in zip(scan["joint_types"], scan["dir_err_deg"], scan["pivot_err_m"]):
        if not d <= deg:  # NaN (unmatched joint) fails too
            return False
        if kind != PRISMATIC and not p <= deg / 100.0:
            return False
    return True


def summarise(per_scan: list[dict]) -> dict:
    """The dataset-level numbers of SPEC section 4 from :func:`score_scan` results.

    Returns a dict of plain Python values:
      num_scans          int
      miou_pct           mean IoU over all part instances, percent
      rot_err_deg, trans_err_m, dir_err_deg, pivot_err_m
                         means over all part (joint) instances pooled; pivot over revolute joints
                         only; NaN entries (unmatched joints) left out
      rot_err_deg_median, trans_err_m_median, dir_err_deg_median, pivot_err_m_median
      part_rate_{5,10,15}   fraction of scans whose every part is within X deg AND X cm
      joint_rate_{5,10,15}  fraction of scans whose every joint is within X deg in direction AND
                            (revolute only) X cm in pivot; prismatic joints by direction alone
      iou_rate_{75,50}      fraction of scans with mean IoU >= 75 % (50 %)
    Means, medians and rates are None where there is nothing to average (no scans; no revolute
    joints for the pivot), never NaN.
    """
    n = len(per_scan)
    out: dict = {"num_scans": n}
    miou = _mean_or_none(_pooled(per_scan, "part_iou"))
    out["miou_pct"] = None if miou is None else 100.0 * miou
    pivots = np.asarray(
        [
            p
            for s in per_scan
            for kind, p in zip(s["joint_types"], s["pivot_err_m"])
            if kind == REVOLUTE
        ],
        dtype=np.float64,
    )
    for key, values in (
        ("rot_err_deg", _pooled(per_scan, "rot_err_deg")),
        ("trans_err_m", _pooled(per_scan, "trans_err_m")),
        ("dir_err_deg", _pooled(per_scan, "dir_err_deg")),
        ("pivot_err_m", pivots),
    ):
        out[key] = _mean_or_none(values)
        out[f"{key}_median"] = _median_or_none(values)
    for x in THRESHOLDS:
        out[f"part_rate_{x}"] = sum(_parts_within(s, x) for s in per_scan) / n if n else None
        out[f"joint_rate_{x}"] = sum(_joints_within(s, x) for s in per_scan) / n if n else None
    for x in IOU_THRESHOLDS:
        out[f"iou_rate_{x}"] = sum(s["miou"] >= x / 100.0 for s in per_scan) / n if n else None
    return out
