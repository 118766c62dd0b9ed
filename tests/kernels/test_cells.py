"""The cell grid's exact nearest reference point against brute force."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from opalign.errors import BadInputError, ShapeError
from opalign.kernels.cells import nearest_reference


def brute_force(queries, points):
    """Nearest row in float64, ties to the smaller row (argmin takes the first)."""
    with np.errstate(over="ignore"):  # far queries: every distance is infinite, row 0 is taken
        sq = ((np.asarray(queries, np.float64)[:, None] - np.asarray(points, np.float64)[None]) ** 2).sum(-1)
    return sq.argmin(axis=1)


def test_surface_sample_of_a_scan_like_cloud():
    # Points on two faces of a box, the references a random tenth of them: predict's case.
    rng = np.random.default_rng(0)
    face = rng.uniform(0, 1, size=(3000, 3)) * [0.6, 0.4, 0.0]
    side = rng.uniform(0, 1, size=(3000, 3)) * [0.0, 0.4, 0.3]
    cloud = np.concatenate([face, side])
    points = cloud[rng.choice(len(cloud), 600, replace=False)]
    np.testing.assert_array_equal(nearest_reference(cloud, points), brute_force(cloud, points))


def test_queries_far_outside_the_grid():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(200, 3))
    queries = rng.normal(size=(300, 3)) * 50.0
    np.testing.assert_array_equal(nearest_reference(queries, points), brute_force(queries, points))


def test_a_tie_just_beyond_the_visited_rings_goes_to_the_smaller_row():
    # The query sits in the middle of its cell; row 1 is found in its own cell, row 0 lies in the
    # next ring at exactly the same distance (the search may not stop at an equal bound).
    points = np.array([[1.0, 0.5, 0.5], [0.0, 0.5, 0.5], [2.0, 2.0, 2.0], [0.0, 0.0, 0.0]])
    queries = np.array([[0.5, 0.5, 0.5]])
    np.testing.assert_array_equal(nearest_reference(queries, points), brute_force(queries, points))


@pytest.mark.parametrize("far", [1e3, 1e8, 1e12, 1e20, -1e300])
def test_a_query_far_outside_the_grid_is_answered_at_once(far):
    rng = np.random.default_rng(3)
    points = rng.normal(size=(300, 3))
    queries = np.concatenate([rng.normal(size=(20, 3)), [[far, 0.5, -2.0], [0.1, far, far]]])
    np.testing.assert_array_equal(nearest_reference(queries, points), brute_force(queries, points))


def test_ties_go_to_the_smaller_row():
    points = np.array([[1.0, 0, 0], [-1.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0]])
    queries = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    # The origin is 1 from rows 0, 1, 2 and 3; (1, 0, 0) is rows 0 and 2.
    np.testing.assert_array_equal(nearest_reference(queries, points), [0, 0, 0])


@pytest.mark.parametrize("points", [np.zeros((5, 3)), np.array([[0.0, 0, 0], [1.0, 0, 0]]),
                                    np.array([[0.0, 0, 0], [1.0, 1.0, 0]])])
def test_degenerate_reference_clouds(points):
    queries = np.random.default_rng(2).normal(size=(50, 3))
    np.testing.assert_array_equal(nearest_reference(queries, points), brute_force(queries, points))


def test_no_queries():
    assert nearest_reference(np.zeros((0, 3)), np.ones((3, 3))).shape == (0,)


@pytest.mark.parametrize("queries, points, error", [
    (np.zeros((4, 2)), np.zeros((3, 3)), ShapeError),
    (np.zeros((4, 3)), np.zeros((0, 3)), ShapeError),
    (np.full((4, 3), np.nan), np.zeros((3, 3)), BadInputError),
])
def test_bad_input(queries, points, error):
    with pytest.raises(error):
        nearest_reference(queries, points)


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(1, 80), n=st.integers(0, 120),
       flat=st.sampled_from([None, 0, 1, 2]), scale=st.sampled_from([1e-3, 1.0, 1e3]),
       grid=st.booleans())
@example(seed=0, m=1, n=5, flat=None, scale=1.0, grid=False)
def test_matches_brute_force(seed, m, n, flat, scale, grid):
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(m, 3)) * scale
    queries = rng.normal(size=(n, 3)) * scale * 1.5
    if grid:  # half-integer lattice coordinates: many exact ties, many points on cell faces
        points, queries = np.round(points / scale * 2) * scale / 2, np.round(queries / scale * 2) * scale / 2
    if flat is not None:
        points[:, flat] = 0.0
    np.testing.assert_array_equal(nearest_reference(queries, points), brute_force(queries, points))
