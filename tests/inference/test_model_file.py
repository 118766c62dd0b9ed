"""The model file: its schema, the migration of schema-1 files, and its refusals."""

from __future__ import annotations

from importlib.resources import files

import numpy as np
import pytest
import torch

import opalign
from opalign.categories import CATEGORIES
from opalign.checkpoint import load_checkpoint, save_checkpoint
from opalign.errors import BadInputError
from opalign.inference.calibration import NetCalibration
from opalign.inference.model_file import MODEL_KEYS, SCHEMA, load_model_file, migrate, save_model
from opalign.inference.stages import active_stages

SHIPPED = files("opalign") / "models" / "opalign"


#: What a schema-1 calibration (opalign 0.1 and 0.2) could lack: every field added since.
ADDED_SINCE_SCHEMA_1 = ("second_mode", "template", "view_prior", "box_frame", "frames_cross_validated",
                        "state_correction", "drop_strays", "consensus", "labelled_scans", "part_icp",
                        "template_frame", "root_faces", "root_faces_cross_validated", "root_shifts",
                        "root_shifts_cross_validated", "stretches", "stretches_cross_validated")


@pytest.mark.parametrize("category", CATEGORIES)
def test_the_shipped_models_load_and_run_the_default_stages(category):
    model = load_model_file(str(SHIPPED / f"{category}.pt"))
    assert model.category == category and model.calibration.labelled_scans == 20
    assert active_stages(model.calibration) == ["stray filter", "network", "template frame", "part offsets",
                                                "joint axes", "consensus"]


def test_a_schema_1_file_loads_through_the_migration(tmp_path):
    def as_schema_1(data):
        data.pop("schema", None)
        data.pop("category_spec", None)
        data["calibration"] = {k: v for k, v in data["calibration"].items() if k not in ADDED_SINCE_SCHEMA_1}
    model = load_model_file(_resaved(tmp_path, as_schema_1))
    cal = model.calibration
    assert active_stages(cal) == ["network", "part offsets", "joint axes"]
    assert cal.labelled_scans is None and cal.consensus == "one" and not cal.drop_strays
    np.testing.assert_array_equal(cal.parts.R_rec_canon,
                                  load_model_file(str(SHIPPED / "laptop.pt")).calibration.parts.R_rec_canon)


@pytest.mark.parametrize("category", CATEGORIES)
def test_the_shipped_models_are_of_the_current_schema_and_carry_their_category(category):
    data = load_checkpoint(SHIPPED / f"{category}.pt", "model", MODEL_KEYS)
    assert data["schema"] == SCHEMA and data["category_spec"]["name"] == category
    assert data["record"]["opalign_version"] == opalign.__version__


def test_a_model_round_trips_in_the_current_schema(tmp_path):
    model = load_model_file(str(SHIPPED / "laptop.pt"))
    path = tmp_path / "laptop.pt"
    save_model(path, model)
    assert load_checkpoint(path, "model", MODEL_KEYS)["schema"] == SCHEMA
    back = load_model_file(path)
    assert back.calibration.to_dict() == model.calibration.to_dict()
    assert back.record == model.record and (back.num_points, back.seed) == (model.num_points, model.seed)
    mine, theirs = back.net.state_dict(), model.net.state_dict()
    assert mine.keys() == theirs.keys() and all(torch.equal(mine[k], theirs[k]) for k in mine)


def _resaved(tmp_path, change) -> str:
    data = load_checkpoint(SHIPPED / "laptop.pt", "model", MODEL_KEYS)
    data = {k: v for k, v in data.items() if k not in ("format", "version", "kind")}
    change(data)
    path = tmp_path / "changed.pt"
    save_checkpoint(path, "model", data)
    return str(path)


def test_a_current_schema_file_must_hold_every_field(tmp_path):
    def drop_consensus(data):
        data["schema"] = SCHEMA
        data["calibration"] = migrate(data["calibration"], 1)
        del data["calibration"]["consensus"]
    path = _resaved(tmp_path, drop_consensus)
    with pytest.raises(BadInputError, match="no 'consensus'") as err:
        load_model_file(path)
    assert err.value.path == path


def test_an_unknown_schema_is_refused_by_name(tmp_path):
    path = _resaved(tmp_path, lambda data: data.update(schema=SCHEMA + 1))
    with pytest.raises(BadInputError, match=f"schema {SCHEMA + 1}, this opalign reads 1 to {SCHEMA}"):
        load_model_file(path)


def test_the_migration_gives_a_schema_1_calibration_what_its_model_did_without_the_fields():
    minimal = {k: v for k, v in load_model_file(str(SHIPPED / "drawer.pt")).calibration.to_dict().items()
               if k in ("parts", "net_labels", "joint_source", "axes_canon", "pivots_canon", "direction_error_deg")}
    cal = NetCalibration.from_dict(migrate(minimal, 1), CATEGORIES["drawer"])
    assert active_stages(cal) == ["network", "part offsets", "joint axes"]
    assert cal.labelled_scans is None and cal.consensus == "one"
    with pytest.raises(BadInputError, match="no 'second_mode'"):
        NetCalibration.from_dict(minimal, CATEGORIES["drawer"])
