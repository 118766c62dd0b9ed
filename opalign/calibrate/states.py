"""Fitting the state lines (:mod:`opalign.inference.state_lines`) on labelled scans."""

from __future__ import annotations

import numpy as np

from ..errors import ShapeError


def fit_lines(predicted: np.ndarray, target: np.ndarray, trim: float) -> tuple[np.ndarray, np.ndarray]:
    """(slope (J,), offset (J,)) float64: per joint, the least-squares line target ~ slope x
    predicted + offset over the scans, fitted again without those whose residual exceeds
    ``trim`` times the median absolute residual (a scan whose object frame is a turn off, a
    drawer seen from its side, has a state that no line mends). predicted, target (S, J) float64, S >= 2;
    a joint whose predicted states barely vary keeps slope 1 and takes the mean shift."""
    predicted, target = np.asarray(predicted, dtype=np.float64), np.asarray(target, dtype=np.float64)
    if predicted.ndim != 2 or predicted.shape != target.shape or len(predicted) < 2:
        raise ShapeError("predicted, target", "(S, J) each, S >= 2", (predicted.shape, target.shape))
    slope, offset = np.ones(predicted.shape[1]), np.zeros(predicted.shape[1])
    for k, (x, y) in enumerate(zip(predicted.T, target.T)):
        keep = np.ones(len(x), dtype=bool)
        for _ in range(2):
            if np.ptp(x[keep]) <= 1e-9 or keep.sum() < 2:
                slope[k], offset[k] = 1.0, float(np.mean(y[keep] - x[keep]))
            else:
                slope[k], offset[k] = np.polyfit(x[keep], y[keep], 1)
            residual = np.abs(y - (slope[k] * x + offset[k]))
            keep = residual <= trim * max(float(np.median(residual)), 1e-12)
    return slope, offset
