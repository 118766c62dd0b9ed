"""The calibration's settings: one record, validated, with how each value was chosen."""

import dataclasses
import json

import pytest

from opalign.calibrate import CalibrationConfig, calibration_config
from opalign.errors import BadInputError
from opalign.train.config import TrainConfig


def test_every_setting_says_how_it_was_chosen_and_is_documented():
    doc = CalibrationConfig.__doc__
    for f in dataclasses.fields(CalibrationConfig):
        assert f.metadata["chosen"], f.name
        assert f.name in doc, f.name


def test_overrides_are_the_fields_that_differ_as_json():
    assert CalibrationConfig().overrides() == {}
    config = calibration_config({"label_biases": [0.0, 0.1], "min_frame_gain_deg": 2, "consensus": "one"})
    assert config.label_biases == (0.0, 0.1)
    assert config.overrides() == {"label_biases": [0.0, 0.1], "min_frame_gain_deg": 2, "consensus": "one"}
    assert calibration_config(json.loads(json.dumps(config.overrides()))) == config


@pytest.mark.parametrize("overrides, message", [
    ({"label_bias": [0.1]}, "unknown fields \\['label_bias'\\]"),
    ({"consensus": "vote"}, "unknown consensus rule 'vote'"),
    ({"label_biases": 0.1}, "label_biases must be a list"),
    ({"label_biases": []}, "label_biases must not be empty"),
    ({"min_second_mode_scans": 2.5}, "min_second_mode_scans must be a int"),
    ({"min_frame_gain_deg": "1"}, "min_frame_gain_deg must be a float"),
    ({"min_frame_gain_deg": True}, "min_frame_gain_deg must be a float"),
    ({"state_trim": -1.0}, "state_trim must be >= 0"),
    ({"classifiers": ["linear", "forest"]}, "unknown forest"),
    ({"cell_shares": [0.0, 0.5]}, "cell_shares must lie in \\(0, 1\\]"),
])
def test_bad_settings_get_one_clear_line(overrides, message):
    with pytest.raises(BadInputError, match=message):
        calibration_config(overrides, "cal.json")


def test_the_training_config_carries_the_calibrations_settings():
    config = TrainConfig("laptop", calibration={"min_frame_gain_deg": 2.0})
    assert calibration_config(config.calibration).min_frame_gain_deg == 2.0
    merged = config.merged(calibration={"state_trim": 4.0})
    assert merged.calibration == {"min_frame_gain_deg": 2.0, "state_trim": 4.0}
    assert TrainConfig.from_dict(config.to_dict()) == config
    # A bad setting fails when the config is made, before any data is generated.
    with pytest.raises(BadInputError, match="training config: calibration: unknown fields"):
        TrainConfig("laptop", calibration={"nope": 1})
    # A config written before the field calibrated with the defaults.
    old = {k: v for k, v in config.to_dict().items() if k != "calibration"}
    assert TrainConfig.from_dict(old).calibration == {}


def test_no_calibration_module_keeps_a_setting_of_its_own():
    """Every number the calibration chooses by is a CalibrationConfig field: no module of
    opalign/calibrate assigns a number, or a tuple of numbers, to a module-level name."""
    import ast
    from pathlib import Path

    import opalign.calibrate

    def numeric(node) -> bool:
        if isinstance(node, ast.UnaryOp):
            return numeric(node.operand)
        if isinstance(node, ast.Tuple):
            return bool(node.elts) and all(numeric(e) for e in node.elts)
        return isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(
            node.value, bool)

    found = []
    for path in Path(opalign.calibrate.__file__).parent.glob("*.py"):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None and numeric(node.value):
                found.append(f"{path.name}:{node.lineno}")
    assert found == []
