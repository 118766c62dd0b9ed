"""The stray-return filter of the network's sample, against a brute-force numpy reference."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import cdist

from opalign.data.noise import add_stray_returns
from opalign.data.normalise import sample_indices
from opalign.data.strays import FACTOR, NEIGHBOURS, REFERENCE, sample_without_strays, stray_scores

SETTINGS = settings(max_examples=20, deadline=None)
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


def brute_scores(points, reference, own=False):
    """The mean distance to the NEIGHBOURS nearest reference points, by a full distance matrix."""
    distances = np.sort(cdist(points, reference), axis=1)
    return distances[:, int(own):NEIGHBOURS + int(own)].mean(axis=1)


@SETTINGS
@given(st.integers(1, 60), st.integers(NEIGHBOURS + 1, 80), seeds)
def test_scores_are_the_mean_distance_to_the_nearest_reference_points(n, m, seed):
    rng = np.random.default_rng(seed)
    points, reference = rng.normal(size=(n, 3)), rng.normal(size=(m, 3))
    np.testing.assert_allclose(stray_scores(points, reference), brute_scores(points, reference), rtol=1e-9)
    np.testing.assert_allclose(stray_scores(reference[:n], reference, own=True),
                               brute_scores(reference[:n], reference, own=True), rtol=1e-9, atol=1e-12)


@SETTINGS
@given(st.integers(20, 400), seeds, st.floats(0.0, 0.1))
def test_surface_points_stay_and_strays_go_for_points_that_pass(n, seed, share):
    cloud = add_stray_returns(surface(n + REFERENCE + 500, seed), np.random.default_rng(seed), share, 0.3)
    rows = sample_without_strays(cloud, n, seed)
    assert rows.dtype == np.int64 and rows.shape == (n,)
    assert np.all(np.diff(rows) > 0)
    plain = sample_indices(len(cloud), n, seed)
    reference = np.setdiff1d(np.arange(len(cloud)), plain)[sample_indices(len(cloud) - n, REFERENCE, seed + 1)]
    scores = brute_scores(cloud[plain], cloud[reference])
    bound = FACTOR * np.median(scores)
    assert np.isin(plain[scores <= bound], rows).all()
    added = np.setdiff1d(rows, plain)
    assert np.isin(added, reference).all()
    # What replaces a stray lies as near the other reference points as a sampled point may.
    assert np.all(brute_scores(cloud[added], cloud[reference], own=True) <= bound * (1 + 1e-9))
    strays = scores > bound
    kept = np.isin(plain[strays], rows)
    if kept.any():  # too few points passed: the strays kept are the least outlying ones
        assert np.sort(scores[strays][kept]).tolist() == np.sort(scores[strays])[:kept.sum()].tolist()


@SETTINGS
@given(st.integers(200, 800), seeds)
@example(n=203, seed=14333)
def test_far_stray_returns_never_reach_the_network(n, seed):
    clean = surface(n + REFERENCE + 2000, seed)
    # Not the sample's own seed: drawn from the same stream, the strays were the sample itself for
    # some sizes (n=203 above: every sampled point a stray, the median score a stray's).
    rng = np.random.default_rng([seed, 1])
    far = rng.choice(len(clean), size=len(clean) // 25, replace=False)
    cloud = clean.copy()
    # Away from the box's faces (they hold the points with a zero coordinate): a metre or more off,
    # and metres apart, as stray returns of a sensor lie (not in a clump that is a surface too).
    offsets = -np.abs(rng.normal(size=(len(far), 3)))
    cloud[far] += offsets / np.linalg.norm(offsets, axis=1, keepdims=True) * rng.uniform(1.0, 3.0, (len(far), 1))
    rows = sample_without_strays(cloud, n, seed)
    assert not np.isin(rows, far).any()


def test_small_patches_of_a_surface_are_no_strays():
    """Eight 3 x 3 cm patches of a table, 30 cm and more apart and from the box (what a detector's grown mask
    leaks in), at the box's density: in the sample alone each shows a few points far from
    anything else, but against the reference each has the scan's density around it, and stays."""
    rng = np.random.default_rng(5)
    box = surface(40_000, 5)  # 0.16 m^2 of faces
    corners = np.stack([np.linspace(0.6, 3.0, 8), np.zeros(8), rng.uniform(0.6, 1.0, 8)], axis=1)
    patches = (corners[:, None] + np.stack([rng.uniform(0, 0.03, (8, 225)), np.zeros((8, 225)),
                                            rng.uniform(0, 0.03, (8, 225))], axis=-1)).reshape(-1, 3)
    cloud = np.concatenate([box, patches + [0.0, 0.0, 1.2]])
    rows = sample_without_strays(cloud, 1024, 0)
    plain = sample_indices(len(cloud), 1024, 0)
    on_patches = plain >= len(box)
    assert on_patches.sum() >= 8 and np.isin(plain[on_patches], rows).all()
    alone = brute_scores(cloud[plain], cloud[plain], own=True)
    assert np.any(alone[on_patches] > FACTOR * np.median(alone))  # scored against the sample, strays


def test_a_clean_surface_keeps_the_plain_sample():
    cloud = surface(8000, 3)
    for seed in (7, 8):
        np.testing.assert_array_equal(sample_without_strays(cloud, 1024, seed), sample_indices(len(cloud), 1024, seed))


@SETTINGS
@given(st.integers(1, 300), st.integers(1, 200), seeds)
def test_a_cloud_without_room_for_the_reference_is_sampled_plainly(num_points, n, seed):
    cloud = np.random.default_rng(seed).normal(size=(num_points, 3))
    cloud[0] += 100.0  # a stray that the filter would drop from a larger cloud
    np.testing.assert_array_equal(sample_without_strays(cloud, n, seed), sample_indices(num_points, n, seed))
