"""The turn classifier's features: against a slow reference, invariant to a rigid motion and to
size, and enough for a logistic regression to tell a box's front from its side."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from opalign.errors import ShapeError
from opalign.inference.face_snap import FLATNESS_MAX, normal_rows, surface_normals
from opalign.calibrate.modes import fit_hidden_classifier
from opalign.calibrate.config import CalibrationConfig
from opalign.inference.turn_features import FACE_COS, HISTOGRAM_BINS, TURN_FEATURES, turn_features

QUARTER = Rotation.from_rotvec([0.0, np.pi / 2, 0.0]).as_matrix()  # about the canonical up (+y)


def _cabinet(seed, n=1024):
    """(n, 3) points of a cabinet seen from its front right, canonical frame: the front (+z)
    and right (+x) faces and the top, with a drawer standing out of the front."""
    rng = np.random.default_rng(seed)
    half = np.array([rng.uniform(0.2, 0.3), rng.uniform(0.25, 0.4), rng.uniform(0.2, 0.3)])
    out = rng.uniform(0.08, 0.15)
    points = []
    for i in range(n):
        kind = i % 5
        if kind < 2:  # the right side
            points.append([half[0], rng.uniform(-half[1], half[1]), rng.uniform(-half[2], half[2])])
        elif kind == 2:  # the top
            points.append([rng.uniform(-half[0], half[0]), half[1], rng.uniform(-half[2], half[2])])
        elif kind == 3:  # the front, below the drawer
            points.append([rng.uniform(-half[0], half[0]), rng.uniform(-half[1], 0.0), half[2]])
        else:  # the drawer's front, standing out
            points.append([rng.uniform(-0.8, 0.8) * half[0], rng.uniform(0.05, 0.9) * half[1], half[2] + out])
    return np.array(points) + rng.normal(0.0, 0.002, (n, 3))


def _reference(points, normals, flatness, R, t, view_deg, cost):
    q = np.array([R.T @ (p - t) for p in points])
    scale = np.percentile(np.abs(q), 98)
    hist, _ = np.histogramdd(np.clip(q / scale, -1 + 1e-12, 1 - 1e-12), bins=HISTOGRAM_BINS, range=[(-1, 1)] * 3)
    faces = []
    rows = normal_rows(len(points), len(normals))
    for axis in range(3):
        for positive in (True, False):
            chosen = [j for j, r in enumerate(rows)
                      if abs(normals[j] @ R[:, axis]) >= FACE_COS and (q[r, axis] > 0) == positive]
            if chosen:
                faces += [len(chosen) / len(rows), np.mean([flatness[j] <= FLATNESS_MAX for j in chosen]),
                          np.mean([flatness[j] for j in chosen])]
            else:
                faces += [0.0, 0.0, 0.0]
    return np.concatenate([hist.ravel() / len(points), faces, [view_deg, cost]])


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_features_match_a_slow_reference(seed):
    points = _cabinet(seed, 600)
    R, t = Rotation.random(random_state=seed).as_matrix(), np.random.default_rng(seed).normal(size=3)
    x = points @ R.T + t
    normals, flatness = surface_normals(x)
    got = turn_features(x, normals, flatness, R, t, 12.5, 0.25)
    assert got.shape == (TURN_FEATURES,)
    np.testing.assert_allclose(got, _reference(x, normals, flatness, R, t, 12.5, 0.25), atol=1e-12)
    assert got[:HISTOGRAM_BINS ** 3].sum() == pytest.approx(1.0)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.2, 5.0))
def test_features_do_not_change_with_a_rigid_motion_or_the_size(seed, size):
    points = _cabinet(seed)
    R = Rotation.random(random_state=seed).as_matrix()
    base = turn_features(points, *surface_normals(points), np.eye(3), np.zeros(3), 3.0, 0.1)
    t = np.random.default_rng(seed).normal(size=3)
    moved = size * points @ R.T + t
    # The pose moves with the points: canonical -> scan is x = R (size q) + t.
    got = turn_features(moved, *surface_normals(moved), R, t, 3.0, 0.1)
    # A point on a bin's edge may fall either side after rounding; a few points in 1024 at most.
    hist = HISTOGRAM_BINS ** 3
    assert np.abs(got[:hist] - base[:hist]).sum() <= 4 / len(points)
    np.testing.assert_allclose(got[hist:], base[hist:], atol=0.02)


def test_features_refuse_shapes():
    points = _cabinet(0, 300)
    normals, flatness = surface_normals(points)
    with pytest.raises(ShapeError):
        turn_features(points[:, :2], normals, flatness, np.eye(3), np.zeros(3), 0.0, 0.0)
    with pytest.raises(ShapeError):
        turn_features(points, normals[:-1], flatness, np.eye(3), np.zeros(3), 0.0, 0.0)
    with pytest.raises(ShapeError):
        turn_features(points, normals, flatness[:-1], np.eye(3), np.zeros(3), 0.0, 0.0)


def test_the_turn_classifier_on_the_features_tells_the_front_from_the_side():
    # Each cabinet's pose, and that pose turned a quarter about the up axis: the front (drawer
    # standing out) then lies where the side should. Neither the view nor a cost tells them.
    def candidates(seed):
        points = _cabinet(seed)
        R, t = Rotation.from_euler("y", np.random.default_rng(seed).uniform(-0.5, 0.5)).as_matrix(), np.zeros(3)
        x = points @ R.T + t
        normals, flatness = surface_normals(x)
        return np.stack([turn_features(x, normals, flatness, R @ G, t, 10.0, 0.05) for G in (np.eye(3), QUARTER)])

    train = [candidates(seed) for seed in range(30)]
    calibration = CalibrationConfig()
    classifier = fit_hidden_classifier(np.concatenate(train), np.tile([True, False], len(train)), calibration.turn_hidden,
                                       calibration.turn_penalty)
    picked = [int(np.argmax(classifier.probability(candidates(seed)))) for seed in range(100, 140)]
    assert np.mean(np.array(picked) == 0) >= 0.95
