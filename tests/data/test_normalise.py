"""The network-frame normalisation, seeded sampling and label propagation, against direct
numpy / scipy references on random and adversarial inputs."""

from __future__ import annotations

import itertools
import re
import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.distance import cdist
from scipy.spatial.transform import Rotation

from opalign.data import normalise
from opalign.data.normalise import Normalisation, propagate_labels, sample_indices
from opalign.errors import BadInputError, ShapeError

SETTINGS = settings(max_examples=40, deadline=None)

coordinates = st.floats(-50.0, 50.0, allow_nan=False, width=64)
clouds = (
    st.integers(2, 40)
    .flatmap(lambda n: arrays(np.float64, (n, 3), elements=coordinates))
    .filter(lambda points: np.linalg.norm(points - points.mean(axis=0), axis=1).mean() > 1e-3)
)
seeds = st.integers(0, 2**32 - 1)


def random_rotations(seed: int, count: int = 1) -> np.ndarray:
    return Rotation.random(count, rng=np.random.default_rng(seed)).as_matrix()


# ----------------------------------------------------------------------------- Normalisation


@SETTINGS
@given(clouds)
def test_from_points_centres_and_scales_to_mean_radius_half(points):
    norm = Normalisation.from_points(points)
    points_norm = norm.to_norm(points)
    np.testing.assert_allclose(points_norm.mean(axis=0), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(points_norm, axis=1).mean(), 0.5, rtol=1e-9)
    np.testing.assert_allclose(norm.center, points.mean(axis=0))
    expected_scale = np.linalg.norm(points - points.mean(axis=0), axis=1).mean() / 0.5
    assert norm.scale == pytest.approx(expected_scale, rel=1e-12)


@SETTINGS
@given(clouds, st.floats(0.01, 100.0), seeds)
def test_from_points_follows_similarity_transforms(points, factor, seed):
    rng = np.random.default_rng(seed)
    R, t = random_rotations(seed)[0], rng.normal(size=3) * 10
    norm = Normalisation.from_points(points)
    moved = Normalisation.from_points(factor * points @ R.T + t)
    np.testing.assert_allclose(moved.center, factor * R @ norm.center + t, atol=1e-7 * factor)
    assert moved.scale == pytest.approx(factor * norm.scale, rel=1e-9)
    # the network-frame cloud only turns with the rotation: scale and position are gone
    np.testing.assert_allclose(
        moved.to_norm(factor * points @ R.T + t), norm.to_norm(points) @ R.T, atol=1e-8
    )


@SETTINGS
@given(clouds, arrays(np.float64, (5, 3), elements=coordinates))
def test_points_round_trip(points, others):
    norm = Normalisation.from_points(points)
    np.testing.assert_allclose(norm.points_from_norm(norm.to_norm(others)), others, atol=1e-9)
    np.testing.assert_allclose(norm.to_norm(norm.points_from_norm(others)), others, atol=1e-9)
    batched = others.reshape(5, 1, 3)  # leading batch dimensions broadcast
    np.testing.assert_allclose(norm.to_norm(batched)[:, 0], norm.to_norm(others))


@SETTINGS
@given(clouds, seeds)
def test_pose_from_norm_maps_the_posed_points(points, seed):
    """x_n = R q_n + t_n in the network frame is x = R q + t in the scan frame, q = s q_n."""
    rng = np.random.default_rng(seed)
    norm = Normalisation.from_points(points)
    R_norm, t_norm = random_rotations(seed, 3), rng.normal(size=(3, 3))  # three parts
    q_norm = rng.normal(size=(3, 20, 3))
    x_norm = np.einsum("pij,pnj->pni", R_norm, q_norm) + t_norm[:, None]
    R, t = norm.pose_from_norm(R_norm, t_norm)
    q = norm.scale * q_norm
    x = np.einsum("pij,pnj->pni", R, q) + t[:, None]
    np.testing.assert_allclose(x, norm.points_from_norm(x_norm), atol=1e-8)
    np.testing.assert_array_equal(R, R_norm)
    R_back, t_back = norm.pose_to_norm(R, t)
    np.testing.assert_array_equal(R_back, R_norm)
    np.testing.assert_allclose(t_back, t_norm, atol=1e-9)


