"""Input checks shared by the kernels' thin Python wrappers.

The compiled kernels take float32 C-contiguous arrays and trust them; these helpers are the
only place that converts and validates, raising :class:`opalign.errors.ShapeError` (wrong shape)
or :class:`opalign.errors.BadInputError` (NaN / inf, unusable values).
"""

from __future__ import annotations

import numpy as np

from ..errors import BadInputError, ShapeError


def float_array(name: str, array, dtype=np.float32) -> np.ndarray:
    """``array`` as a C-contiguous array of ``dtype`` (same shape) whose every entry is finite."""
    try:
        out = np.asarray(array, dtype=dtype)
    except (TypeError, ValueError) as err:
        raise BadInputError(f"{name} must be an array of real numbers ({err})") from None
    if not np.isfinite(out).all():
        raise BadInputError(f"{name} contains NaN or infinite values")
    # (np.ascontiguousarray would turn a 0-d array into shape (1,).)
    return out if out.flags.c_contiguous else np.ascontiguousarray(out)


def points(name: str, array, min_points: int = 1) -> np.ndarray:
    """(N, 3) float32 C-contiguous, N >= min_points."""
    out = float_array(name, array)
    if out.ndim != 2 or out.shape[1] != 3 or out.shape[0] < min_points:
        raise ShapeError(name, f"(N, 3) with N >= {min_points}", np.shape(array))
    return out


def batched_points(name: str, array, min_points: int = 1) -> np.ndarray:
    """(B, N, 3) float32 C-contiguous, N >= min_points."""
    out = float_array(name, array)
    if out.ndim != 3 or out.shape[2] != 3 or out.shape[1] < min_points:
        raise ShapeError(name, f"(B, N, 3) with N >= {min_points}", np.shape(array))
    return out


def same_batch(name_x: str, x: np.ndarray, name_y: str, y: np.ndarray) -> None:
    """Both batched arrays hold the same number of clouds."""
    if x.shape[0] != y.shape[0]:
        raise ShapeError(name_y, f"({x.shape[0]}, M, 3) (same batch as {name_x})", y.shape)


def vectors3(name: str, array, dtype=np.float64) -> np.ndarray:
    """(..., 3) finite array of ``dtype``."""
    out = float_array(name, array, dtype)
    if out.ndim < 1 or out.shape[-1] != 3:
        raise ShapeError(name, "(..., 3)", np.shape(array))
    return out


def rotation_matrices(name: str, array, dtype=np.float64) -> np.ndarray:
    """(..., 3, 3) finite array of ``dtype`` (orthonormality is the caller's promise)."""
    out = float_array(name, array, dtype)
    if out.ndim < 2 or out.shape[-2:] != (3, 3):
        raise ShapeError(name, "(..., 3, 3)", np.shape(array))
    return out


def squared_distances(name: str, array, shape: tuple) -> np.ndarray:
    """float32 C-contiguous squared distances of ``shape`` (None: any length on that axis), each
    >= 0 or inf (no part there), none NaN."""
    out = np.ascontiguousarray(array, dtype=np.float32)
    if (out.ndim != len(shape) or any(want is not None and got != want for got, want in zip(out.shape, shape))
            or np.isnan(out).any() or (out < 0).any()):
        dims = ", ".join("K" if want is None else str(want) for want in shape)
        raise ShapeError(name, f"({dims}{',' if len(shape) == 1 else ''}) of non-negative squared distances",
                         out.shape)
    return out
