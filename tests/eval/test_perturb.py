"""Sensor-like perturbations: their statistics, their seeding, their checks."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from opalign.errors import BadInputError
from opalign.eval.perturb import Perturbation


def test_the_jitter_and_the_outliers_have_the_asked_statistics():
    points = np.random.default_rng(0).normal(size=(200_000, 3))
    moved = Perturbation(jitter_m=0.004, outlier_share=0.03, outlier_spread_m=0.2, seed=1).apply(points, 7)
    offset = moved - points
    stray = np.abs(offset).max(axis=1) > 0.05  # 12.5 jitter sigmas: no jittered point gets there
    assert stray.mean() == pytest.approx(0.03, abs=0.003)
    assert np.std(offset[~stray]) == pytest.approx(0.004, rel=0.02)
    assert np.std(offset[stray]) == pytest.approx(0.2, rel=0.05)
    assert np.abs(np.mean(offset[~stray], axis=0)).max() < 1e-4


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), index=st.integers(0, 10 ** 6))
def test_the_draws_are_those_of_the_seed_and_the_scan(seed, index):
    points = np.random.default_rng(3).normal(size=(500, 3))
    perturb = Perturbation(0.01, 0.1, 0.1, seed)
    np.testing.assert_array_equal(perturb.apply(points, index), perturb.apply(points, index))
    assert not np.array_equal(perturb.apply(points, index), perturb.apply(points, index + 1))
    assert not np.array_equal(perturb.apply(points, index), Perturbation(0.01, 0.1, 0.1, seed + 1).apply(points, index))


def test_no_perturbation_leaves_the_points_as_they_are():
    points = np.random.default_rng(4).normal(size=(50, 3))
    assert Perturbation().is_identity
    np.testing.assert_array_equal(Perturbation(outlier_spread_m=0.5).apply(points, 0), points)
    only_outliers = Perturbation(outlier_share=1.0).apply(points, 0)
    assert np.all(np.abs(only_outliers - points).max(axis=1) > 0)


@pytest.mark.parametrize("fields, problem", [({"jitter_m": -0.1}, "jitter"), ({"outlier_share": 1.5}, "share"),
                                             ({"outlier_spread_m": 0.0}, "spread"),
                                             ({"jitter_m": float("nan")}, "jitter")])
def test_bad_values_are_refused(fields, problem):
    with pytest.raises(BadInputError, match=problem):
        Perturbation(**fields)
