"""The view prior: the cube's turns, the nearest training view, the turn it picks, its file form."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from opalign.errors import BadInputError, ShapeError
from opalign.inference.model_file import migrate
from opalign.eval.metrics import rotation_error_deg
from opalign.inference.frame_modes import ModeClassifier
from opalign.inference.turn_features import TURN_FEATURES
from opalign.inference.face_snap import TURNS
from opalign.inference.viewpoint import TURN_MARGIN_DEG, TURN_WINDOW_DEG, ViewPrior, block_of, nearest_view_deg


def _views(n, seed, yaw_deg=20.0, pitch=(10.0, 40.0)):
    """(n, 3, 3) object rotations of an upright object seen from its front: camera frame
    (OpenCV, y down) of a camera at azimuth within +-yaw_deg and elevation in ``pitch``."""
    rng = np.random.default_rng(seed)
    az = np.radians(rng.uniform(-yaw_deg, yaw_deg, n))
    el = np.radians(rng.uniform(*pitch, n))
    # Canonical y up -> camera -y; the object turns by -azimuth about its up, the camera looks down by el.
    flip = np.diag([1.0, -1.0, -1.0])
    return np.stack([Rotation.from_euler("x", -e).as_matrix() @ flip @ Rotation.from_euler("y", -a).as_matrix()
                     for a, e in zip(az, el)])


def test_the_turns_are_the_cube_group_with_the_identity_first():
    assert TURNS.shape == (24, 3, 3)
    np.testing.assert_allclose(TURNS[0], np.eye(3))
    np.testing.assert_allclose(np.einsum("kji,kjl->kil", TURNS, TURNS), np.broadcast_to(np.eye(3), (24, 3, 3)),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(TURNS), 1.0)
    # Signed permutation matrices, all distinct, closed under composition.
    assert np.allclose(np.abs(TURNS).sum(axis=1), 1.0) and np.allclose(np.abs(TURNS).sum(axis=2), 1.0)
    keys = {tuple(np.rint(g).astype(int).ravel()) for g in TURNS}
    assert len(keys) == 24
    for a in TURNS:
        for b in TURNS:
            assert tuple(np.rint(a @ b).astype(int).ravel()) in keys


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 40), st.integers(1, 5))
def test_nearest_view_matches_scipy(seed, k, n):
    R = Rotation.random(n, random_state=seed).as_matrix()
    views = Rotation.random(k, random_state=seed + 1).as_matrix()
    expected = np.array([np.degrees((Rotation.from_matrix(r).inv() * Rotation.from_matrix(views)).magnitude()).min()
                         for r in R])
    np.testing.assert_allclose(nearest_view_deg(R, views), expected, atol=1e-5)
    # One rotation alone, and a view equal to it (adversarial: the arccos at its edge).
    assert nearest_view_deg(views[0], views) == pytest.approx(0.0, abs=1e-5)


def test_nearest_view_refuses_shapes():
    with pytest.raises(ShapeError):
        nearest_view_deg(np.eye(3), np.zeros((0, 3, 3)))
    with pytest.raises(ShapeError):
        nearest_view_deg(np.eye(3)[:2], np.eye(3)[None])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(0, 23))
def test_a_frame_turned_by_any_cube_turn_is_turned_back(seed, k):
    views = _views(300, seed)
    prior = ViewPrior(views)
    # An object seen as the training views were, its predicted frame off by turn k (and a little noise).
    truth = _views(1, seed + 1)[0]
    noise = Rotation.from_rotvec(np.radians(3.0) * Rotation.random(random_state=seed).as_rotvec()
                                 / max(1e-9, np.linalg.norm(Rotation.random(random_state=seed).as_rotvec()))).as_matrix()
    predicted = noise @ truth @ TURNS[k].T
    turned = predicted @ prior.turn(predicted)
    assert np.degrees(Rotation.from_matrix(turned.T @ truth).magnitude()) < 3.5


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_the_network_frame_stays_unless_a_turn_is_closer_by_the_margin(seed):
    views = Rotation.random(50, random_state=seed).as_matrix()
    R = Rotation.random(random_state=seed + 7).as_matrix()
    G = ViewPrior(views).turn(R)
    distances = nearest_view_deg(R @ TURNS, views)
    if np.allclose(G, np.eye(3)):
        assert distances[1:].min() >= distances[0] - TURN_MARGIN_DEG - 1e-9
    else:
        chosen = int(np.argmin([np.abs(G - g).max() for g in TURNS]))
        assert distances[chosen] + TURN_MARGIN_DEG < distances[0] + 1e-9
        assert distances[chosen] == pytest.approx(distances[1:].min())


def test_view_prior_round_trips_and_refuses_what_is_not_rotations():
    prior = ViewPrior(_views(10, 0), template_weight=200.0)
    back = ViewPrior.from_dict(prior.to_dict())
    np.testing.assert_allclose(back.views, prior.views, atol=1e-6)
    assert back.template_weight == 200.0
    for bad in ({"views": []}, {"views": (2 * _views(3, 1)).tolist()}, {"views": [[1, 0], [0, 1]]},
                {"nothing": 1}, {"views": (-_views(2, 2)).tolist()},
                {"views": _views(2, 3).tolist(), "template_weight": -1}):
        with pytest.raises(BadInputError):
            ViewPrior.from_dict(bad)


def test_the_template_weighs_in_among_the_candidates_only():
    views = _views(300, 4, yaw_deg=75.0)
    truth = _views(1, 5, yaw_deg=10.0)[0]
    quarter = Rotation.from_rotvec([0.0, np.pi / 2, 0.0]).as_matrix()  # about the canonical up
    predicted = truth @ quarter.T
    turns, scores = ViewPrior(views).candidates(predicted)
    assert np.all(np.diff(scores) >= 0) and scores[-1] <= scores[0] + TURN_WINDOW_DEG
    # A quarter turn about the vertical of an object seen from the front stays plausible.
    assert len(turns) >= 2 and any(np.allclose(predicted @ g, truth, atol=1e-9) for g in turns)
    asked = []

    def costs(candidates):
        asked.append(len(candidates))
        # The template fits the true pose only.
        return [0.0 if np.allclose(predicted @ g, truth, atol=1e-9) else 0.5 for g in candidates]

    assert np.allclose(predicted @ ViewPrior(views, template_weight=1000.0).turn(predicted, costs), truth)
    assert asked == [len(turns)]
    # Weight 0: the nearest view alone, the costs never asked.
    ViewPrior(views).turn(predicted, costs)
    assert asked == [len(turns)]


def _classifier(weights):
    """A turn classifier whose score is the features' dot product with ``weights`` (TURN_FEATURES,)."""
    return ModeClassifier(np.zeros(TURN_FEATURES), np.ones(TURN_FEATURES), np.asarray(weights, dtype=float), 0.0)


