"""The conformance checks every registered method must pass; plugin authors run them too.

    from opalign.testing import check_method
    check_method(MyMethod, train_scans, test_scans)

Each check is a small named function raising ``AssertionError`` with a message saying what is
wrong; :func:`check_method` runs them all and returns the names that passed.
"""

from __future__ import annotations

import os
import tempfile
from typing import Callable, Sequence

import numpy as np

from .categories import get_category
from .data.scan import Scan
from .errors import BadInputError
from .methods.base import Method
from .prediction import Prediction


def _fail(check: str, message: str) -> None:
    raise AssertionError(f"{check}: {message}")


def check_unfitted_predict_raises(method: Method, scans: Sequence[Scan]) -> None:
    """``predict`` before ``fit``/``load`` raises a BadInputError, not an obscure crash."""
    try:
        method.predict(scans[0].points)
    except BadInputError:
        return
    except Exception as err:
        _fail("unfitted", f"raised {type(err).__name__} instead of BadInputError: {err}")
    _fail("unfitted", "predict on an unfitted method returned instead of raising")


def check_prediction_structure(pred: Prediction, method: Method, points: np.ndarray) -> None:
    """Shapes, proper rotations, unit directions, labels per input point, category layout."""
    cat = get_category(method.category)
    if pred.category != method.category:
        _fail("structure", f"category {pred.category!r} != {method.category!r}")
    if pred.method != method.name:
        _fail("structure", f"method field {pred.method!r} != registered name {method.name!r}")
    if [p.label for p in pred.parts] != list(range(cat.num_parts)):
        _fail("structure", f"parts must be labels 0..{cat.num_parts - 1} in order")
    for p in pred.parts:
        R, t = np.asarray(p.rotation), np.asarray(p.translation)
        if R.shape != (3, 3) or t.shape != (3,):
            _fail("structure", f"part {p.label}: rotation {R.shape}, translation {t.shape}")
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
            _fail("structure", f"part {p.label}: non-finite pose")
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-5) or abs(np.linalg.det(R) - 1) > 1e-5:
            _fail("structure", f"part {p.label}: rotation is not proper (det {np.linalg.det(R):.6f})")
    expected = [(j.parent, j.child, j.type) for j in cat.joints]
    got = [(j.parent, j.child, j.type) for j in pred.joints]
    if got != expected:
        _fail("structure", f"joints {got} != category joints {expected}")
    for j in pred.joints:
        d = np.asarray(j.direction)
        if d.shape != (3,) or abs(np.linalg.norm(d) - 1) > 1e-5:
            _fail("structure", f"joint {j.parent}->{j.child}: direction is not a unit 3-vector")
        if np.asarray(j.pivot).shape != (3,) or not np.all(np.isfinite(j.pivot)):
            _fail("structure", f"joint {j.parent}->{j.child}: pivot is not a finite 3-vector")
        if not np.isfinite(j.state):
            _fail("structure", f"joint {j.parent}->{j.child}: non-finite state")
    seg = np.asarray(pred.segmentation)
    if seg.shape != (points.shape[0],):
        _fail("structure", f"segmentation shape {seg.shape}, expected ({points.shape[0]},)")
    if not np.issubdtype(seg.dtype, np.integer) or seg.min() < 0 or seg.max() >= cat.num_parts:
        _fail("structure", "segmentation labels must be integers in 0..P-1")
    if "total" not in pred.timing_ms:
        _fail("structure", "timing_ms must hold 'total'")


def check_json_round_trip(pred: Prediction) -> None:
    """to_json -> from_json gives back the same numbers and labels."""
    back = Prediction.from_json(pred.to_json())
    if not np.array_equal(back.segmentation, pred.segmentation):
        _fail("json", "segmentation changed in a JSON round trip")
    for a, b in zip(back.parts, pred.parts):
        if not (np.allclose(a.rotation, b.rotation) and np.allclose(a.translation, b.translation)):
            _fail("json", f"part {a.label} pose changed in a JSON round trip")
    if back.to_dict() != pred.to_dict():
        _fail("json", "to_dict differs after a JSON round trip")


def check_deterministic(method: Method, points: np.ndarray, first: Prediction) -> None:
    """Predicting twice on the same points gives the same result; the input is not mutated."""
    before = points.copy()
    again = method.predict(points)
    if not np.array_equal(points, before):
        _fail("deterministic", "predict mutated its input array")
    a, b = first.to_dict(), again.to_dict()
    a.pop("timing_ms"), b.pop("timing_ms")
    if a != b:
        _fail("deterministic", "two predictions on the same points differ")


def check_save_load(method: Method, points: np.ndarray, first: Prediction) -> None:
    """save -> load gives a method that predicts the same thing."""
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "model")
        method.save(path)
        leftovers = [f for f in os.listdir(tmp) if f.endswith(".tmp")]
        if leftovers:
            _fail("save/load", f"save left temporary files {leftovers}")
        loaded = type(method).load(path)
    a, b = first.to_dict(), loaded.predict(points).to_dict()
    a.pop("timing_ms"), b.pop("timing_ms")
    if a != b:
        _fail("save/load", "the loaded method predicts differently")


def check_bad_points_raise(method: Method, points: np.ndarray) -> None:
    """NaN, too few points and wrong shapes raise BadInputError."""
    bad = {
        "NaN coordinates": np.where(np.arange(points.shape[0])[:, None] == 0, np.nan, points),
        "too few points": points[: max(1, method.min_points - 1)],
        "wrong shape": points[:, :2],
    }
    for what, arr in bad.items():
        try:
            method.predict(arr)
        except BadInputError:
            continue
        except Exception as err:
            _fail("bad input", f"{what}: raised {type(err).__name__} instead of BadInputError")
        _fail("bad input", f"{what}: predict returned instead of raising")


def check_method(
    cls: type,
    train_scans: Sequence[Scan],
    test_scans: Sequence[Scan],
    make: Callable[[str], Method] | None = None,
) -> list[str]:
    """Run every conformance check on method class ``cls``; returns the names that passed.

    train_scans / test_scans: scans of one category (``scan.category`` set), with GT for
    training. ``make(category)`` builds an unfitted instance (default ``cls(category)``).
    """
    if not (isinstance(cls, type) and issubclass(cls, Method)):
        raise AssertionError(f"{cls!r} is not a subclass of opalign.methods.base.Method")
    if not cls.name:
        raise AssertionError(f"{cls.__name__} has no `name`")
    category = train_scans[0].category
    make = make or cls
    passed = []
    check_unfitted_predict_raises(make(category), test_scans)
    passed.append("unfitted")
    method = make(category)
    if method.fit(train_scans) is not method:
        raise AssertionError("fit: must return self")
    passed.append("fit returns self")
    for scan in test_scans:
        points = np.array(scan.points)
        pred = method.predict(points)
        check_prediction_structure(pred, method, points)
        check_json_round_trip(pred)
        check_deterministic(method, points, pred)
    passed += ["structure", "json", "deterministic"]
    points = np.array(test_scans[0].points)
    check_save_load(method, points, method.predict(points))
    passed.append("save/load")
    check_bad_points_raise(method, points)
    passed.append("bad input")
    return passed
