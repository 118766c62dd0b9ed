"""From a scan to a prediction: read, crop a scene where asked, predict, stamp the scan's path and timing."""

from __future__ import annotations

import time

from .data.crop import CropConfig, crop_scan
from .data.io import read_scan
from .data.rgbd import DEPTH_SCALE, read_frame
from .data.scan import Scan
from .errors import BadInputError
from .methods.base import Method
from .prediction import Prediction

#: The crop report of a scan whose own mask chose its points (a crop leaves it as it is).
MASKED = {"skipped": "the scan's own mask chose its points"}


def predict_scan(method: Method, scan: Scan) -> Prediction:
    """``method.predict`` on the scan's points, stamped with its path; the method's bad-input
    errors (too few points for it, say) name the scan's file."""
    try:
        pred = method.predict(scan.points)
    except BadInputError as err:
        if err.path is None and scan.path is not None:
            raise BadInputError(err.problem, scan.path) from None
        raise
    pred.scan = scan.path
    return pred


def predict_file(method: Method, path: str, with_points: bool = False, crop: CropConfig | None = None):
    """Predict one scan file with a fitted method; BadInputError naming ``path`` if unusable.

    The prediction is in the scan's frame and units, one label per object point read. With
    ``crop``, a scene is first cut down to its object (:func:`opalign.data.crop.crop_scan`;
    not an ``.npz`` whose ``detection`` mask chose the points) and ``pred.crop`` says what was
    kept. With ``with_points``, returns ``(prediction, points (N, 3) float64)``, the points
    the labels belong to.
    """
    start = time.perf_counter()
    return _predicted(method, read_scan(path), start, with_points, crop)


def predict_frame(method: Method, depth: str, intrinsics: str, mask: str | None = None, mask_id: int | None = None,
                  rgb: str | None = None, depth_scale: float = DEPTH_SCALE, with_points: bool = False,
                  crop: CropConfig | None = None):
    """Predict one RGB-D frame's files (:func:`opalign.data.rgbd.read_frame`) as
    :func:`predict_file` predicts a scan file; ``pred.scan`` is the depth image's path."""
    start = time.perf_counter()
    return _predicted(method, read_frame(depth, intrinsics, mask, mask_id, rgb, depth_scale), start, with_points, crop)


def _predicted(method: Method, scan: Scan, start: float, with_points: bool, crop: CropConfig | None):
    timing = {"read": (time.perf_counter() - start) * 1e3}
    report = None
    if crop is not None and scan.extras.get("mask"):
        report = dict(MASKED)
    elif crop is not None:
        scan, result = crop_scan(scan, crop)
        report = result.summary()
        timing["crop"] = (time.perf_counter() - start) * 1e3 - timing["read"]
    pred = predict_scan(method, scan)
    pred.crop = report
    pred.timing_ms = {**timing, **pred.timing_ms}
    pred.timing_ms["total"] = (time.perf_counter() - start) * 1e3
    return (pred, scan.points) if with_points else pred
