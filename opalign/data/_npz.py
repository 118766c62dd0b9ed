"""The ``.npz`` layout of SPEC section 2 (the OP-Align real-world dataset's), read into a
:class:`Scan`; and the ``.npy`` header, which a ``.npz``'s members and a ``.npy`` file share.

Plain keys or one pickled dict under ``arr_0``; the pickle is read by a restricted unpickler
(the rule is in :mod:`opalign.data.io`'s docstring). Camera frame (OpenCV), metres.
"""

from __future__ import annotations

import io
import math
import pickle
import warnings
import zipfile
import zlib
from typing import Any, Mapping

import numpy as np

from ..categories import JOINT_TYPES, get_category
from ..errors import BadInputError, one_line
from . import _checks
from ._checks import MAX_POINTS, MIN_POINTS, validate_points
from .scan import GroundTruth, Scan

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


def read_npy_header(fh, path, where: str) -> tuple[tuple, bool, np.dtype]:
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


def read_npz_member(archive: zipfile.ZipFile, name: str, path: str):
    """One member of an npz: an ndarray, or what its pickle holds for object arrays."""
    where = f"member {name!r} "
    with archive.open(name) as fh:
        shape, fortran_order, dtype = read_npy_header(fh, path, where)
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


def read_npz_fields(path: str) -> dict:
    """The SPEC section 2 keys present in the archive (plain keys win over ``arr_0``)."""
    try:
        with zipfile.ZipFile(path) as archive:
            members = {n.removesuffix(".npy"): n for n in archive.namelist() if n.endswith(".npy")}
            if "pc" in members:
                return {
                    key: read_npz_member(archive, members[key], path)
                    for key in _NPZ_KEYS
                    if key in members
                }
            if "arr_0" not in members:
                raise BadInputError(
                    "has no 'pc' array, the one key a scan cannot lack "
                    f"(keys: {', '.join(sorted(members)) or 'none'})",
                    path,
                )
            content = read_npz_member(archive, members["arr_0"], path)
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


def read_npz(path, max_points: int, seed: int) -> Scan:
    return scan_from_arrays(read_npz_fields(str(path)), str(path), max_points, seed)


def scan_from_arrays(fields: Mapping[str, Any], path: str | None = None,
                     max_points: int = MAX_POINTS, seed: int = 0) -> Scan:
    """The Scan held by SPEC section 2 arrays (``pc`` and the optional keys), e.g. a generator
    record in memory; checked exactly as a file is, errors naming ``path`` when given."""
    pc = _checks.as_array(fields["pc"], "pc", path)
    _checks.check_real_dtype(pc.dtype, "pc", path)
    _checks.check_shape(pc, (None, 3), "pc", path)
    num_pixels = pc.shape[0]
    hw = _read_hw(fields, num_pixels, path)

    valid = (pc != 0).any(axis=1)
    is_object = valid
    if "detection" in fields:
        detection = _checks.as_array(fields["detection"], "detection", path)
        if detection.dtype.kind not in "biuf":
            raise BadInputError(f"detection has dtype {detection.dtype}, expected a mask", path)
        _checks.check_shape(detection, (num_pixels,), "detection", path)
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
    validate_points(pc[pixels], MIN_POINTS, path)
    kept = _checks.kept_indices(pixels.size, max_points, seed, path)
    extras = {**_checks.extras(pixels.size, kept), "mask": "detection" in fields}
    if "instance" in fields:  # the generator's object instance id
        extras["instance"] = int(_checks.integers(fields["instance"], (), "instance", path))
    if "family" in fields:  # the generator's shape family of that instance
        extras["family"] = " ".join(_checks.strings(fields["family"], "family", path))
    if kept is not None:
        pixels = pixels[kept]

    colors = None
    if "color" in fields:
        color = _checks.as_array(fields["color"], "color", path)
        _checks.check_shape(color, (num_pixels, 3), "color", path)
        colors = _checks.colors_to_unit(color[pixels], path)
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
    height, width = _checks.integers(fields["hw"], (2,), "hw", path).tolist()
    if height <= 0 or width <= 0 or height * width != num_pixels:
        raise BadInputError(
            f"hw says {height} x {width} pixels but pc has {num_pixels} rows", path
        )
    return height, width


def _read_category(fields: dict, path: str) -> str | None:
    if "category" not in fields:
        return None
    names = _checks.strings(fields["category"], "category", path)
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

    segmentation = _checks.integers(fields["segmentation"], (num_pixels,), "segmentation", path)
    part = _checks.finite_floats(fields["part"], (None, 15), "part", path)
    joint = _checks.finite_floats(fields["joint"], (None, 6), "joint", path)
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
        states = _checks.finite_floats(fields["joint_state"], (num_joints,), "joint_state", path)
    types = None
    if "joint_type" in fields:
        types = tuple(_checks.strings(fields["joint_type"], "joint_type", path))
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
