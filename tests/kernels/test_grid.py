"""Nearest-point grids against an exact KD-tree, and the motion costs against numpy."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from opalign.errors import BadInputError, ShapeError
from opalign.kernels.grid import NearestGrid, pair_costs

BOUND = 2.0 * np.sqrt(3.0)  # the module docstring's bound, in cells


def _check_against_tree(points, queries, cell, margin):
    grid = NearestGrid(points, cell, margin)
    idx, sqdist = grid.query(queries)
    exact = cKDTree(points.astype(np.float64)).query(queries.astype(np.float64))[0]
    got = np.sqrt(sqdist.astype(np.float64))
    # The answer is a template point, and its distance is the one returned.
    assert idx.min() >= 0 and idx.max() < len(points)
    np.testing.assert_allclose(sqdist, ((queries - points[idx]) ** 2).sum(axis=1), rtol=1e-5, atol=1e-9)
    assert np.all(got >= exact - 1e-5)
    inside = np.all((queries >= grid.origin) & (queries < grid.origin + cell * np.array(grid.nearest.shape)),
                    axis=1)
    assert np.all(got[inside] <= exact[inside] + BOUND * cell + 1e-5)
    return grid, got, exact


def test_grid_answers_within_the_bound_of_the_exact_nearest_point():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(2000, 3)).astype(np.float32)
    queries = rng.uniform(-3.5, 3.5, size=(3000, 3)).astype(np.float32)
    grid, got, exact = _check_against_tree(points, queries, cell=0.05, margin=0.5)
    # Finer cells answer closer to the exact distance.
    fine = NearestGrid(points, 0.02, 0.5)
    err_fine = np.sqrt(fine.query(queries)[1].astype(np.float64)) - exact
    assert np.mean(err_fine) < np.mean(got - exact)


def test_grid_adversarial_inputs():
    # One point; duplicated points; points on a line; queries on cell boundaries and far outside.
    cell = 0.1
    one = np.zeros((1, 3), dtype=np.float32)
    far = np.array([[5.0, -7.0, 3.0], [0.0, 0.0, 0.0], [0.1, 0.1, 0.1]], dtype=np.float32)
    idx, sqdist = NearestGrid(one, cell).query(far)
    np.testing.assert_array_equal(idx, 0)
    np.testing.assert_allclose(sqdist, (far ** 2).sum(axis=1), rtol=1e-6)

    dup = np.repeat(np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], dtype=np.float32), 50, axis=0)
    line = np.stack([np.linspace(0, 1, 101), np.zeros(101), np.zeros(101)], axis=1).astype(np.float32)
    boundaries = (np.mgrid[0:11, 0:3, 0:3].reshape(3, -1).T * cell - cell).astype(np.float32)
    for points in (dup, line):
        _check_against_tree(points, boundaries, cell, margin=0.3)
        _check_against_tree(points, far, cell, margin=0.0)


@settings(max_examples=40, deadline=None)
@given(points=arrays(np.float32, st.tuples(st.integers(1, 60), st.just(3)),
                     elements=st.floats(-2, 2, width=32)),
       queries=arrays(np.float32, st.tuples(st.integers(1, 40), st.just(3)), elements=st.floats(-3, 3, width=32)),
       cell=st.floats(0.05, 1.0), margin=st.floats(0.0, 1.0))
def test_grid_bound_holds_on_any_cloud(points, queries, cell, margin):
    _check_against_tree(points, queries, cell, margin)


def _reference_costs(grid, queries, floor, rotations, offsets, tau):
    out = []
    for R, o in zip(rotations, offsets):
        moved = (queries.astype(np.float64) @ R.T + o).astype(np.float32)
        d2 = np.minimum(grid.query(moved)[1].astype(np.float64), floor)
        out.append(np.sum(1.0 - np.exp(-d2 / tau ** 2)))
    return np.array(out)


@pytest.mark.parametrize("with_floor", [False, True])
def test_motion_costs_equal_the_numpy_reference(with_floor):
    rng = np.random.default_rng(1)
    points = rng.normal(size=(500, 3)).astype(np.float32)
    grid = NearestGrid(points, 0.1, 0.3)
    queries = (points[:300] + rng.normal(scale=0.05, size=(300, 3))).astype(np.float32)
    floor = rng.uniform(0, 0.02, 300).astype(np.float32) if with_floor else np.full(300, np.inf, np.float32)
    rotations = Rotation.random(20, random_state=2).as_matrix().astype(np.float32)
    rotations[0] = np.eye(3)
    offsets = rng.normal(scale=0.2, size=(20, 3)).astype(np.float32)
    offsets[0] = 0.0
    got = grid.motion_costs(queries, floor, rotations, offsets, 0.1)
    np.testing.assert_allclose(got, _reference_costs(grid, queries, floor, rotations, offsets, 0.1), rtol=1e-4)
    # The identity fits best (the queries are the points, jittered); a floor caps every cost.
    assert np.argmin(got) == 0
    if with_floor:
        assert np.all(got <= np.sum(1 - np.exp(-floor.astype(np.float64) / 0.01)) + 1e-6)


def test_grid_refuses_bad_input():
    points = np.zeros((4, 3), dtype=np.float32)
    with pytest.raises(BadInputError, match="cell"):
        NearestGrid(points, 0.0)
    with pytest.raises(BadInputError, match="margin"):
        NearestGrid(points, 0.1, -1.0)
    with pytest.raises(BadInputError, match="NaN"):
        NearestGrid(np.full((4, 3), np.nan), 0.1)
    grid = NearestGrid(points, 0.1)
    with pytest.raises(ShapeError):
        grid.query(np.zeros((4, 2)))
    with pytest.raises(ShapeError, match="floor"):
        grid.motion_costs(points, np.zeros(3), np.eye(3)[None], np.zeros((1, 3)), 0.1)
    with pytest.raises(ShapeError, match="offsets"):
        grid.motion_costs(points, np.zeros(4), np.eye(3)[None], np.zeros((2, 3)), 0.1)
    with pytest.raises(BadInputError, match="tau"):
        grid.motion_costs(points, np.zeros(4), np.eye(3)[None], np.zeros((1, 3)), 0.0)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 60), A=st.integers(1, 9), B=st.integers(1, 9), tau=st.floats(0.01, 2.0),
       seed=st.integers(0, 10_000), no_floor=st.booleans())
def test_pair_costs_equal_the_numpy_reference(n, A, B, tau, seed, no_floor):
    rng = np.random.default_rng(seed)
    # Ties, zeros and infinite floors included: each row takes the smallest of its three.
    floor = np.full(n, np.inf, np.float32) if no_floor else rng.choice([0.0, 0.01, 0.5, np.inf], n).astype(np.float32)
    d_a = rng.choice([0.0, 0.01, 0.5, 3.0], (A, n)).astype(np.float32) * rng.uniform(0.5, 1.0, (A, n)).astype(np.float32)
    d_b = rng.uniform(0.0, 1.0, (B, n)).astype(np.float32)
    d_b[:, ::3] = d_a[0, ::3]
    nearest = np.minimum(np.minimum(floor[None, None], d_a[:, None]), d_b[None, :]).astype(np.float64)
    expected = (1.0 - np.exp(-nearest / tau ** 2)).sum(axis=-1)
    np.testing.assert_allclose(pair_costs(floor, d_a, d_b, tau), expected, rtol=1e-5, atol=1e-6)


def test_pair_costs_refuse_bad_input():
    good = np.zeros((2, 4), np.float32)
    with pytest.raises(ShapeError, match="floor"):
        pair_costs(np.full(4, np.nan), good, good, 0.1)
    with pytest.raises(ShapeError, match="sqdist_b"):
        pair_costs(np.zeros(4), good, np.zeros((2, 3)), 0.1)
    with pytest.raises(ShapeError, match="sqdist_a"):
        pair_costs(np.zeros(4), -np.ones((2, 4)), good, 0.1)
    with pytest.raises(BadInputError, match="tau"):
        pair_costs(np.zeros(4), good, good, 0.0)
