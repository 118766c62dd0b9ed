"""A cloud's first and second moments in one pass each (Numba), for checking clouds of any size.

numpy's reductions over the rows of an (N, 3) array run strided, one column at a time: on a
74,000-point scan, the finite check, sum, minimum, maximum and scatter took 6.4 ms, more than
labelling every point. These loops read each row once.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["cloud_bounds", "cloud_scatter"]


@njit(cache=True)
def _bounds(points):
    bad = 0
    total = np.zeros(3)
    low = np.full(3, np.inf)
    high = np.full(3, -np.inf)
    for i in range(points.shape[0]):
        x, y, z = float(points[i, 0]), float(points[i, 1]), float(points[i, 2])
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            bad += 1
            continue
        total[0] += x
        total[1] += y
        total[2] += z
        low[0], low[1], low[2] = min(low[0], x), min(low[1], y), min(low[2], z)
        high[0], high[1], high[2] = max(high[0], x), max(high[1], y), max(high[2], z)
    return bad, total, low, high


@njit(cache=True)
def _scatter(points, mean):
    out = np.zeros((3, 3))
    for i in range(points.shape[0]):
        d0, d1, d2 = points[i, 0] - mean[0], points[i, 1] - mean[1], points[i, 2] - mean[2]
        out[0, 0] += d0 * d0
        out[0, 1] += d0 * d1
        out[0, 2] += d0 * d2
        out[1, 1] += d1 * d1
        out[1, 2] += d1 * d2
        out[2, 2] += d2 * d2
    out[1, 0], out[2, 0], out[2, 1] = out[0, 1], out[0, 2], out[1, 2]
    return out


def _rows(points: np.ndarray) -> np.ndarray:
    """points as float32 or float64 rows the kernels compile for (other dtypes as float64)."""
    if points.dtype not in (np.float32, np.float64):
        points = points.astype(np.float64)
    return points if points.flags.c_contiguous else np.ascontiguousarray(points)


def cloud_bounds(points: np.ndarray) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """(rows with a NaN or infinite coordinate, then over the other rows: the sum (3,), the
    minimum (3,) and maximum (3,) per axis, float64) of points (N, 3) of any real dtype."""
    return _bounds(_rows(points))


def cloud_scatter(points: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """(3, 3) float64: the sum over the rows of points (N, 3), all finite, of (x - mean)(x - mean)^T."""
    return _scatter(_rows(points), np.asarray(mean, dtype=np.float64))
