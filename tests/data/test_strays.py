"""The stray-return filter of the network's sample, against a brute-force numpy reference."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import cdist

from opalign.data.noise import add_stray_returns
from opalign.data.normalise import sample_indices
from opalign.data.strays import FACTOR, NEIGHBOURS, sample_without_strays, stray_scores

SETTINGS = settings(max_examples=30, deadline=None)
seeds = st.integers(0, 2**32 - 1)


def surface(n: int, seed: int) -> np.ndarray:
    """(n, 3): points on a 30 x 20 cm box's three faces a camera sees, jittered by 1 mm."""
    rng = np.random.default_rng(seed)
    u, v = rng.uniform(0.0, 1.0, (2, n))
    face = rng.integers(0, 3, n)
    size = np.array([0.3, 0.2, 0.2])
    points = np.zeros((n, 3))
    for f in range(3):
        at = face == f
        axes = [a for a in range(3) if a != f]
        points[at, axes[0]] = u[at] * size[axes[0]]
        points[at, axes[1]] = v[at] * size[axes[1]]
    return points + rng.normal(0.0, 0.001, points.shape) + [0.0, 0.0, 1.2]


@SETTINGS
@given(st.integers(NEIGHBOURS + 1, 80), seeds)
def test_scores_are_the_mean_distance_to_the_nearest_others(n, seed):
    points = np.random.default_rng(seed).normal(size=(n, 3))
    distances = np.sort(cdist(points, points), axis=1)[:, 1:NEIGHBOURS + 1]
    np.testing.assert_allclose(stray_scores(points), distances.mean(axis=1), rtol=1e-9, atol=1e-12)


@SETTINGS
@given(st.integers(20, 300), seeds, st.floats(0.0, 0.1))
def test_the_plain_sample_keeps_its_surface_points_and_loses_its_strays_where_it_can(n, seed, share):
    cloud = add_stray_returns(surface(3 * n, seed), np.random.default_rng(seed), share, 0.3)
    rows = sample_without_strays(cloud, n, seed)
    assert rows.dtype == np.int64 and rows.shape == (n,)
    assert np.all(np.diff(rows) > 0)
    plain = sample_indices(len(cloud), n, seed)
    scores = stray_scores(cloud[plain])
    bound = FACTOR * np.median(scores)
    assert np.isin(plain[scores <= bound], rows).all()
    added = np.setdiff1d(rows, plain)
    # What replaces a stray lies as near the sample's surface points as a surface point may.
    near = np.sort(cdist(cloud[added], cloud[plain]), axis=1)[:, :NEIGHBOURS].mean(axis=1)
    assert np.all(near <= bound * (1 + 1e-12))
    strays = plain[scores > bound]
    kept = np.isin(strays, rows)
    if kept.any():  # too few points passed: the strays kept are the least outlying ones
        ranked = np.sort(scores[scores > bound])
        assert np.sort(scores[scores > bound][kept]).tolist() == ranked[:kept.sum()].tolist()


@SETTINGS
@given(st.integers(200, 600), seeds)
def test_far_stray_returns_never_reach_the_network(n, seed):
    clean = surface(4 * n, seed)
    rng = np.random.default_rng(seed)
    far = rng.choice(len(clean), size=len(clean) // 25, replace=False)
    cloud = clean.copy()
    # Away from the box's faces (they hold the points with a zero coordinate): a metre or more off,
    # and metres apart, as stray returns of a sensor lie (not in a clump that is a surface too).
    offsets = -np.abs(rng.normal(size=(len(far), 3)))
    cloud[far] += offsets / np.linalg.norm(offsets, axis=1, keepdims=True) * rng.uniform(1.0, 3.0, (len(far), 1))
    rows = sample_without_strays(cloud, n, seed)
    assert not np.isin(rows, far).any()


def test_a_clean_surface_keeps_the_plain_sample():
    cloud = surface(5000, 3)
    for seed in (7, 8):
        plain = sample_indices(len(cloud), 1024, seed)
        scores = stray_scores(cloud[plain])
        assert scores.max() < FACTOR * np.median(scores)
        np.testing.assert_array_equal(sample_without_strays(cloud, 1024, seed), plain)


@SETTINGS
@given(st.integers(1, 40), seeds)
def test_a_cloud_no_larger_than_the_sample_is_sampled_plainly(num_points, seed):
    cloud = np.random.default_rng(seed).normal(size=(num_points, 3))
    cloud[0] += 100.0  # a stray that the filter would drop from a larger cloud
    for n in range(max(num_points, NEIGHBOURS), num_points + 5):
        np.testing.assert_array_equal(sample_without_strays(cloud, n, seed), sample_indices(num_points, n, seed))