@SETTINGS
@given(clouds, arrays(np.float64, (2, 3), elements=coordinates), st.floats(-3.0, 3.0))
def test_pivot_and_state_round_trip(points, pivots, state):
    norm = Normalisation.from_points(points)
    np.testing.assert_allclose(norm.pivot_from_norm(pivots), norm.points_from_norm(pivots))
    np.testing.assert_allclose(norm.pivot_to_norm(norm.pivot_from_norm(pivots)), pivots, atol=1e-9)
    assert norm.state_from_norm(state, "revolute") == state
    assert norm.state_from_norm(state, "prismatic") == pytest.approx(state * norm.scale)
    for joint_type in ("revolute", "prismatic"):
        back = norm.state_to_norm(norm.state_from_norm(state, joint_type), joint_type)
        assert back == pytest.approx(state, abs=1e-12)


def test_prismatic_state_is_the_distance_the_part_moves():
    """A part slid by state_n along a unit direction in the network frame moves state metres."""
    rng = np.random.default_rng(0)
    norm = Normalisation.from_points(rng.normal(size=(100, 3)) * 0.3 + [0, 0, 1])
    direction, state_norm = np.array([0.0, 0.6, 0.8]), 0.37
    part_norm = rng.normal(size=(10, 3))
    slid = norm.points_from_norm(part_norm + state_norm * direction)
    distances = np.linalg.norm(slid - norm.points_from_norm(part_norm), axis=1)
    np.testing.assert_allclose(distances, norm.state_from_norm(state_norm, "prismatic"))


def test_state_arrays_and_unknown_joint_type():
    norm = Normalisation(np.zeros(3), 2.0)
    np.testing.assert_allclose(norm.state_from_norm(np.array([0.1, 0.2]), "prismatic"), [0.2, 0.4])
    with pytest.raises(BadInputError, match="unknown joint type 'hinge'"):
        norm.state_from_norm(0.1, "hinge")


@pytest.mark.parametrize(
    "points, error, phrase",
    [
        (np.tile([1.0, 2.0, 3.0], (10, 1)), BadInputError, "mean distance to their centre is 0"),
        (np.zeros((0, 3)), ShapeError, "(N, 3) with N >= 1"),
        (np.zeros((4, 2)), ShapeError, "(..., 3)"),
        (np.array([[np.nan, 0, 0], [1, 1, 1]]), BadInputError, "nan"),
    ],
)
def test_from_points_refuses_degenerate_input(points, error, phrase):
    with pytest.raises(error, match=re.escape(phrase)):
        Normalisation.from_points(points)


def test_normalisation_is_immutable_and_checked():
    norm = Normalisation([1, 2, 3], 2)
    assert norm.center.dtype == np.float64 and isinstance(norm.scale, float)
    with pytest.raises(ValueError):
        norm.center[0] = 5.0
    with pytest.raises(AttributeError):
        norm.scale = 3.0
    for scale in (0.0, -1.0, np.inf):
        with pytest.raises(BadInputError):
            Normalisation(np.zeros(3), scale)


def test_from_points_in_chunks_matches_one_pass(monkeypatch):
    points = np.random.default_rng(0).normal(size=(1001, 3)) + 5
    whole = Normalisation.from_points(points)
    monkeypatch.setattr(normalise, "_CHUNK", 10)
    chunked = Normalisation.from_points(points)
    np.testing.assert_allclose(chunked.center, whole.center, rtol=1e-12)
    assert chunked.scale == pytest.approx(whole.scale, rel=1e-12)


# ----------------------------------------------------------------------------- sample_indices


@SETTINGS
@given(st.integers(1, 3000), st.integers(0, 3000), seeds)
def test_sample_indices_shape_range_and_determinism(n_points, n, seed):
    indices = sample_indices(n_points, n, seed)
    assert indices.shape == (n,) and indices.dtype == np.int64
    np.testing.assert_array_equal(indices, sample_indices(n_points, n, seed))
    if n:
        assert indices.min() >= 0 and indices.max() < n_points
    if n_points >= n:
        assert np.all(np.diff(indices) > 0)  # distinct, in input order
    else:
        np.testing.assert_array_equal(indices[:n_points], np.arange(n_points))  # all kept


