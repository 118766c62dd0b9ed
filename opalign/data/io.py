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
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import pickle
import re
import sys
import tempfile
import warnings
import zipfile
import zlib
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..categories import JOINT_TYPES, get_category
from ..errors import BadInputError, ShapeError, one_line
from ..files import atomic_output
from ..kernels.moments import cloud_bounds, cloud_scatter
from .normalise import sample_indices
from .scan import GroundTruth, Scan

__all__ = ["MAX_POINTS", "SUPPORTED_EXTENSIONS", "read_scan", "scan_from_arrays", "validate_points",
           "write_scan_npz"]

_OPEN3D_EXTENSIONS = (".ply", ".pcd", ".xyz", ".xyzn", ".pts")
SUPPORTED_EXTENSIONS = _OPEN3D_EXTENSIONS + (".npy", ".npz")

#: Default cap on the object points a scan keeps (see the module docstring).
MAX_POINTS = 5_000_000

# Three points that are not on one line are the least that define a pose.
_MIN_POINTS = 3

# Spread across the best-fit line relative to the spread along it under which a cloud counts
# as a line: float32 rounding of a metre-scale line stays well below it, real thin parts
# (scissor blades, eyeglass temples) lie orders of magnitude above it.
_COLLINEAR_TOLERANCE = 1e-5

# Rows handled at once when checking a cloud: bounded memory for memory-mapped arrays.
_CHUNK = 1 << 18

# A part pose's rotation must be orthonormal to this (float32 files are fine).
_ROTATION_TOLERANCE = 1e-3

_NPZ_KEYS = tuple(
    "pc color detection segmentation part joint category joint_state joint_type hw instance family".split()
)
_GT_KEYS = ("segmentation", "part", "joint")

# The callables numpy's pickles of arrays and scalars name, taken from this numpy's own
# reductions so that both the numpy 1.x and the numpy 2.x module path resolve to them.
_RECONSTRUCT = np.empty(0).__reduce__()[0]
_SCALAR = np.float64(0).__reduce__()[0]
_PICKLE_GLOBALS = {
    ("numpy", "ndarray"): np.ndarray,
    ("numpy", "dtype"): np.dtype,
    ("numpy.core.multiarray", "_reconstruct"): _RECONSTRUCT,
    ("numpy._core.multiarray", "_reconstruct"): _RECONSTRUCT,
    ("numpy.core.multiarray", "scalar"): _SCALAR,
    ("numpy._core.multiarray", "scalar"): _SCALAR,
}


def read_scan(path: str | os.PathLike, max_points: int = MAX_POINTS, seed: int = 0) -> Scan:
    """Read one scan file (SPEC section 2) into a :class:`Scan`, camera frame, metres.

    points (N, 3) float64, N <= max_points; colors (N, 3) float64 in 0..1 or None; for ``.npz``
    also pixels (N,) int64 (row-major pixel index), hw, category and ground truth when present.
    ``seed`` fixes which points are kept when the file has more than ``max_points``.
    Raises :class:`BadInputError` naming ``path`` for any unusable file.
    """
    if int(max_points) < _MIN_POINTS:
        raise BadInputError(f"max_points must be at least {_MIN_POINTS}, got {max_points}")
    try:
        extension = _check_file(path)
        if extension == ".npy":
            return _read_npy(path, int(max_points), seed)
        if extension == ".npz":
            return _read_npz(path, int(max_points), seed)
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


def validate_points(
    points: np.ndarray, min_points: int = _MIN_POINTS, path: str | os.PathLike | None = None
) -> None:
    """Raise :class:`BadInputError` (naming ``path``) unless ``points`` is a usable cloud.

    points (N, 3) of real numbers (any int or float dtype; a memory map is fine: it is read in
    chunks), N >= min_points, all finite, not all one point, not all on one line.
    """
    path = None if path is None else str(path)
    if not isinstance(points, np.ndarray):
        points = _as_array(points, "points", path)
    _check_real_dtype(points.dtype, "points", path)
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


# ----------------------------------------------------------------------------- shared checks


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


def _as_array(value, name: str, path) -> np.ndarray:
    try:
        return np.asarray(value)
    except (ValueError, TypeError) as err:
        raise BadInputError(f"{name} is not an array ({one_line(err)})", path) from None


def _check_real_dtype(dtype: np.dtype, name: str, path) -> None:
    if dtype.kind not in "iuf":
        raise BadInputError(f"{name} has dtype {dtype}, expected real numbers (int or float)", path)


def _check_shape(array: np.ndarray, expected: tuple, name: str, path) -> None:
    """``expected`` holds ints or None (any size)."""
    if array.ndim != len(expected) or any(
        want is not None and got != want for got, want in zip(array.shape, expected)
    ):
        shown = ", ".join("N" if want is None else str(want) for want in expected)
        raise ShapeError(name, f"({shown}{',' if len(expected) == 1 else ''})", array.shape, path)


