"""Evaluation: the SPEC section 4 metrics (:mod:`.metrics`) and the canonical-frame calibration
learned methods need (:mod:`.calibration`). numpy and scipy only."""

from .calibration import (
    Calibration,
    apply_calibration,
    calibrate_parts,
    chordal_mean,
    instance_offsets,
    joint_rest_offset,
    joint_to_canonical,
)
from .metrics import (
    IOU_THRESHOLDS,
    THRESHOLDS,
    best_permutation,
    direction_error_deg,
    iou_matrix,
    matched_part_ious,
    part_ious,
    pivot_error,
    rotation_error_deg,
    score_scan,
    summarise,
    translation_error,
)

__all__ = [
    "Calibration",
    "IOU_THRESHOLDS",
    "THRESHOLDS",
    "apply_calibration",
    "best_permutation",
    "calibrate_parts",
    "chordal_mean",
    "direction_error_deg",
    "instance_offsets",
    "iou_matrix",
    "joint_rest_offset",
    "joint_to_canonical",
    "matched_part_ious",
    "part_ious",
    "pivot_error",
    "rotation_error_deg",
    "score_scan",
    "summarise",
    "translation_error",
]
