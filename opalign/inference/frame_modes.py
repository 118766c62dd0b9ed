"""A second frame mode: the geometry that tells it, and the classifier that reads it at predict.

A self-supervised frame can be consistent across instances only up to a discrete turn. A
suitcase's two shells map onto each other by a half turn, and a washer's door is hinged left on
some instances and right on others. Under the wrong mode a part's visible points lie where that
part's points never lie. :func:`part_geometry` summarises where each part's points fall in its
canonical frame, and :class:`ModeClassifier` reads from it which mode a scan is in.
:mod:`opalign.calibrate.modes` fits the classifier.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BadInputError, ShapeError


#: Per part: the 5 % and 95 % quantiles and the mean of each canonical coordinate, and its share of points.
FEATURES_PER_PART = 10


_QUANTILES = (0.05, 0.95)


def part_geometry(points: np.ndarray, labels: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(P * FEATURES_PER_PART,) float64: where each part's points fall in its own canonical frame.

    points (n, 3) float, labels (n,) int in 0..P-1, and part poses R (P, 3, 3), t (P, 3) mapping
    canonical coordinates to the points' frame (x = R q + t), all in one unit (the network's
    normalised frame, where every cloud has the same mean radius). For part p, with
    q = R_p^T (x - t_p) over its points: the 5 % and 95 % quantiles of each coordinate of q, its
    mean, and the part's share of the points. A part without points gives zeros. The result does
    not change when the points and the poses move together by one rigid motion.
    """
    points = np.asarray(points, dtype=np.float64)
    labels = np.asarray(labels)
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    P = R.shape[0] if R.ndim == 3 else -1
    if R.shape != (P, 3, 3) or t.shape != (P, 3):
        raise ShapeError("R, t", "(P, 3, 3), (P, 3)", (R.shape, t.shape))
    if points.ndim != 2 or points.shape[1] != 3 or labels.shape != (points.shape[0],):
        raise ShapeError("points, labels", "(n, 3), (n,)", (points.shape, labels.shape))
    features = np.zeros((P, FEATURES_PER_PART))
    for p in range(P):
        mine = points[labels == p]
        if len(mine) == 0:
            continue
        q = (mine - t[p]) @ R[p]
        features[p, :6] = np.quantile(q, _QUANTILES, axis=0).ravel()
        features[p, 6:9] = q.mean(axis=0)
        features[p, 9] = len(mine) / len(points)
    return features.ravel()


@dataclass
class ModeClassifier:
    """A logistic regression on standardised features, x = (f - mean) / scale, read directly or
    through one hidden layer of rectified units: P(yes) = sigmoid(w . h + b), h = x, or
    h = max(0, x W + c) where ``hidden`` holds W and c. Here, yes is the second mode; in the view
    prior's turn classifier (:mod:`opalign.inference.turn_features`), the right turn.

    mean, scale (F,) float64 (scale > 0); weights (F,) float64, or (H,) with a hidden layer;
    bias float; hidden: (W (F, H), c (H,)) float64, or None (the regression reads x).
    """

    mean: np.ndarray
    scale: np.ndarray
    weights: np.ndarray
    bias: float
    hidden: tuple[np.ndarray, np.ndarray] | None = None

    def probability(self, features: np.ndarray) -> np.ndarray:
        """(...,) float64 probability of yes for features (..., F)."""
        f = np.asarray(features, dtype=np.float64)
        if f.shape[-1:] != self.mean.shape:
            raise ShapeError("features", f"(..., {self.mean.shape[0]})", f.shape)
        h = (f - self.mean) / self.scale
        if self.hidden is not None:
            h = np.maximum(h @ self.hidden[0] + self.hidden[1], 0.0)
        z = h @ self.weights + self.bias
        return 0.5 * (1.0 + np.tanh(0.5 * z))  # the logistic function, without overflow

    def to_dict(self) -> dict:
        obj = {"mean": self.mean.tolist(), "scale": self.scale.tolist(), "weights": self.weights.tolist(),
               "bias": float(self.bias)}
        if self.hidden is not None:
            obj["hidden_weights"], obj["hidden_bias"] = self.hidden[0].tolist(), self.hidden[1].tolist()
        return obj

    @classmethod
    def from_dict(cls, obj: dict, num_features: int) -> "ModeClassifier":
        """Inverse of :meth:`to_dict` (a record without a hidden layer reads x directly);
        BadInputError unless it has ``num_features`` finite features."""
        try:
            arrays = [np.asarray(obj[k], dtype=np.float64) for k in ("mean", "scale", "weights")]
            bias = float(obj["bias"])
            hidden = None if "hidden_weights" not in obj else (
                np.asarray(obj["hidden_weights"], dtype=np.float64), np.asarray(obj["hidden_bias"], dtype=np.float64))
        except (KeyError, TypeError, ValueError) as err:
            raise BadInputError(f"not a mode classifier ({err})") from None
        F = num_features
        # The weights' length: F without a hidden layer, else the hidden units'.
        H = len(arrays[2]) if hidden is not None and arrays[2].ndim == 1 else F
        shapes = [(F,), (F,), (H,)] + ([] if hidden is None else [(F, H), (H,)])
        given = arrays + ([] if hidden is None else list(hidden))
        if (H < 1 or any(a.shape != shape for a, shape in zip(given, shapes))
                or not all(np.all(np.isfinite(a)) for a in given) or not np.all(arrays[1] > 0)
                or not np.isfinite(bias)):
            raise BadInputError(f"the mode classifier does not have {num_features} finite features")
        return cls(*arrays, bias, hidden)
