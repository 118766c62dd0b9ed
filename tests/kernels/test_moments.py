"""A cloud's moments in one pass against numpy's reductions."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from opalign.kernels.moments import cloud_bounds, cloud_scatter


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 300), dtype=st.sampled_from(
    [np.float64, np.float32, np.int16, np.uint8]), bad=st.integers(0, 5), strided=st.booleans())
def test_matches_numpy(seed, n, dtype, bad, strided):
    rng = np.random.default_rng(seed)
    points = (rng.normal(size=(2 * n if strided else n, 3)) * 50).astype(dtype)
    if strided:
        points = points[::2]
    if np.issubdtype(dtype, np.floating) and n:
        rows = rng.integers(0, n, size=bad)
        points[rows, rng.integers(0, 3, size=bad)] = rng.choice([np.nan, np.inf, -np.inf], size=bad)
    x = points.astype(np.float64)
    finite = np.isfinite(x).all(axis=1)
    num_bad, total, low, high = cloud_bounds(points)
    assert num_bad == int((~finite).sum())
    np.testing.assert_allclose(total, x[finite].sum(axis=0), rtol=1e-12, atol=1e-9)
    if finite.any():
        np.testing.assert_array_equal(low, x[finite].min(axis=0))
        np.testing.assert_array_equal(high, x[finite].max(axis=0))
        mean = x[finite].mean(axis=0)
        centred = x[finite] - mean
        np.testing.assert_allclose(cloud_scatter(points[finite], mean), centred.T @ centred,
                                   rtol=1e-10, atol=1e-8)
        if finite.all():  # the array as given: strided, or of another dtype
            np.testing.assert_allclose(cloud_scatter(points, mean), centred.T @ centred, rtol=1e-10, atol=1e-8)
    else:
        assert np.isinf(low).all() and np.isinf(high).all()
