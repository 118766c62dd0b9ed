"""Scan files (SPEC section 2): read any supported file into a :class:`Scan`, write the npz layout.

Frame and units are the file's own: the camera frame (OpenCV), metres. Every problem with a file
raises :class:`BadInputError` naming the file and the problem in one line.

Formats, by extension (case-insensitive):
- ``.ply .pcd .xyz .xyzn .pts``: read by Open3D, colours kept when present; every point is an
  object point.
- ``.npy``: an (N, 3) or (N, 6) array of real numbers, xyz then optional rgb; every row is an
  object point. Read memory-mapped, so a cloud larger than ``max_points`` costs O(max_points).
- ``.npz``: the OP-Align real-world dataset layout, as plain keys or as one pickled dict under
  ``arr_0``. Pickles are untrusted: the unpickler here resolves only the globals numpy's own
  array pickles name (under ``numpy.core`` as numpy 1.x writes them and ``numpy._core`` as 2.x
  does) and refuses any other, so no code in a file ever runs; numpy's own pickle loading is
  never enabled. The object's points are the pixels with nonzero xyz and nonzero ``detection``,
  in row-major pixel order.

Colours become float64 in 0..1: integer arrays are read as 0..255, float arrays as 0..1 unless
a value exceeds 1, in which case they too are read as 0..255.

Big clouds: predictions give one label per input point (SPEC section 3), so ``Scan.points``
keeps every object point up to ``max_points`` (default :data:`MAX_POINTS`, 5 million: 120 MB of
float64) and methods subsample what they feed the network. A cloud with more object points
keeps a seeded uniform subset of ``max_points`` of them, in file order, with a warning;
``Scan.extras["kept_indices"]`` then holds their indices among the file's object points.
``Scan.extras["num_object_points"]`` always holds the file's object point count, and
``Scan.extras["instance"]`` the object instance id of an ``.npz`` that has the generator's
``instance`` key (the calibration keeps an instance's scans together when it cross-validates),
and ``Scan.extras["family"]`` its shape family where the file has a ``family`` key.
``Scan.extras["mask"]`` says whether a mask (an ``.npz``'s ``detection``) chose the object
points; a scene crop (:mod:`opalign.data.crop`) leaves such a scan as it is.

This module holds the public names and the ``.npy`` and Open3D readers; the ``.npz`` layout is
read in :mod:`opalign.data._npz`, and the checks every reader shares are in
:mod:`opalign.data._checks`.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import BadInputError, ShapeError, one_line
from ..files import atomic_output
from . import _checks, _npz
from ._checks import MAX_POINTS, MIN_POINTS, validate_points
from ._npz import scan_from_arrays
from .scan import Scan

__all__ = ["MAX_POINTS", "SUPPORTED_EXTENSIONS", "read_scan", "scan_from_arrays", "validate_points",
           "write_scan_npz"]

_OPEN3D_EXTENSIONS = (".ply", ".pcd", ".xyz", ".xyzn", ".pts")
SUPPORTED_EXTENSIONS = _OPEN3D_EXTENSIONS + (".npy", ".npz")


def read_scan(path: str | os.PathLike, max_points: int = MAX_POINTS, seed: int = 0) -> Scan:
    """Read one scan file (SPEC section 2) into a :class:`Scan`, camera frame, metres.

    points (N, 3) float64, N <= max_points; colors (N, 3) float64 in 0..1 or None; for ``.npz``
    also pixels (N,) int64 (row-major pixel index), hw, category and ground truth when present.
    ``seed`` fixes which points are kept when the file has more than ``max_points``.
    Raises :class:`BadInputError` naming ``path`` for any unusable file.
    """
    if int(max_points) < MIN_POINTS:
        raise BadInputError(f"max_points must be at least {MIN_POINTS}, got {max_points}")
    try:
        extension = _check_file(path)
        if extension == ".npy":
            return _read_npy(path, int(max_points), seed)
        if extension == ".npz":
            return _npz.read_npz(path, int(max_points), seed)
        return _read_open3d(path, extension, int(max_points), seed)
    except OSError as err:
        problem = f"cannot be read ({one_line(err.strerror or err)})"
        raise BadInputError(problem, str(path)) from None


def list_scans(data_dir: str) -> list[str]:
    """Scan files anywhere under ``data_dir`` with a supported extension, sorted by path (the
    OP-Align layout nests them: ``<category>_output/<split>/<object>/<sequence>/input_2/``)."""
    root = Path(data_dir)
    if not root.exists():
        raise BadInputError("no such folder", data_dir)
    if not root.is_dir():
        raise BadInputError("is not a folder of scans", data_dir)
    found = sorted(str(p) for p in root.rglob("*") if p.suffix.lower() in SUPPORTED_EXTENSIONS and p.is_file())
    if not found:
        raise BadInputError(f"holds no scan files ({', '.join(SUPPORTED_EXTENSIONS)})", data_dir)
    return found


def write_scan_npz(
    path: str | os.PathLike, arrays: Mapping[str, Any], pickled: bool = False
) -> None:
    """Write a scan in the SPEC section 2 ``.npz`` layout, atomically (temporary file, rename).

    arrays: key -> array-like (``pc`` required; see SPEC section 2 for the others). Plain keys
    by default; ``pickled=True`` writes the form the OP-Align dataset ships, one pickled dict
    of numpy arrays under ``arr_0``. Either way every value must be a numeric or string array
    (no Python objects), so that :func:`read_scan` reads back what was written. Nothing is
    left at ``path`` if writing fails.
    """
    target = Path(path)
    if target.suffix.lower() != ".npz":
        raise BadInputError("a scan archive's name must end in .npz", str(path))
    if "pc" not in arrays:
        raise BadInputError("a scan needs a 'pc' array", str(path))
    values = {str(key): np.asarray(value) for key, value in arrays.items()}
    objects = sorted(key for key, value in values.items() if value.dtype.hasobject)
    if objects:
        raise BadInputError(
            f"{', '.join(objects)} hold Python objects, expected numeric or string arrays",
            str(path),
        )
    with atomic_output(target) as fh:
        if pickled:
            np.savez(fh, values)
        else:
            np.savez(fh, **values)


# ----------------------------------------------------------------------------- the file, its rows


def _check_file(path) -> str:
    """The lower-case extension of ``path`` once it is known to be a non-empty supported file."""
    file = Path(path)
    if not file.exists():
        raise BadInputError("no such file", str(path))
    if file.is_dir():
        raise BadInputError("is a directory, expected a scan file", str(path))
    extension = file.suffix.lower()
    if extension not in SUPPORTED_EXTENSIONS:
        raise BadInputError(
            f"unsupported file type {file.suffix or '(no extension)'!r}; "
            f"supported: {' '.join(SUPPORTED_EXTENSIONS)}",
            str(path),
        )
    if file.stat().st_size == 0:
        raise BadInputError("is empty", str(path))
    return extension


def _rows_float64(array: np.ndarray, kept: np.ndarray | None) -> np.ndarray:
    """Rows ``kept`` (all when None) of a possibly memory-mapped array: in-memory float64 copy."""
    if kept is None:
        return np.array(array, dtype=np.float64, order="C")
    return np.ascontiguousarray(array[kept], dtype=np.float64)


# ----------------------------------------------------------------------------- .npy


def _read_npy(path, max_points: int, seed: int) -> Scan:
    with open(path, "rb") as fh:
        shape, fortran_order, dtype = _npz.read_npy_header(fh, str(path), "")
        offset = fh.tell()
    if dtype.hasobject:
        raise BadInputError(
            "holds Python objects (dtype object), expected an array of numbers", str(path)
        )
    _checks.check_real_dtype(dtype, "the array", str(path))
    if len(shape) != 2 or shape[1] not in (3, 6):
        raise ShapeError("the array", "(N, 3) or (N, 6)", shape, str(path))
    needed, size = offset + math.prod(shape) * dtype.itemsize, os.path.getsize(path)
    if size < needed:
        raise BadInputError(
            f"is truncated: its header promises {needed} bytes, the file has {size}", str(path)
        )
    if shape[0] == 0:
        raise BadInputError("holds no points (an array of shape (0, 3))", str(path))
    order = "F" if fortran_order else "C"
    array = np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=shape, order=order)
    validate_points(array[:, :3], MIN_POINTS, path)
    kept = _checks.kept_indices(shape[0], max_points, seed, path)
    colors = None
    if shape[1] == 6:  # the file's dtype decides the colour range: index, do not convert
        colors = _checks.colors_to_unit(array[:, 3:] if kept is None else array[kept, 3:], str(path))
    return Scan(
        points=_rows_float64(array[:, :3], kept),
        path=str(path),
        colors=colors,
        extras=_checks.extras(shape[0], kept),
    )


# ----------------------------------------------------------------------------- Open3D formats

_ANSI_ESCAPE = re.compile(r"\x1b\[[0-9;]*m")


@contextlib.contextmanager
def _output_captured():
    """Collect what is printed while the block runs: Python's ``sys.stdout`` and ``sys.stderr``
    and, below them, file descriptors 1 and 2 (where native code prints).

    Open3D (through Python's ``sys.stdout``) and its PLY reader RPly (on the C ``stderr``)
    report a failed read only by printing it, and may still return some points; captured, the
    lines become the error message instead of stray output. Yields a list of the non-empty
    lines, filled when the block ends.
    """
    lines: list[str] = []
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    python_output = io.StringIO()
    try:
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 1)
            os.dup2(sink.fileno(), 2)
            try:
                with contextlib.redirect_stdout(python_output):
                    with contextlib.redirect_stderr(python_output):
                        yield lines
            finally:
                os.dup2(saved[0], 1)
                os.dup2(saved[1], 2)
                sink.seek(0)
                text = python_output.getvalue() + sink.read().decode("utf-8", "replace")
                text = _ANSI_ESCAPE.sub("", text)
                lines.extend(line.strip() for line in text.splitlines() if line.strip())
    finally:
        os.close(saved[0])
        os.close(saved[1])


def _read_open3d(path, extension: str, max_points: int, seed: int) -> Scan:
    import open3d as o3d

    with _output_captured() as messages:
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Warning):
            cloud = o3d.io.read_point_cloud(
                str(path),
                format=extension[1:],
                remove_nan_points=False,
                remove_infinite_points=False,
            )
    messages = [m.removeprefix("[Open3D WARNING]").strip().rstrip(".") for m in messages]
    failures = [m for m in messages if "failed" in m.lower() or m.startswith("RPly")]
    if failures:
        raise BadInputError(
            f"is not a readable {extension} point cloud: {'; '.join(failures)}", str(path)
        )
    for message in messages:
        warnings.warn(f"{path}: Open3D: {message}", stacklevel=3)
    points = np.asarray(cloud.points)
    if points.shape[0] == 0:
        raise BadInputError(
            f"holds no points (nothing in it reads as a {extension} cloud)", str(path)
        )
    validate_points(points, MIN_POINTS, path)
    kept = _checks.kept_indices(points.shape[0], max_points, seed, path)
    colors = None
    if cloud.has_colors():
        colors = _checks.colors_to_unit(_rows_float64(np.asarray(cloud.colors), kept), str(path))
    return Scan(
        points=_rows_float64(points, kept),
        path=str(path),
        colors=colors,
        extras=_checks.extras(points.shape[0], kept),
    )