def test_sample_indices_all_when_n_equals_n_points():
    np.testing.assert_array_equal(sample_indices(50, 50, 7), np.arange(50))


def test_sample_indices_seed_matters():
    assert not np.array_equal(sample_indices(10_000, 1024, 0), sample_indices(10_000, 1024, 1))
    extras = [sample_indices(10, 1000, seed)[10:] for seed in (0, 1)]
    assert not np.array_equal(*extras)
    assert set(np.unique(extras[0])) == set(range(10))


@pytest.mark.parametrize("chunk", [2, 3, 1 << 18], ids=["chunk2", "chunk3", "default"])
def test_sample_indices_is_uniform_over_subsets(monkeypatch, chunk):
    """Every 2-subset of 6 points comes up equally often, whatever the chunking."""
    monkeypatch.setattr(normalise, "_CHUNK", chunk)
    trials = 6000
    counts = {pair: 0 for pair in itertools.combinations(range(6), 2)}
    for seed in range(trials):
        counts[tuple(sample_indices(6, 2, seed).tolist())] += 1
    expected = trials / len(counts)  # 400, standard deviation ~19.3
    assert all(abs(c - expected) < 6 * 19.3 for c in counts.values()), counts


def test_sample_indices_uniform_across_many_chunks(monkeypatch):
    monkeypatch.setattr(normalise, "_CHUNK", 64)
    hits = np.zeros(1000)
    for seed in range(300):
        hits[sample_indices(1000, 250, seed)] += 1
    # each index is kept with probability 1/4: 75 times in 300, standard deviation 7.5
    assert np.abs(hits - 75).max() < 6 * 7.5
    starts = np.arange(0, 1000, 64)
    per_chunk = np.add.reduceat(hits, starts) / np.diff(np.r_[starts, 1000])
    np.testing.assert_allclose(per_chunk, 75, atol=6)


