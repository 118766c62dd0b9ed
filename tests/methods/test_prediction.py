"""Prediction <-> SPEC section 3 JSON."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from opalign.errors import BadInputError
from opalign.prediction import JointEstimate, PartPose, Prediction


def make_prediction(seed: int, n: int) -> Prediction:
    rng = np.random.default_rng(seed)
    rots = Rotation.random(2, random_state=seed).as_matrix()
    d = rng.normal(size=3)
    return Prediction(
        category="laptop",
        method="test",
        parts=[PartPose(i, name, rots[i], rng.normal(size=3)) for i, name in enumerate(["base", "lid"])],
        joints=[JointEstimate(0, 1, "revolute", rng.normal(size=3), d / np.linalg.norm(d), 0.7)],
        segmentation=rng.integers(0, 2, size=n),
        timing_ms={"total": 1.5},
        scan="a.ply",
    )


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 300))
def test_json_round_trip_is_exact(seed, n):
    pred = make_prediction(seed, n)
    back = Prediction.from_json(pred.to_json())
    assert back.to_dict() == pred.to_dict()
    assert np.array_equal(back.parts[1].rotation, pred.parts[1].rotation)


def test_json_has_the_spec_keys_and_types():
    obj = json.loads(make_prediction(0, 5).to_json())
    assert list(obj) == ["scan", "category", "method", "num_input_points", "parts", "joints",
                         "segmentation", "timing_ms"]
    assert obj["num_input_points"] == 5 and len(obj["segmentation"]) == 5
    assert set(obj["parts"][0]) == {"label", "name", "rotation", "translation"}
    assert set(obj["joints"][0]) == {"parent", "child", "type", "pivot", "direction", "state"}
    assert np.asarray(obj["parts"][0]["rotation"]).shape == (3, 3)


@pytest.mark.parametrize("obj", [{}, {"category": "x", "method": "m", "parts": [{"label": 0}],
                                      "joints": [], "segmentation": []}])
def test_malformed_objects_are_bad_input(obj):
    with pytest.raises(BadInputError, match="not a prediction"):
        Prediction.from_dict(obj)