def _finite_floats(value, expected: tuple, name: str, path) -> np.ndarray:
    array = _as_array(value, name, path)
    _check_real_dtype(array.dtype, name, path)
    _check_shape(array, expected, name, path)
    array = array.astype(np.float64)
    if not np.isfinite(array).all():
        raise BadInputError(f"{name} has NaN or infinite values", path)
    return array


def _integers(value, expected: tuple, name: str, path) -> np.ndarray:
    """An int64 array from an int array or a float array holding whole numbers."""
    array = _as_array(value, name, path)
    _check_real_dtype(array.dtype, name, path)
    _check_shape(array, expected, name, path)
    if array.dtype.kind == "f" and not (np.isfinite(array) & (array == np.round(array))).all():
        raise BadInputError(f"{name} must hold whole numbers", path)
    return array.astype(np.int64)


def _strings(value, name: str, path) -> list[str]:
    array = _as_array(value, name, path)
    items = array.reshape(-1).tolist()
    if not all(isinstance(item, (str, bytes)) for item in items):
        raise BadInputError(f"{name} must hold strings, got dtype {array.dtype}", path)
    return [item.decode("utf-8", "replace") if isinstance(item, bytes) else item for item in items]


def _colors_to_unit(colors: np.ndarray, path) -> np.ndarray:
    """(N, 3) colours -> (N, 3) float64 in 0..1 (the rule is in the module docstring)."""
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


def _kept_indices(num_points: int, max_points: int, seed: int, path) -> np.ndarray | None:
    """Sorted indices of the points to keep when there are more than ``max_points``, else None."""
    if num_points <= max_points:
        return None
    warnings.warn(
        f"{path}: {num_points} object points, more than max_points={max_points}: keeping a "
        f"seeded uniform subset of {max_points} (Scan.extras['kept_indices'])",
        stacklevel=4,
    )
    return sample_indices(num_points, max_points, seed)


def _rows_float64(array: np.ndarray, kept: np.ndarray | None) -> np.ndarray:
    """Rows ``kept`` (all when None) of a possibly memory-mapped array: in-memory float64 copy."""
    if kept is None:
        return np.array(array, dtype=np.float64, order="C")
    return np.ascontiguousarray(array[kept], dtype=np.float64)


def _extras(num_points: int, kept: np.ndarray | None) -> dict:
    extras: dict = {"num_object_points": num_points}
    if kept is not None:
        extras["kept_indices"] = kept
    return extras


def _read_npy_header(fh, path, where: str) -> tuple[tuple, bool, np.dtype]:
    """(shape, fortran_order, dtype) of the .npy stream ``fh``, left at the start of its data.

    ``where`` starts the error messages: "" for a .npy file, "member 'pc.npy' " in an archive.
    """
    try:
        version = np.lib.format.read_magic(fh)
    except ValueError:
        raise BadInputError(f"{where}is not a .npy array (no NumPy header)", path) from None
    try:
        if version == (1, 0):
            return np.lib.format.read_array_header_1_0(fh)
        # versions 2.0 and 3.0 differ only in the header's text encoding
        return np.lib.format.read_array_header_2_0(fh)
    except (ValueError, TypeError, SyntaxError) as err:
        problem = f"{where}has a corrupted .npy header ({one_line(err)})"
        raise BadInputError(problem, path) from None


# ----------------------------------------------------------------------------- .npy