def test_sample_indices_bounded_memory_on_huge_populations():
    tracemalloc.start()
    try:
        indices = sample_indices(200_000_000, 1000, 0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 20e6  # an arange of the population would be 1.6 GB
    assert indices.shape == (1000,) and np.all(np.diff(indices) > 0) and indices[-1] < 200_000_000


@pytest.mark.parametrize(
    "n_points, n, phrase",
    [
        (0, 5, "from an empty cloud"),
        (-1, 5, "cannot sample"),
        (5, -1, "cannot sample"),
        (10**10, 5, "at most"),
    ],
)
def test_sample_indices_refuses_impossible_requests(n_points, n, phrase):
    with pytest.raises(BadInputError, match=phrase):
        sample_indices(n_points, n)


def test_sample_indices_of_nothing():
    assert sample_indices(0, 0).shape == (0,)
    assert sample_indices(10, 0).shape == (0,)


# ----------------------------------------------------------------------------- propagate_labels


def brute_force_labels(points_sampled, labels_sampled, points_all):
    return labels_sampled[np.argmin(cdist(points_all, points_sampled), axis=1)]


@SETTINGS
@given(seeds, st.integers(1, 60), st.integers(0, 300))
def test_propagate_labels_matches_brute_force(seed, num_sampled, num_all):
    rng = np.random.default_rng(seed)
    points_sampled = rng.normal(size=(num_sampled, 3))
    labels_sampled = rng.integers(-1, 3, size=num_sampled)
    points_all = rng.normal(size=(num_all, 3)) * 1.5
    labels = propagate_labels(points_sampled, labels_sampled, points_all)
    assert labels.shape == (num_all,) and labels.dtype == np.int64
    expected = brute_force_labels(points_sampled, labels_sampled, points_all)
    np.testing.assert_array_equal(labels, expected)


def test_propagate_labels_gives_sampled_points_their_own_label(monkeypatch):
    rng = np.random.default_rng(0)
    points_all = rng.normal(size=(5000, 3)).astype(np.float32)
    chosen = sample_indices(5000, 1024, 0)
    labels_sampled = rng.integers(0, 3, size=1024).astype(np.int32)
    monkeypatch.setattr(normalise, "_CHUNK", 333)  # several chunks, a ragged last one
    labels = propagate_labels(points_all[chosen], labels_sampled, points_all)
    np.testing.assert_array_equal(labels[chosen], labels_sampled)
    expected = brute_force_labels(points_all[chosen], labels_sampled, points_all)
    np.testing.assert_array_equal(labels, expected)


@SETTINGS
@given(seeds, st.integers(1, 400), st.integers(1, 500))
def test_propagate_labels_given_the_sampled_rows_queries_only_the_others(seed, num_all, num_sampled):
    # As many samples as points or more (every point sampled, some twice), or fewer: the same
    # labels as the nearest-point rule, in chunks too.
    rng = np.random.default_rng(seed)
    points_all = rng.normal(size=(num_all, 3))
    chosen = sample_indices(num_all, num_sampled, seed)
    labels_all = rng.integers(0, 3, size=num_all)
    labels = propagate_labels(points_all[chosen], labels_all[chosen], points_all, chosen)
    np.testing.assert_array_equal(labels, brute_force_labels(points_all[chosen], labels_all[chosen], points_all))
    np.testing.assert_array_equal(labels, propagate_labels(points_all[chosen], labels_all[chosen], points_all))
    with pytest.raises(ShapeError, match="rows"):
        propagate_labels(points_all[chosen], labels_all[chosen], points_all, chosen + num_all)
    bad = points_all.copy()
    bad[0, 0] = np.nan
    with pytest.raises(BadInputError, match="NaN"):
        propagate_labels(points_all[chosen], labels_all[chosen], bad, chosen)


def test_propagate_labels_with_duplicated_samples():
    """Sampling with replacement repeats points (with the same label): still well defined."""
    rng = np.random.default_rng(1)
    points_all = rng.normal(size=(30, 3))
    chosen = sample_indices(30, 100, 0)
    labels_all = rng.integers(0, 2, size=30)
    labels = propagate_labels(points_all[chosen], labels_all[chosen], points_all)
    np.testing.assert_array_equal(labels, labels_all)


def test_propagate_labels_on_a_million_points_in_bounded_memory():
    rng = np.random.default_rng(0)
    points_sampled = rng.normal(size=(1024, 3))
    labels_sampled = rng.integers(0, 3, size=1024)
    points_all = rng.normal(size=(1_000_000, 3))
    tracemalloc.start()
    try:
        labels = propagate_labels(points_sampled, labels_sampled, points_all)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # the output is 8 MB; an unchunked query would add 16 MB of distances and indices
    assert peak < 8e6 + 12e6
    check = rng.choice(1_000_000, 2000, replace=False)
    expected = brute_force_labels(points_sampled, labels_sampled, points_all[check])
    np.testing.assert_array_equal(labels[check], expected)


@pytest.mark.parametrize(
    "args, phrase",
    [
        ((np.zeros((0, 3)), np.zeros(0, int), np.zeros((4, 3))), "points_sampled must have shape"),
        ((np.zeros((4, 2)), np.zeros(4, int), np.zeros((4, 3))), "points_sampled must have shape"),
        ((np.eye(3), np.zeros(2, int), np.zeros((4, 3))), "labels_sampled must have shape (3,)"),
        ((np.eye(3), np.zeros(3), np.zeros((4, 3))), "labels_sampled must be integers"),
        ((np.eye(3), np.zeros(3, int), np.zeros((4, 2))), "points_all must have shape (N, 3)"),
        ((np.eye(3), np.zeros(3, int), np.full((4, 3), np.nan)), "points_all has NaN"),
        ((np.full((3, 3), np.inf), np.zeros(3, int), np.zeros((4, 3))), "points_sampled has NaN"),
    ],
)
def test_propagate_labels_refuses_bad_arrays(args, phrase):
    with pytest.raises(BadInputError) as info:
        propagate_labels(*args)
    assert phrase in str(info.value)
