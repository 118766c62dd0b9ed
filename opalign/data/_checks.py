"""The checks every scan reader shares (:mod:`opalign.data.io`): a cloud's
(:func:`validate_points`), an array's dtype, shape and values with the conversions they allow, a
colour array's range, and the cap on the points a scan keeps (:data:`MAX_POINTS`).

Every problem raises :class:`BadInputError` (or its :class:`ShapeError`) naming the file.
"""

from __future__ import annotations

import os
import warnings

import numpy as np

from ..errors import BadInputError, ShapeError, one_line
from ..kernels.moments import cloud_bounds, cloud_scatter
from .normalise import sample_indices

#: Default cap on the object points a scan keeps (see :mod:`opalign.data.io`'s docstring).
MAX_POINTS = 5_000_000

#: Three points that are not on one line are the least that define a pose.
MIN_POINTS = 3

# Spread across the best-fit line relative to the spread along it under which a cloud counts
# as a line: float32 rounding of a metre-scale line stays well below it, real thin parts
# (scissor blades, eyeglass temples) lie orders of magnitude above it.
_COLLINEAR_TOLERANCE = 1e-5

# Rows handled at once when checking a cloud: bounded memory for memory-mapped arrays.
_CHUNK = 1 << 18


def validate_points(
    points: np.ndarray, min_points: int = MIN_POINTS, path: str | os.PathLike | None = None
) -> None:
    """Raise :class:`BadInputError` (naming ``path``) unless ``points`` is a usable cloud.

    points (N, 3) of real numbers (any int or float dtype; a memory map is fine: it is read in
    chunks), N >= min_points, all finite, not all one point, not all on one line.
    """
    path = None if path is None else str(path)
    if not isinstance(points, np.ndarray):
        points = as_array(points, "points", path)
    check_real_dtype(points.dtype, "points", path)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ShapeError("points", "(N, 3)", points.shape, path)
    n = points.shape[0]
    if n < max(int(min_points), 1):
        raise BadInputError(f"too few points: {n}, need at least {min_points}", path)

    num_bad, total = 0, np.zeros(3)
    low, high = np.full(3, np.inf), np.full(3, -np.inf)
    for start in range(0, n, _CHUNK):
        bad, chunk_total, chunk_low, chunk_high = cloud_bounds(points[start : start + _CHUNK])
        num_bad += bad
        total += chunk_total
        low, high = np.minimum(low, chunk_low), np.maximum(high, chunk_high)
    if num_bad:
        raise BadInputError(f"{num_bad} of {n} points have NaN or infinite coordinates", path)
    if np.all(low == high):
        raise BadInputError(f"all {n} points are the same point: no pose can be defined", path)

    mean = total / n
    scatter = np.zeros((3, 3))
    for start in range(0, n, _CHUNK):
        scatter += cloud_scatter(points[start : start + _CHUNK], mean)
    variances = np.linalg.eigvalsh(scatter / n)  # ascending
    if variances[1] <= _COLLINEAR_TOLERANCE**2 * variances[2]:
        raise BadInputError(f"all {n} points lie on one line: no pose can be defined", path)


def as_array(value, name: str, path) -> np.ndarray:
    try:
        return np.asarray(value)
    except (ValueError, TypeError) as err:
        raise BadInputError(f"{name} is not an array ({one_line(err)})", path) from None


def check_real_dtype(dtype: np.dtype, name: str, path) -> None:
    if dtype.kind not in "iuf":
        raise BadInputError(f"{name} has dtype {dtype}, expected real numbers (int or float)", path)


def check_shape(array: np.ndarray, expected: tuple, name: str, path) -> None:
    """``expected`` holds ints or None (any size)."""
    if array.ndim != len(expected) or any(
        want is not None and got != want for got, want in zip(array.shape, expected)
    ):
        shown = ", ".join("N" if want is None else str(want) for want in expected)
        raise ShapeError(name, f"({shown}{',' if len(expected) == 1 else ''})", array.shape, path)


def finite_floats(value, expected: tuple, name: str, path) -> np.ndarray:
    array = as_array(value, name, path)
    check_real_dtype(array.dtype, name, path)
    check_shape(array, expected, name, path)
    array = array.astype(np.float64)
    if not np.isfinite(array).all():
        raise BadInputError(f"{name} has NaN or infinite values", path)
    return array


def integers(value, expected: tuple, name: str, path) -> np.ndarray:
    """An int64 array from an int array or a float array holding whole numbers."""
    array = as_array(value, name, path)
    check_real_dtype(array.dtype, name, path)
    check_shape(array, expected, name, path)
    if array.dtype.kind == "f" and not (np.isfinite(array) & (array == np.round(array))).all():
        raise BadInputError(f"{name} must hold whole numbers", path)
    return array.astype(np.int64)


def strings(value, name: str, path) -> list[str]:
    array = as_array(value, name, path)
    items = array.reshape(-1).tolist()
    if not all(isinstance(item, (str, bytes)) for item in items):
        raise BadInputError(f"{name} must hold strings, got dtype {array.dtype}", path)
    return [item.decode("utf-8", "replace") if isinstance(item, bytes) else item for item in items]


def colors_to_unit(colors: np.ndarray, path) -> np.ndarray:
    """(N, 3) colours -> (N, 3) float64 in 0..1 (the rule is in :mod:`opalign.data.io`'s docstring)."""
    if colors.dtype.kind not in "iuf":
        raise BadInputError(
            f"colours have dtype {colors.dtype}, expected uint8 0..255 or float 0..1", path
        )
    unit = np.asarray(colors, dtype=np.float64)
    if not np.isfinite(unit).all():
        raise BadInputError("colours have NaN or infinite values", path)
    if unit.size == 0:
        return unit
    if unit.min() < 0 or unit.max() > 255:
        raise BadInputError(
            f"colours must lie in 0..1 or 0..255, found {unit.min():g} .. {unit.max():g}", path
        )
    if colors.dtype.kind in "iu" or unit.max() > 1:
        unit = unit / 255.0
    return unit


def kept_indices(num_points: int, max_points: int, seed: int, path) -> np.ndarray | None:
    """Sorted indices of the points to keep when there are more than ``max_points``, else None."""
    if num_points <= max_points:
        return None
    warnings.warn(
        f"{path}: {num_points} object points, more than max_points={max_points}: keeping a "
        f"seeded uniform subset of {max_points} (Scan.extras['kept_indices'])",
        stacklevel=4,
    )
    return sample_indices(num_points, max_points, seed)


def extras(num_points: int, kept: np.ndarray | None) -> dict:
    extras: dict = {"num_object_points": num_points}
    if kept is not None:
        extras["kept_indices"] = kept
    return extras
