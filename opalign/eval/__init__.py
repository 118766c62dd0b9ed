"""Evaluation: the metrics of the prediction contract (:mod:`.metrics`), the perturbations
(:mod:`.perturb`) and the runner over a folder of scans (:mod:`.runner`). Only the metrics are
imported here: numpy and scipy only."""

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
    "IOU_THRESHOLDS",
    "THRESHOLDS",
    "best_permutation",
    "direction_error_deg",
    "iou_matrix",
    "matched_part_ious",
    "part_ious",
    "pivot_error",
    "rotation_error_deg",
    "score_scan",
    "summarise",
    "translation_error",
]
