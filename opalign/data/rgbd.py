"""RGB-D frames: a depth image, a pinhole camera and an optional mask and colour image, as a Scan.

Camera frame: OpenCV (x right, y down, z forward), metres, as every scan (SPEC section 1). Pixel
(u, v) with depth z (metres) is the point ((u - cx) z / fx, (v - cy) z / fy, z); Open3D's
``RGBDImage`` and ``PinholeCameraIntrinsic`` do the projection. Images are (H, W) arrays, row v,
column u; pixel indices are row-major, v * W + u, as in the OP-Align ``.npz`` layout.

Inputs:
- depth: 16-bit single-channel image (a PNG), ``depth / depth_scale`` metres; 0 = no return.
  ``depth_scale`` is 1000 for millimetres, the common RGB-D convention.
- intrinsics: a JSON object, either ``{fx, fy, cx, cy, width, height}`` (pixels), or Open3D's own
  ``{width, height, intrinsic_matrix}`` with the 3 x 3 matrix column-major, as
  ``o3d.io.write_pinhole_camera_intrinsic`` writes it. Other keys are refused: a key this
  module would ignore (a distortion model, say) would change the points silently.
- mask: 8-bit single-channel image, nonzero = object; or, with ``mask_id`` K, an 8- or 16-bit
  instance-id image whose pixels equal to K are the object.
- rgb: 8-bit colour image (3 channels, or 4 with an alpha that is dropped).

Every problem raises :class:`BadInputError` naming the file and the problem in one line.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from ..errors import BadInputError, ShapeError, one_line
from .io import _output_captured, validate_points
from .scan import Scan

__all__ = ["DEPTH_SCALE", "cloud_from_depth", "intrinsics_from_fields", "intrinsics_from_json",
           "read_depth", "read_frame", "read_mask", "read_rgb"]

#: Depth units per metre of a depth image by default: millimetres.
DEPTH_SCALE = 1000.0

_PLAIN_KEYS = ("fx", "fy", "cx", "cy", "width", "height")
_OPEN3D_KEYS = ("width", "height", "intrinsic_matrix")


def intrinsics_from_json(path: str | os.PathLike):
    """The pinhole camera a JSON file describes (module docstring) as an Open3D
    ``PinholeCameraIntrinsic``; BadInputError naming ``path`` if it cannot be read or used."""
    text = _read_text(path)
    try:
        fields = json.loads(text)
    except json.JSONDecodeError as err:
        raise BadInputError(f"is not valid JSON ({one_line(err)})", str(path)) from None
    return intrinsics_from_fields(fields, str(path))


def intrinsics_from_fields(fields, path: str | None = None):
    """An Open3D ``PinholeCameraIntrinsic`` from a dict in either JSON layout (module docstring).

    fx, fy > 0 and width, height > 0 whole numbers; the Open3D layout's matrix must be a pinhole
    one: no skew, last row (0, 0, 1). Errors name ``path`` when given.
    """
    import open3d as o3d

    if not isinstance(fields, dict):
        raise BadInputError(f"expected a JSON object of camera intrinsics, got {type(fields).__name__}", path)
    known = _OPEN3D_KEYS if "intrinsic_matrix" in fields else _PLAIN_KEYS
    unknown = sorted(set(fields) - set(known))
    if unknown:
        raise BadInputError(f"unknown intrinsics key {unknown[0]!r}; expected {', '.join(_PLAIN_KEYS)} "
                            f"(or Open3D's {', '.join(_OPEN3D_KEYS)})", path)
    missing = [key for key in known if key not in fields]
    if missing:
        raise BadInputError(f"intrinsics lack the key {missing[0]!r} (expected {', '.join(known)})", path)
    width, height = (_whole_positive(fields[key], key, path) for key in ("width", "height"))
    if known is _OPEN3D_KEYS:
        values = fields["intrinsic_matrix"]
        if not isinstance(values, list) or len(values) != 9:
            raise BadInputError(f"intrinsic_matrix must be a list of 9 numbers, got {one_line(values, 60)}", path)
        matrix = np.array([_number(v, "intrinsic_matrix", path) for v in values]).reshape(3, 3).T  # column-major
        if matrix[0, 1] != 0 or matrix[1, 0] != 0 or np.any(matrix[2] != [0.0, 0.0, 1.0]):
            raise BadInputError("intrinsic_matrix is not a pinhole camera's (skew, or last row not 0 0 1)", path)
        fx, fy, cx, cy = matrix[0, 0], matrix[1, 1], matrix[0, 2], matrix[1, 2]
    else:
        fx, fy, cx, cy = (_number(fields[key], key, path) for key in ("fx", "fy", "cx", "cy"))
    for name, value in (("fx", fx), ("fy", fy)):
        if not value > 0:
            raise BadInputError(f"{name} must be > 0, got {value:g}", path)
    return o3d.camera.PinholeCameraIntrinsic(width, height, float(fx), float(fy), float(cx), float(cy))


def cloud_from_depth(depth: np.ndarray, intrinsics, mask: np.ndarray | None = None,
                     depth_scale: float = DEPTH_SCALE, rgb: np.ndarray | None = None,
                     path: str | None = None) -> Scan:
    """The object points of a depth image: the pixels with a depth, and with ``mask`` where given.

    depth       (H, W) uint16, in units of 1 / ``depth_scale`` metres; 0 = no return
    intrinsics  an Open3D ``PinholeCameraIntrinsic`` of width W and height H
    mask        (H, W) bool, True = object, or None (every pixel with a depth)
    rgb         (H, W, 3) uint8, or None
    Returns a Scan: points (N, 3) float64 camera frame metres, colors (N, 3) float64 0..1 or None,
    pixels (N,) int64 row-major, hw (H, W), ``path`` as given; ``extras["mask"]`` says whether a
    mask chose the points (then a crop leaves them as they are). BadInputError (naming ``path``)
    on a shape mismatch, or when no pixel is left.
    """
    import open3d as o3d

    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ShapeError("depth", "(H, W)", depth.shape, path)
    _check_dtype(depth, np.uint16, "depth", path)
    height, width = depth.shape
    if (intrinsics.height, intrinsics.width) != (height, width):
        raise BadInputError(f"the intrinsics are for {intrinsics.width} x {intrinsics.height} pixels, "
                            f"the depth image has {width} x {height}", path)
    if not (math.isfinite(depth_scale) and depth_scale > 0):
        raise BadInputError(f"depth scale must be a number > 0, got {depth_scale:g}", path)
    image = o3d.geometry.Image(np.ascontiguousarray(depth))
    # The depth truncation is Open3D's far limit; every return the sensor gave is kept.
    far = float(np.iinfo(np.uint16).max) / depth_scale + 1.0
    if rgb is not None:
        rgb = np.asarray(rgb)
        if rgb.shape != (height, width, 3):
            raise ShapeError("rgb", f"({height}, {width}, 3)", rgb.shape, path)
        _check_dtype(rgb, np.uint8, "rgb", path)
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray(rgb)), image, depth_scale=depth_scale, depth_trunc=far,
            convert_rgb_to_intensity=False)
        cloud = o3d.geometry.PointCloud.create_from_rgbd_image(rgbd, intrinsics, project_valid_depth_only=False)
    else:
        cloud = o3d.geometry.PointCloud.create_from_depth_image(
            image, intrinsics, depth_scale=depth_scale, depth_trunc=far, project_valid_depth_only=False)
    points = np.asarray(cloud.points)  # (H*W, 3), NaN where the depth is 0
    selected = depth.reshape(-1) > 0
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (height, width):
            raise ShapeError("mask", f"({height}, {width})", mask.shape, path)
        selected &= mask.reshape(-1)
    pixels = np.flatnonzero(selected).astype(np.int64)
    if pixels.size == 0:
        raise BadInputError("no pixel has a depth" + (" inside the mask" if mask is not None else ""), path)
    kept = np.ascontiguousarray(points[pixels], dtype=np.float64)
    validate_points(kept, path=path)
    return Scan(
        points=kept,
        path=path,
        colors=None if rgb is None else np.ascontiguousarray(np.asarray(cloud.colors)[pixels], dtype=np.float64),
        pixels=pixels,
        hw=(height, width),
        extras={"num_object_points": int(pixels.size), "mask": mask is not None},
    )


def read_depth(path: str | os.PathLike) -> np.ndarray:
    """(H, W) uint16: a depth image file; BadInputError for an 8-bit, colour or unreadable one."""
    image = _read_image(path)
    if image.ndim != 2:
        raise BadInputError(f"is a {image.shape[2]}-channel image; a depth image has one channel "
                            "(16-bit PNG)", str(path))
    if image.dtype != np.uint16:
        raise BadInputError(f"is a {8 * image.dtype.itemsize}-bit image; a depth image is 16-bit "
                            "(depth units of 1 / --depth-scale metres)", str(path))
    if not image.any():
        raise BadInputError("has no pixel with a depth (every pixel is 0)", str(path))
    return image


def read_mask(path: str | os.PathLike, mask_id: int | None = None) -> np.ndarray:
    """(H, W) bool: an object mask file (nonzero pixels), or its pixels equal to ``mask_id`` in
    an instance-id image; BadInputError when it selects no pixel or is not a one-channel image."""
    image = _read_image(path)
    if image.ndim != 2:
        raise BadInputError(f"is a {image.shape[2]}-channel image; a mask has one channel", str(path))
    if mask_id is None:
        if image.dtype != np.uint8:
            raise BadInputError(f"is a {8 * image.dtype.itemsize}-bit image; an object mask is 8-bit "
                                "(an instance-id image needs --mask-id)", str(path))
        mask = image != 0
        if not mask.any():
            raise BadInputError("selects no pixel (every pixel is 0)", str(path))
        return mask
    mask = image == mask_id
    if not mask.any():
        ids = np.unique(image)
        shown = ", ".join(map(str, ids[:10])) + (", ..." if ids.size > 10 else "")
        raise BadInputError(f"has no pixel of id {mask_id} (ids in it: {shown})", str(path))
    return mask


def read_rgb(path: str | os.PathLike) -> np.ndarray:
    """(H, W, 3) uint8: a colour image file (an alpha channel is dropped)."""
    image = _read_image(path)
    if image.ndim != 3 or image.shape[2] not in (3, 4) or image.dtype != np.uint8:
        channels = 1 if image.ndim == 2 else image.shape[2]
        raise BadInputError(f"is a {channels}-channel {8 * image.dtype.itemsize}-bit image; a colour image "
                            "is 8-bit RGB", str(path))
    return np.ascontiguousarray(image[:, :, :3])


def read_frame(depth: str | os.PathLike, intrinsics: str | os.PathLike, mask: str | os.PathLike | None = None,
               mask_id: int | None = None, rgb: str | os.PathLike | None = None,
               depth_scale: float = DEPTH_SCALE) -> Scan:
    """The Scan of an RGB-D frame's files (:func:`cloud_from_depth`), path = the depth file's.

    Every image must have the size the intrinsics give; an error names the file that does not.
    """
    if mask_id is not None and mask is None:
        raise BadInputError("--mask-id chooses an instance in a mask: give --mask too")
    if mask_id is not None and mask_id < 0:
        raise BadInputError(f"--mask-id must be >= 0, got {mask_id}")
    camera = intrinsics_from_json(intrinsics)
    depth_image = read_depth(depth)
    height, width = depth_image.shape
    if (camera.height, camera.width) != (height, width):
        raise BadInputError(f"is for {camera.width} x {camera.height} pixels, but the depth image {depth} "
                            f"has {width} x {height}", str(intrinsics))
    images = {}
    for name, file, reader in (("mask", mask, lambda p: read_mask(p, mask_id)), ("rgb", rgb, read_rgb)):
        if file is None:
            continue
        images[name] = reader(file)
        if images[name].shape[:2] != (height, width):
            got_h, got_w = images[name].shape[:2]
            raise BadInputError(f"has {got_w} x {got_h} pixels, but the depth image {depth} has "
                                f"{width} x {height}", str(file))
    if "mask" in images and not (images["mask"] & (depth_image > 0)).any():
        raise BadInputError(f"selects {int(images['mask'].sum())} pixels, none with a depth in {depth}", str(mask))
    return cloud_from_depth(depth_image, camera, images.get("mask"), depth_scale, images.get("rgb"), str(depth))


# ----------------------------------------------------------------------------- helpers


def _read_text(path) -> str:
    file = Path(path)
    if not file.is_file():
        raise BadInputError("is a directory, expected a file" if file.is_dir() else "no such file", str(path))
    try:
        return file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise BadInputError(f"cannot be read ({one_line(err)})", str(path)) from None


def _read_image(path) -> np.ndarray:
    """(H, W) or (H, W, C) array of an image file Open3D reads (PNG, JPEG)."""
    import open3d as o3d

    file = Path(path)
    if not file.is_file():
        raise BadInputError("is a directory, expected an image" if file.is_dir() else "no such file", str(path))
    # Open3D reports a failed read only by printing it: the lines become the message.
    with _output_captured() as messages:
        image = o3d.io.read_image(str(path))
    if image.is_empty():
        said = "; ".join(m.removeprefix("[Open3D WARNING]").strip() for m in messages)
        raise BadInputError(f"is not a readable PNG or JPEG image{f' ({said})' if said else ''}", str(path))
    return np.array(image)


def _check_dtype(array: np.ndarray, dtype, name: str, path) -> None:
    if array.dtype != dtype:
        raise BadInputError(f"{name} has dtype {array.dtype}, expected {np.dtype(dtype)}", path)


def _number(value, name: str, path) -> float:
    """A JSON number as a finite float; BadInputError for anything else (true and false too)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise BadInputError(f"{name} must be a finite number, got {one_line(json.dumps(value), 60)}", path)
    return float(value)


def _whole_positive(value, name: str, path) -> int:
    number = _number(value, name, path)
    if number != int(number) or number < 1:
        raise BadInputError(f"{name} must be a whole number >= 1, got {value!r}", path)
    return int(number)
