"""From a scan to a prediction: read, predict, stamp the scan's path and timing."""

from __future__ import annotations

import time

from .data.io import read_scan
from .data.scan import Scan
from .errors import BadInputError
from .methods.base import Method
from .prediction import Prediction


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


def predict_file(method: Method, path: str, with_points: bool = False):
    """Predict one scan file with a fitted method; BadInputError naming ``path`` if unusable.

    The prediction is in the scan's frame and units, one label per object point read. With
    ``with_points``, returns ``(prediction, points (N, 3) float64)``.
    """
    start = time.perf_counter()
    scan = read_scan(path)
    read_ms = (time.perf_counter() - start) * 1e3
    pred = predict_scan(method, scan)
    pred.timing_ms = {"read": read_ms, **pred.timing_ms}
    pred.timing_ms["total"] = (time.perf_counter() - start) * 1e3
    return (pred, scan.points) if with_points else pred
