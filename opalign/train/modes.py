"""A calibration's second frame mode: the geometry that tells it, and the classifier that learns it.

A self-supervised frame can be consistent across instances only up to a discrete turn. A
suitcase's two shells or a laptop's two slabs, open at any angle, map onto each other by a half
turn about the line that bisects them, and the network settles some scans one way and some the
other (docs/dev/limitations-0.1.md). A washer's door is hinged on the left of some instances and on the
right of others. The calibration's RANSAC fixes the majority's frame; a scan in the other mode
is then wrong for every part at once, by about 180 degrees, or its door opens the wrong way.

Under the wrong mode a part's visible points lie where that part's points never lie: the seen
side of a shell faces the other way, a slab's thickness falls on the wrong side of its plane, a
door lies on the wrong side of the body.
:func:`part_geometry` summarises where each part's points fall in its canonical frame, and a
logistic regression (:class:`ModeClassifier`), fitted on the calibration scans (training GT, as
the rest of the calibration), reads from the geometry under both modes which one a scan is in.
Where the near-symmetry is close enough that the geometry cannot tell (a laptop's slabs of
equal size), the camera can: the calibration adds each mode's distance to the training views
(:mod:`opalign.train.views`) to the features, and the wrong mode stands the object upside down.
:mod:`opalign.train.calibrate` fits the second mode and keeps it only where cross-validation on
the calibration scans says that it lowers their rotation error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import BadInputError, ShapeError

__all__ = ["FEATURES_PER_PART", "ModeClassifier", "cross_validated_modes", "fit_classifier", "fit_hidden_classifier",
           "grouped_folds", "part_geometry"]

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
    prior's turn classifier (:mod:`opalign.train.turns`), the right turn.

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


def _standardised(features: np.ndarray, yes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(X (S, F), y (S,) bool, mean (F,), scale (F,)) checked; both classes must occur."""
    X = np.asarray(features, dtype=np.float64)
    y = np.asarray(yes, dtype=bool)
    if X.ndim != 2 or y.shape != (X.shape[0],):
        raise ShapeError("features, second", "(S, F), (S,)", (X.shape, y.shape))
    if y.all() or not y.any():
        raise BadInputError("a mode classifier needs scans of both modes")
    mean = X.mean(axis=0)
    # A constant feature (a part never seen) carries nothing; scale 1 keeps it harmless.
    scale = np.where(X.std(axis=0) > 1e-9, X.std(axis=0), 1.0)
    return X, y, mean, scale


def fit_classifier(features: np.ndarray, second: np.ndarray, strength: float = 1.0) -> ModeClassifier:
    """The L2-regularised logistic regression (inverse strength ``strength``) of ``second`` (S,)
    bool on ``features`` (S, F), standardised per feature; both classes must occur."""
    from sklearn.linear_model import LogisticRegression

    X, y, mean, scale = _standardised(features, second)
    model = LogisticRegression(C=strength, max_iter=5000).fit((X - mean) / scale, y)
    return ModeClassifier(mean, scale, model.coef_[0].astype(np.float64), float(model.intercept_[0]))


def fit_hidden_classifier(features: np.ndarray, yes: np.ndarray, hidden: int, penalty: float, seed: int = 0
                          ) -> ModeClassifier:
    """The classifier of ``yes`` (S,) bool on ``features`` (S, F), standardised per feature,
    through ``hidden`` rectified units, fitted with L2 penalty ``penalty`` on the weights
    (scikit-learn's MLPClassifier, Adam, seeded: the same data give the same classifier); both
    classes must occur."""
    from sklearn.neural_network import MLPClassifier

    X, y, mean, scale = _standardised(features, yes)
    model = MLPClassifier((hidden,), alpha=penalty, max_iter=2000, random_state=seed).fit((X - mean) / scale, y)
    (W, w), (c, b) = model.coefs_, model.intercepts_
    return ModeClassifier(mean, scale, w[:, 0].astype(np.float64), float(b[0]),
                          (W.astype(np.float64), c.astype(np.float64)))


def grouped_folds(num_scans: int, groups: np.ndarray | None = None, folds: int = 5, seed: int = 0
                  ) -> np.ndarray:
    """(S,) int64: each scan's fold, a seeded shuffle of the groups (S,) (one object instance's
    scans share a fold; without groups, of the scans), at most ``folds`` of them."""
    _, group = np.unique(np.arange(num_scans) if groups is None else np.asarray(groups), return_inverse=True)
    if group.shape != (num_scans,):
        raise ShapeError("groups", f"({num_scans},)", np.shape(groups))
    count = group.max() + 1
    return (np.random.default_rng(seed).permutation(count) % max(1, min(folds, count)))[group]


def cross_validated_modes(features: np.ndarray, second: np.ndarray, groups: np.ndarray | None = None,
                          folds: int = 5, seed: int = 0, strength: float = 1.0) -> np.ndarray:
    """(S,) bool: each scan's mode (True: the second) as a classifier fitted WITHOUT its fold
    chooses it.

    features (S, F); second (S,) bool: the mode each scan is in, which the classifier learns;
    groups (S,) int or None: scans of one group (one object instance) share a fold, so that the
    choice is that for an instance the classifier has not seen. A training share with one mode
    only chooses that mode. Folds are :func:`grouped_folds`'.
    """
    X = np.asarray(features, dtype=np.float64)
    second = np.asarray(second, dtype=bool)
    S = X.shape[0]
    if second.shape != (S,):
        raise ShapeError("second", f"({S},)", second.shape)
    fold = grouped_folds(S, groups, folds, seed)
    chosen = np.empty(S, dtype=bool)
    for k in np.unique(fold):
        held, train = fold == k, fold != k
        if not train.any() or second[train].all() or not second[train].any():
            chosen[held] = bool(train.any() and second[train].all())
        else:
            chosen[held] = fit_classifier(X[train], second[train], strength).probability(X[held]) > 0.5
    return chosen
