"""A generated scan as the files of an RGB-D camera: depth PNG, mask PNG, colour PNG, intrinsics.

The files are what :func:`opalign.data.rgbd.read_frame` reads: depth 16-bit in units of
1 / ``depth_scale`` metres (millimetres by default, 0 = no return), mask 8-bit (255 = the
detector's object pixels), colour 8-bit RGB, and the camera of :mod:`.render` as
``{fx, fy, cx, cy, width, height}``. The depth is the ``pc`` z rounded to whole units, so the
points read back lie within half a unit of the scan's along each camera ray.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ...errors import BadInputError
from ...files import atomic_output, check_writable
from . import render

__all__ = ["FRAME_FILES", "frame_images", "write_frame"]

#: The file names :func:`write_frame` writes in its folder.
FRAME_FILES = {"depth": "depth.png", "mask": "mask.png", "rgb": "rgb.png", "intrinsics": "intrinsics.json"}


def frame_images(record: dict, depth_scale: float = 1000.0) -> dict:
    """The images of a generator record (:func:`opalign.data.generate.generate_scan`).

    Returns depth (H, W) uint16, mask (H, W) uint8 (0 or 255, from ``detection``), rgb
    (H, W, 3) uint8 and intrinsics (a dict of fx, fy, cx, cy, width, height).
    """
    z = np.asarray(record["pc"], dtype=np.float64)[:, 2] * depth_scale
    if z.max() > np.iinfo(np.uint16).max:
        raise BadInputError(f"a depth of {z.max() / depth_scale:.2f} m does not fit 16 bits at scale {depth_scale:g}")
    shape = (render.H, render.W)
    return {
        "depth": np.rint(z).astype(np.uint16).reshape(shape),
        "mask": np.where(np.asarray(record["detection"]) != 0, 255, 0).astype(np.uint8).reshape(shape),
        "rgb": np.asarray(record["color"], dtype=np.uint8).reshape(*shape, 3),
        "intrinsics": {"fx": render.FX, "fy": render.FY, "cx": render.CX, "cy": render.CY,
                       "width": render.W, "height": render.H},
    }


def write_frame(record: dict, folder: str | os.PathLike, depth_scale: float = 1000.0) -> dict[str, Path]:
    """Write :func:`frame_images` into ``folder`` (created if missing) under :data:`FRAME_FILES`
    names, each file atomically; returns {"depth", "mask", "rgb", "intrinsics"} -> path."""
    import open3d as o3d

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    images = frame_images(record, depth_scale)
    paths = {key: folder / name for key, name in FRAME_FILES.items()}
    for key in ("depth", "mask", "rgb"):
        # Open3D writes to a name: a temporary one beside the target, renamed once whole.
        target = check_writable(paths[key])
        tmp = target.with_name(f".{target.stem}.tmp{target.suffix}")
        try:
            if not o3d.io.write_image(str(tmp), o3d.geometry.Image(np.ascontiguousarray(images[key]))):
                raise BadInputError("could not be written", str(target))
            os.replace(tmp, target)
        finally:
            tmp.unlink(missing_ok=True)
    with atomic_output(paths["intrinsics"], "w") as fh:
        json.dump(images["intrinsics"], fh, indent=1)
    return paths