def test_the_turn_classifier_chooses_among_the_candidates_and_round_trips():
    views = _views(300, 4, yaw_deg=75.0)
    truth = _views(1, 5, yaw_deg=10.0)[0]
    quarter = Rotation.from_rotvec([0.0, np.pi / 2, 0.0]).as_matrix()
    predicted = truth @ quarter.T
    turns, _ = ViewPrior(views).candidates(predicted)
    assert len(turns) >= 2
    right = [np.allclose(predicted @ g, truth, atol=1e-9) for g in turns]
    asked = []

    def costs(candidates):
        asked.append("costs")
        return np.full(len(candidates), 0.3)

    def features(candidates, scores, fit_costs):
        asked.append("features")
        assert len(scores) == len(candidates) and np.allclose(fit_costs, 0.3)
        # The first feature flags the true pose; the view score and the cost come last.
        f = np.zeros((len(candidates), TURN_FEATURES))
        f[:, 0] = [np.allclose(predicted @ g, truth, atol=1e-9) for g in candidates]
        f[:, -2], f[:, -1] = scores, fit_costs
        return f

    weights = np.zeros(TURN_FEATURES)
    weights[0] = 1.0
    prior = ViewPrior(views, classifier=_classifier(weights))
    assert np.allclose(predicted @ prior.turn(predicted, costs, features), truth)
    assert asked == ["costs", "features"]
    # The classifier reads the features as given: one that prefers what the first feature is not
    # picks a wrong turn.
    assert not np.allclose(predicted @ ViewPrior(views, classifier=_classifier(-weights)).turn(
        predicted, costs, features), truth)
    # Without features the prior falls back on its template weight (0: the nearest view).
    assert np.allclose(prior.turn(predicted), turns[0])
    assert right.count(True) == 1
    back = ViewPrior.from_dict(prior.to_dict())
    np.testing.assert_allclose(back.classifier.weights, weights)
    assert ViewPrior.from_dict(ViewPrior(views).to_dict()).classifier is None
    bad = prior.to_dict()
    bad["classifier"] = _classifier(weights).to_dict() | {"weights": [1.0, 2.0]}
    with pytest.raises(BadInputError):
        ViewPrior.from_dict(bad)
    with pytest.raises(BadInputError):
        ViewPrior.from_dict(prior.to_dict() | {"classifier": [1, 2]})


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(1, 5), min_size=1, max_size=4), st.data())
def test_block_of_finds_an_item_of_blocks_laid_end_to_end(counts, data):
    k = data.draw(st.integers(0, sum(counts) - 1))
    flat = [(f, j) for f, count in enumerate(counts) for j in range(count)]
    assert block_of(counts, k) == flat[k]


