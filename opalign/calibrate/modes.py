"""Fitting the second frame mode's classifier (:mod:`opalign.inference.frame_modes`), and the
instance-grouped folds every cross-validated choice of the supervised stages uses."""

from __future__ import annotations

import numpy as np

from ..errors import BadInputError, ShapeError
from ..inference.frame_modes import ModeClassifier
from .config import CalibrationConfig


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


def fit_classifier(features: np.ndarray, second: np.ndarray,
                   strength: float = CalibrationConfig.classifier_strength) -> ModeClassifier:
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


def grouped_folds(num_scans: int, groups: np.ndarray | None = None, folds: int = CalibrationConfig.folds,
                  seed: int = 0
                  ) -> np.ndarray:
    """(S,) int64: each scan's fold, a seeded shuffle of the groups (S,) (one object instance's
    scans share a fold; without groups, of the scans), at most ``folds`` of them."""
    _, group = np.unique(np.arange(num_scans) if groups is None else np.asarray(groups), return_inverse=True)
    if group.shape != (num_scans,):
        raise ShapeError("groups", f"({num_scans},)", np.shape(groups))
    count = group.max() + 1
    return (np.random.default_rng(seed).permutation(count) % max(1, min(folds, count)))[group]


def cross_validated_modes(features: np.ndarray, second: np.ndarray, groups: np.ndarray | None = None,
                          folds: int = CalibrationConfig.folds, seed: int = 0,
                          strength: float = CalibrationConfig.classifier_strength) -> np.ndarray:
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
