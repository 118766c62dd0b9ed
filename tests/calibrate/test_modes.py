"""The second frame mode's pieces: part geometry, the classifiers, the cross-validation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from opalign.errors import BadInputError, ShapeError
from opalign.inference.frame_modes import FEATURES_PER_PART, ModeClassifier, part_geometry
from opalign.calibrate.modes import cross_validated_modes, fit_classifier, fit_hidden_classifier


def test_part_geometry_reads_each_parts_canonical_coordinates():
    rng = np.random.default_rng(0)
    canonical = [rng.uniform(-1, 1, size=(30, 3)), rng.uniform(0, 2, size=(10, 3))]
    R = Rotation.random(2, random_state=1).as_matrix()
    t = rng.normal(size=(2, 3))
    points = np.concatenate([q @ R[p].T + t[p] for p, q in enumerate(canonical)])
    labels = np.repeat([0, 1], [30, 10])
    got = part_geometry(points, labels, R, t).reshape(2, FEATURES_PER_PART)
    for p, q in enumerate(canonical):
        np.testing.assert_allclose(got[p, 0:3], np.quantile(q, 0.05, axis=0), atol=1e-12)
        np.testing.assert_allclose(got[p, 3:6], np.quantile(q, 0.95, axis=0), atol=1e-12)
        np.testing.assert_allclose(got[p, 6:9], q.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(got[:, 9], [0.75, 0.25])


def test_part_geometry_of_a_part_without_points_is_zero_and_shapes_are_checked():
    points = np.random.default_rng(1).normal(size=(5, 3))
    got = part_geometry(points, np.zeros(5, dtype=int), np.stack([np.eye(3)] * 3), np.zeros((3, 3)))
    assert got.shape == (3 * FEATURES_PER_PART,)
    assert not got[FEATURES_PER_PART:].any()
    with pytest.raises(ShapeError):
        part_geometry(points, np.zeros(4, dtype=int), np.eye(3)[None], np.zeros((1, 3)))
    with pytest.raises(ShapeError):
        part_geometry(points, np.zeros(5, dtype=int), np.eye(3)[None], np.zeros((2, 3)))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(3, 60), parts=st.integers(1, 3))
def test_part_geometry_is_invariant_to_one_rigid_motion_of_points_and_poses(seed, n, parts):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(n, 3))
    labels = rng.integers(0, parts, size=n)
    R = Rotation.random(parts, random_state=seed).as_matrix()
    t = rng.normal(size=(parts, 3))
    G = Rotation.random(random_state=seed + 1).as_matrix()
    g = rng.normal(size=3) * 3
    moved = part_geometry(points @ G.T + g, labels, G @ R, t @ G.T + g)
    np.testing.assert_allclose(moved, part_geometry(points, labels, R, t), atol=1e-9)


def test_classifier_probability_is_sklearns():
    from sklearn.linear_model import LogisticRegression

    rng = np.random.default_rng(2)
    X = rng.normal(size=(80, 4)) * [1.0, 10.0, 0.1, 1.0] + [0.0, 5.0, -2.0, 0.0]
    y = X[:, 0] + 0.2 * X[:, 1] + rng.normal(scale=0.5, size=80) > 1.0
    clf = fit_classifier(X, y, strength=0.5)
    Z = (X - X.mean(axis=0)) / X.std(axis=0)
    reference = LogisticRegression(C=0.5, max_iter=5000).fit(Z, y)
    np.testing.assert_allclose(clf.probability(X), reference.predict_proba(Z)[:, 1], atol=1e-8)
    # Far from the boundary the logistic saturates without overflow.
    assert clf.probability(X[0] + 1e6 * np.sign(clf.weights)) == pytest.approx(1.0)


def test_classifier_round_trips_and_refuses_bad_objects():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(20, 3))
    clf = fit_classifier(X, X[:, 0] > 0)
    back = ModeClassifier.from_dict(clf.to_dict(), 3)
    np.testing.assert_array_equal(back.probability(X), clf.probability(X))
    with pytest.raises(BadInputError, match="2 finite features"):
        ModeClassifier.from_dict(clf.to_dict(), 2)
    bad = clf.to_dict() | {"scale": [1.0, 0.0, 1.0]}
    with pytest.raises(BadInputError):
        ModeClassifier.from_dict(bad, 3)
    with pytest.raises(BadInputError, match="both modes"):
        fit_classifier(X, np.ones(20, dtype=bool))


def test_the_hidden_layer_classifier_computes_what_scikit_learn_fitted():
    from sklearn.neural_network import MLPClassifier

    rng = np.random.default_rng(5)
    X = rng.normal(size=(120, 4)) * [1.0, 10.0, 0.1, 1.0] + [0.0, 5.0, -2.0, 0.0]
    y = X[:, 0] * (X[:, 1] - 5.0) > 0
    clf = fit_hidden_classifier(X, y, hidden=8, penalty=0.1, seed=3)
    Z = (X - X.mean(axis=0)) / X.std(axis=0)
    reference = MLPClassifier((8,), alpha=0.1, max_iter=2000, random_state=3).fit(Z, y)
    np.testing.assert_allclose(clf.probability(X), reference.predict_proba(Z)[:, 1], atol=1e-10)
    assert clf.hidden[0].shape == (4, 8) and clf.weights.shape == (8,)
    # Seeded: the same data give the same classifier.
    np.testing.assert_array_equal(fit_hidden_classifier(X, y, 8, 0.1, seed=3).probability(X), clf.probability(X))


def test_the_hidden_layer_tells_what_no_single_direction_does():
    # The sign of a product: a line through the features separates it no better than chance.
    rng = np.random.default_rng(6)
    X = rng.uniform(-1, 1, size=(400, 2))
    y = X[:, 0] * X[:, 1] > 0
    held = rng.uniform(-1, 1, size=(400, 2))
    truth = held[:, 0] * held[:, 1] > 0
    linear = np.mean((fit_classifier(X, y).probability(held) > 0.5) == truth)
    hidden = np.mean((fit_hidden_classifier(X, y, 16, 0.01).probability(held) > 0.5) == truth)
    assert linear < 0.7 and hidden > 0.9


def test_a_hidden_layer_round_trips_and_its_shapes_are_checked():
    rng = np.random.default_rng(7)
    X = rng.normal(size=(40, 3))
    clf = fit_hidden_classifier(X, X[:, 0] * X[:, 1] > 0, hidden=5, penalty=0.1)
    obj = clf.to_dict()
    back = ModeClassifier.from_dict(obj, 3)
    np.testing.assert_array_equal(back.probability(X), clf.probability(X))
    for key, value in (("hidden_weights", np.zeros((3, 4)).tolist()), ("hidden_bias", [0.0] * 4),
                       ("weights", [0.0] * 3), ("hidden_bias", [0.0, np.nan, 0.0, 0.0, 0.0])):
        with pytest.raises(BadInputError, match="3 finite features"):
            ModeClassifier.from_dict(obj | {key: value}, 3)
    with pytest.raises(BadInputError, match="not a mode classifier"):
        ModeClassifier.from_dict({k: v for k, v in obj.items() if k != "hidden_bias"}, 3)
    with pytest.raises(BadInputError, match="both modes"):
        fit_hidden_classifier(X, np.zeros(40, dtype=bool), 5, 0.1)


def test_a_constant_feature_does_not_break_the_fit():
    X = np.column_stack([np.linspace(-1, 1, 30), np.full(30, 4.0)])
    clf = fit_classifier(X, X[:, 0] > 0)
    assert np.all(np.isfinite(clf.probability(X)))
    assert (clf.probability(X) > 0.5).tolist() == (X[:, 0] > 0).tolist()


def _errors_of(chosen: np.ndarray, errors: np.ndarray) -> np.ndarray:
    return np.where(chosen, errors[:, 1], errors[:, 0])


def test_cross_validation_chooses_the_better_mode_where_features_tell_it():
    rng = np.random.default_rng(4)
    second = rng.random(100) < 0.4
    X = np.column_stack([np.where(second, 1.0, -1.0) + rng.normal(scale=0.2, size=100), rng.normal(size=100)])
    errors = np.where(second[:, None], [[170.0, 5.0]], [[5.0, 170.0]]) + rng.random((100, 2))
    chosen = cross_validated_modes(X, second)
    np.testing.assert_array_equal(chosen, second)
    np.testing.assert_array_equal(_errors_of(chosen, errors), errors.min(axis=1))
    # Features that say nothing give no such gain.
    noise = rng.normal(size=(100, 2))
    assert _errors_of(cross_validated_modes(noise, second), errors).mean() > errors.min(axis=1).mean() + 20


def test_cross_validation_with_one_mode_in_training_keeps_that_mode():
    assert not cross_validated_modes(np.zeros((10, 1)), np.zeros(10, dtype=bool)).any()
    assert cross_validated_modes(np.zeros((10, 1)), np.ones(10, dtype=bool)).all()
    with pytest.raises(ShapeError):
        cross_validated_modes(np.zeros((10, 1)), np.zeros(9, dtype=bool))


def test_cross_validation_keeps_an_instances_scans_in_one_fold():
    # Each instance's mode is its own (say, which side its door hangs on), and only an identity
    # feature tells it: scan folds see every instance in training and look perfect, instance
    # folds meet new instances and cannot do better than the majority mode.
    rng = np.random.default_rng(5)
    instance = np.repeat(np.arange(20), 5)
    second_instance = rng.permutation(20) < 8
    second = second_instance[instance]
    X = np.eye(20)[instance] + rng.normal(scale=0.01, size=(100, 20))
    errors = np.where(second[:, None], [[170.0, 5.0]], [[5.0, 170.0]])
    by_scan = _errors_of(cross_validated_modes(X, second, strength=100.0), errors)
    by_instance = _errors_of(cross_validated_modes(X, second, groups=instance, strength=100.0), errors)
    assert by_scan.mean() < 10.0
    assert by_instance.mean() > 50.0
    with pytest.raises(ShapeError):
        cross_validated_modes(X, second, groups=instance[:50])