def test_the_turn_among_two_frames_is_the_classifiers_best_of_both():
    views = _views(300, 6, yaw_deg=75.0)
    truth = _views(1, 7, yaw_deg=10.0)[0]
    # The first frame is off by 30 degrees about the up axis, every one of its turns wrong; the
    # second is the truth turned a quarter.
    off = Rotation.from_rotvec([0.0, np.radians(30.0), 0.0]).as_matrix()
    quarter = Rotation.from_rotvec([0.0, np.pi / 2, 0.0]).as_matrix()
    roots = np.stack([truth @ off, truth @ quarter.T])
    asked = []

    def features_of(frame):
        def features(candidates, scores, fit_costs):
            asked.append((frame, len(candidates), None if fit_costs is None else len(fit_costs)))
            f = np.zeros((len(candidates), TURN_FEATURES))
            f[:, 0] = -rotation_error_deg(roots[frame] @ candidates, truth)
            return f
        return features

    weights = np.zeros(TURN_FEATURES)
    weights[0] = 1.0
    prior = ViewPrior(views, classifier=_classifier(weights), sides=2)
    frame, turn = prior.turn_among(roots, [lambda c: np.zeros(len(c)), None], [features_of(0), features_of(1)])
    assert frame == 1 and np.allclose(roots[1] @ turn, truth, atol=1e-9)
    counts = [len(prior.candidates(R)[0]) for R in roots]
    assert asked == [(0, counts[0], counts[0]), (1, counts[1], None)]
    # The frames' order does not matter.
    frame, turn = prior.turn_among(roots[::-1], [None, None], [features_of(1), features_of(0)])
    assert frame == 0 and np.allclose(roots[1] @ turn, truth, atol=1e-9)


def test_the_sides_round_trip_and_need_a_classifier():
    views = _views(20, 8)
    prior = ViewPrior(views, classifier=_classifier(np.ones(TURN_FEATURES)), sides=2)
    assert ViewPrior.from_dict(prior.to_dict()).sides == 2
    older = ViewPrior(views).to_dict()
    del older["sides"]
    assert ViewPrior.from_dict(migrate({"view_prior": older}, 1)["view_prior"]).sides == 1
    for bad in (prior.to_dict() | {"sides": 3}, ViewPrior(views).to_dict() | {"sides": 2}):
        with pytest.raises(BadInputError, match="sides"):
            ViewPrior.from_dict(bad)
