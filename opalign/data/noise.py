"""A sensor's stray returns, added to points: what training (:func:`opalign.train.data.step_draws`)
and the noisy evaluation (:class:`opalign.eval.perturb.Perturbation`) both draw."""

from __future__ import annotations

import numpy as np

__all__ = ["add_stray_returns"]


def add_stray_returns(points: np.ndarray, rng: np.random.Generator, share: float, spread: float) -> np.ndarray:
    """``points`` (..., 3) float64, each (drawn independently with probability ``share``) moved by
    a Gaussian offset of ``spread`` per coordinate, in place and returned: a sensor's stray
    returns (the draws: one uniform per point, then the offsets of those moved)."""
    stray = rng.random(points.shape[:-1]) < share
    points[stray] += rng.normal(0.0, spread, (int(stray.sum()), 3))
    return points
