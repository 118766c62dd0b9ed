"""Sensor-like perturbations of a scan's points, to measure how a method holds up off its data.

The generated scans hold a depth camera's flying pixels already, but not the jitter of a real
sensor's depth nor the stray returns a crop keeps. :class:`Perturbation` adds both to the
points a method sees, seeded per scan so an evaluation repeats exactly; ground truth is left
as it is (a stray point keeps the label of the point it was moved from, so segmentation is
still scored on every point).

Scan frame, metres.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..data.noise import add_stray_returns
from ..errors import BadInputError

__all__ = ["Perturbation"]


@dataclass(frozen=True)
class Perturbation:
    """jitter_m: standard deviation (metres) of the Gaussian noise added to every coordinate;
    outlier_share: the share of points, each drawn independently, moved by a further Gaussian
    offset of outlier_spread_m per coordinate (stray returns); seed: with the scan's index, what
    the draws are made from."""

    jitter_m: float = 0.0
    outlier_share: float = 0.0
    outlier_spread_m: float = 0.1
    seed: int = 0

    def __post_init__(self):
        if not (np.isfinite(self.jitter_m) and self.jitter_m >= 0):
            raise BadInputError(f"the jitter must be a length >= 0 in metres, got {self.jitter_m}")
        if not (0.0 <= self.outlier_share <= 1.0):
            raise BadInputError(f"the outlier share must lie in 0..1, got {self.outlier_share}")
        if not (np.isfinite(self.outlier_spread_m) and self.outlier_spread_m > 0):
            raise BadInputError(f"the outlier spread must be a length > 0 in metres, got {self.outlier_spread_m}")

    @property
    def is_identity(self) -> bool:
        return self.jitter_m == 0 and self.outlier_share == 0

    def apply(self, points: np.ndarray, index: int) -> np.ndarray:
        """(N, 3) float64: ``points`` (N, 3) perturbed with the draws of scan ``index``; the
        points themselves where nothing is to be added."""
        points = np.asarray(points, dtype=np.float64)
        if self.is_identity:
            return points
        rng = np.random.default_rng([self.seed, int(index)])
        out = points + rng.normal(0.0, self.jitter_m, points.shape) if self.jitter_m else points.copy()
        return add_stray_returns(out, rng, self.outlier_share, self.outlier_spread_m)

    def to_dict(self) -> dict:
        return asdict(self)