def _read_npy(path, max_points: int, seed: int) -> Scan:
    with open(path, "rb") as fh:
        shape, fortran_order, dtype = _read_npy_header(fh, str(path), "")
        offset = fh.tell()
    if dtype.hasobject:
        raise BadInputError(
            "holds Python objects (dtype object), expected an array of numbers", str(path)
        )
    _check_real_dtype(dtype, "the array", str(path))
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
    validate_points(array[:, :3], _MIN_POINTS, path)
    kept = _kept_indices(shape[0], max_points, seed, path)
    colors = None
    if shape[1] == 6:  # the file's dtype decides the colour range: index, do not convert
        colors = _colors_to_unit(array[:, 3:] if kept is None else array[kept, 3:], str(path))
    return Scan(
        points=_rows_float64(array[:, :3], kept),
        path=str(path),
        colors=colors,
        extras=_extras(shape[0], kept),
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
    validate_points(points, _MIN_POINTS, path)
    kept = _kept_indices(points.shape[0], max_points, seed, path)
    colors = None
    if cloud.has_colors():
        colors = _colors_to_unit(_rows_float64(np.asarray(cloud.colors), kept), str(path))
    return Scan(
        points=_rows_float64(points, kept),
        path=str(path),
        colors=colors,
        extras=_extras(points.shape[0], kept),
    )


# ----------------------------------------------------------------------------- .npz


class _RestrictedUnpickler(pickle.Unpickler):
    """Rebuilds numpy arrays, dicts, lists, strings and numbers; refuses every other global."""

    def __init__(self, file, path: str):
        super().__init__(file)
        self._path = path

    def find_class(self, module: str, name: str):
        try:
            return _PICKLE_GLOBALS[(module, name)]
        except KeyError:
            raise BadInputError(
                f"refuses to load pickled object {module}.{name}: only numpy arrays, dicts, "
                "lists, strings and numbers are allowed",
                self._path,
            ) from None


def _restricted_loads(data: bytes, path: str, member: str):
    try:
        return _RestrictedUnpickler(io.BytesIO(data), path).load()
    except BadInputError:
        raise
    except Exception as err:  # malformed pickles fail in many ways; each is a bad file
        raise BadInputError(
            f"member {member!r} holds corrupted pickled data ({type(err).__name__}: "
            f"{one_line(err)})",
            path,
        ) from None


def _read_npz_member(archive: zipfile.ZipFile, name: str, path: str):
    """One member of an npz: an ndarray, or what its pickle holds for object arrays."""
    where = f"member {name!r} "
    with archive.open(name) as fh:
        shape, fortran_order, dtype = _read_npy_header(fh, path, where)
        if dtype.hasobject:
            return _restricted_loads(fh.read(), path, name)
        needed = math.prod(shape) * dtype.itemsize
        data = fh.read(needed)
        # reading to the member's end makes zipfile check its CRC
        while fh.read(1 << 20):
            pass
    if len(data) < needed:
        raise BadInputError(
            f"{where}is truncated: {len(data)} of {needed} bytes of array data", path
        )
    return np.frombuffer(data, dtype=dtype, count=math.prod(shape)).reshape(
        shape, order="F" if fortran_order else "C"
    )


def _read_npz_fields(path: str) -> dict:
    """The SPEC section 2 keys present in the archive (plain keys win over ``arr_0``)."""
    try:
        with zipfile.ZipFile(path) as archive:
            members = {n.removesuffix(".npy"): n for n in archive.namelist() if n.endswith(".npy")}
            if "pc" in members:
                return {
                    key: _read_npz_member(archive, members[key], path)
                    for key in _NPZ_KEYS
                    if key in members
                }
            if "arr_0" not in members:
                raise BadInputError(
                    "has no 'pc' array, the one key a scan cannot lack "
                    f"(keys: {', '.join(sorted(members)) or 'none'})",
                    path,
                )
            content = _read_npz_member(archive, members["arr_0"], path)
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as err:
        raise BadInputError(
            f"is not a valid .npz archive, truncated or corrupted ({one_line(err)})", path
        ) from None
    if isinstance(content, np.ndarray) and content.dtype.hasobject and content.shape == ():
        content = content.item()
    if not isinstance(content, dict):
        raise BadInputError(
            "has no 'pc' array, and its arr_0 is not the pickled dict of the OP-Align layout", path
        )
    if "pc" not in content:
        raise BadInputError(
            "the pickled dict under arr_0 has no 'pc', the one key a scan cannot lack "
            f"(keys: {', '.join(sorted(map(str, content))) or 'none'})",
            path,
        )
    return {key: content[key] for key in _NPZ_KEYS if key in content}


def _read_npz(path, max_points: int, seed: int) -> Scan:
    return scan_from_arrays(_read_npz_fields(str(path)), str(path), max_points, seed)


def scan_from_arrays(fields: Mapping[str, Any], path: str | None = None,
                     max_points: int = MAX_POINTS, seed: int = 0) -> Scan:
    """The Scan held by SPEC section 2 arrays (``pc`` and the optional keys), e.g. a generator
    record in memory; checked exactly as a file is, errors naming ``path`` when given."""
    pc = _as_array(fields["pc"], "pc", path)
    _check_real_dtype(pc.dtype, "pc", path)
    _check_shape(pc, (None, 3), "pc", path)
    num_pixels = pc.shape[0]
    hw = _read_hw(fields, num_pixels, path)

    valid = (pc != 0).any(axis=1)
    is_object = valid
    if "detection" in fields:
        detection = _as_array(fields["detection"], "detection", path)
        if detection.dtype.kind not in "biuf":
            raise BadInputError(f"detection has dtype {detection.dtype}, expected a mask", path)
        _check_shape(detection, (num_pixels,), "detection", path)
        is_object = valid & (detection != 0)
    pixels = np.flatnonzero(is_object).astype(np.int64)
    if pixels.size == 0:
        detected = (
            f", {np.count_nonzero(detection)} detected" if "detection" in fields else ""
        )
        raise BadInputError(
            f"has no object points ({num_pixels} pixels, {np.count_nonzero(valid)} with nonzero "
            f"xyz{detected})",
            path,
        )
    validate_points(pc[pixels], _MIN_POINTS, path)
    kept = _kept_indices(pixels.size, max_points, seed, path)
    extras = {**_extras(pixels.size, kept), "mask": "detection" in fields}
    if "instance" in fields:  # the generator's object instance id
        extras["instance"] = int(_integers(fields["instance"], (), "instance", path))
    if "family" in fields:  # the generator's shape family of that instance
        extras["family"] = " ".join(_strings(fields["family"], "family", path))
    if kept is not None:
        pixels = pixels[kept]

    colors = None
    if "color" in fields:
        color = _as_array(fields["color"], "color", path)
        _check_shape(color, (num_pixels, 3), "color", path)
        colors = _colors_to_unit(color[pixels], path)
    return Scan(
        points=np.ascontiguousarray(pc[pixels], dtype=np.float64),
        path=path,
        colors=colors,
        pixels=pixels,
        hw=hw,
        category=_read_category(fields, path),
        gt=_read_ground_truth(fields, pixels, num_pixels, path),
        extras=extras,
    )


def _read_hw(fields: dict, num_pixels: int, path: str) -> tuple[int, int] | None:
    if "hw" not in fields:
        return None
    height, width = _integers(fields["hw"], (2,), "hw", path).tolist()
    if height <= 0 or width <= 0 or height * width != num_pixels:
        raise BadInputError(
            f"hw says {height} x {width} pixels but pc has {num_pixels} rows", path
        )
    return height, width


def _read_category(fields: dict, path: str) -> str | None:
    if "category" not in fields:
        return None
    names = _strings(fields["category"], "category", path)
    if len(names) != 1:
        raise BadInputError(f"category must be one name, got {len(names)}", path)
    try:
        return get_category(names[0].strip().lower()).name
    except BadInputError as err:
        raise BadInputError(err.problem, path) from None


def _read_ground_truth(
    fields: dict, pixels: np.ndarray, num_pixels: int, path: str
) -> GroundTruth | None:
    """GT of the object points ``pixels`` when the file has every GT key, else None."""
    present = [key for key in _GT_KEYS if key in fields]
    if not present:
        return None
    if len(present) < len(_GT_KEYS):
        missing = [key for key in _GT_KEYS if key not in fields]
        warnings.warn(
            f"{path}: has {', '.join(present)} but no {', '.join(missing)}: ground truth ignored",
            stacklevel=4,
        )
        return None

    segmentation = _integers(fields["segmentation"], (num_pixels,), "segmentation", path)
    part = _finite_floats(fields["part"], (None, 15), "part", path)
    joint = _finite_floats(fields["joint"], (None, 6), "joint", path)
    num_parts, num_joints = part.shape[0], joint.shape[0]
    if num_parts == 0:
        raise BadInputError("part has no rows", path)
    if segmentation.min() < 0:
        raise BadInputError("segmentation must be >= 0 (0 = background)", path)
    labels = segmentation[pixels] - 1
    if labels.max() >= num_parts:
        raise BadInputError(
            f"segmentation holds part label {labels.max() + 1} but part has {num_parts} rows",
            path,
        )

    rotations = part[:, :9].reshape(num_parts, 3, 3)
    for p, R in enumerate(rotations):
        if np.abs(R @ R.T - np.eye(3)).max() > _ROTATION_TOLERANCE or np.linalg.det(R) <= 0:
            raise BadInputError(f"part {p}'s rotation is not a proper rotation matrix", path)
    scales = part[:, 12:15]
    if (scales < 0).any():
        raise BadInputError("part scales must be >= 0", path)

    directions = joint[:, 3:6]
    lengths = np.linalg.norm(directions, axis=1)
    if (lengths < 1e-12).any():
        raise BadInputError(f"joint {int(np.argmin(lengths))} has a zero direction", path)

    states = None
    if "joint_state" in fields:
        states = _finite_floats(fields["joint_state"], (num_joints,), "joint_state", path)
    types = None
    if "joint_type" in fields:
        types = tuple(_strings(fields["joint_type"], "joint_type", path))
        if len(types) != num_joints or any(t not in JOINT_TYPES for t in types):
            raise BadInputError(
                f"joint_type must list {num_joints} of {', '.join(JOINT_TYPES)}, got {list(types)}",
                path,
            )
    return GroundTruth(
        labels=labels,
        part_rotations=rotations,
        part_translations=part[:, 9:12].copy(),
        part_scales=scales.copy(),
        joint_pivots=joint[:, :3].copy(),
        joint_directions=directions / lengths[:, None],
        joint_states=states,
        joint_types=types,
    )
