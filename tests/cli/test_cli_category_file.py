"""A category of the user's own, declared in a file: trained from plain .ply scans, predicted,
calibrated, and round-tripped through its model file, all through the real command line."""

import json

import numpy as np
import open3d as o3d
import pytest

from opalign.categories import BUILTIN, category_from_dict, read_category_file
from opalign.data.io import list_scans, read_scan, write_scan_npz
from opalign.errors import BadInputError

from tests.cli.test_cli_calibrate import TINY, one_error_line

#: A renamed copy of the laptop: its scans serve as the new category's.
HINGE_BOX = {"name": "hinge box", "parts": ["bottom", "top"],
             "joints": [{"parent": "bottom", "child": "top", "type": "revolute", "state_range": [0.35, 2.4],
                         "axis": [1, 0, 0]}],
             "symmetry": "the two slabs look alike"}


@pytest.fixture(scope="module")
def ply_dir(laptop_test_dir, tmp_path_factory):
    """The laptop test scans as plain .ply point clouds: no GT, no category."""
    folder = tmp_path_factory.mktemp("ply")
    for i, path in enumerate(list_scans(str(laptop_test_dir))):
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(read_scan(path).points))
        assert o3d.io.write_point_cloud(str(folder / f"scan{i}.ply"), cloud)
    return folder


@pytest.fixture(scope="module")
def hinge_box_model(ply_dir, tmp_path_factory):
    from tests.cli.conftest import run_cli

    root = tmp_path_factory.mktemp("hinge_box")
    (root / "tiny.json").write_text(json.dumps(TINY))
    (root / "hinge_box.toml").write_text(
        'name = "hinge box"\nparts = ["bottom", "top"]\nsymmetry = "the two slabs look alike"\n'
        '[[joints]]\nparent = "bottom"\nchild = "top"\ntype = "revolute"\nstate_range = [0.35, 2.4]\n'
        'axis = [1, 0, 0]\n')
    out = root / "hinge_box.pt"
    proc = run_cli("train", "--category-file", root / "hinge_box.toml", "--data", ply_dir, "--iterations", "2",
                   "--time-limit", "0", "--config", root / "tiny.json", "--out", out)
    assert proc.returncode == 0, proc.stderr
    return out


def test_the_builtin_categories_are_files_that_read_back_as_they_are():
    for category in BUILTIN.values():
        assert category_from_dict(category.to_dict()) == category


def test_a_json_and_a_toml_file_declare_the_same_category(tmp_path, hinge_box_model):
    (tmp_path / "c.json").write_text(json.dumps(HINGE_BOX))
    declared = read_category_file(tmp_path / "c.json")
    assert declared == read_category_file(hinge_box_model.parent / "hinge_box.toml")
    assert declared.parts == ("bottom", "top") and declared.joints[0].axis == (1.0, 0.0, 0.0)


def test_a_category_of_ones_own_trains_predicts_and_carries_its_category(cli, hinge_box_model, ply_dir, tmp_path):
    # A fresh process knows only the built-in categories: the model file brings its own.
    out = tmp_path / "pred.json"
    proc = cli("predict", ply_dir / "scan0.ply", "--model", hinge_box_model, "--out", out)
    assert proc.returncode == 0, proc.stderr
    pred = json.loads(out.read_text())
    assert pred["category"] == "hinge box"
    # No labelled scan was read: the parts are the network's own.
    assert [p["name"] for p in pred["parts"]] == ["part0", "part1"]
    assert len(pred["segmentation"]) == len(read_scan(str(ply_dir / "scan0.ply")).points)


def test_a_category_of_ones_own_round_trips_through_save_and_load(hinge_box_model, tmp_path):
    from opalign.methods.opalign import OPAlignMethod

    method = OPAlignMethod.load(str(hinge_box_model))
    method.save(str(tmp_path / "again.pt"))
    again = OPAlignMethod.load(str(tmp_path / "again.pt"))
    assert again.category_spec == method.category_spec == category_from_dict(HINGE_BOX)
    points = read_scan(str(next(hinge_box_model.parent.parent.glob("ply*/scan1.ply")))).points
    np.testing.assert_array_equal(again.predict(points).segmentation, method.predict(points).segmentation)


def test_a_few_labelled_scans_of_ones_own_category_calibrate_it(cli, hinge_box_model, laptop_test_dir, tmp_path):
    labelled = tmp_path / "labelled"
    labelled.mkdir()
    for i, path in enumerate(list_scans(str(laptop_test_dir))[:4]):
        with np.load(path) as archive:
            arrays = dict(archive)
        write_scan_npz(labelled / f"scan{i}.npz", {**arrays, "category": np.array("hinge box")})
    out = tmp_path / "calibrated.pt"
    proc = cli("calibrate", "--model", hinge_box_model, "--data", labelled, "--labelled", "4", "--out", out)
    assert proc.returncode == 0, proc.stderr
    pred = tmp_path / "pred.json"
    assert cli("predict", labelled / "scan0.npz", "--model", out, "--out", pred).returncode == 0
    assert [p["name"] for p in json.loads(pred.read_text())["parts"]] == ["bottom", "top"]


BAD = [
    ({**HINGE_BOX, "colour": "red"}, "unknown key 'colour'"),
    ({**HINGE_BOX, "joints": [{**HINGE_BOX["joints"][0], "child": "lid"}]}, "child 'lid' is not one of the parts"),
    ({**HINGE_BOX, "joints": [{**HINGE_BOX["joints"][0], "state_range": [1.0, 0.5]}]}, "state_range must be"),
    ({**HINGE_BOX, "parts": ["a", "b", "c"],
      "joints": [{"parent": "b", "child": "c", "type": "revolute", "state_range": [0, 1]},
                 {"parent": "c", "child": "b", "type": "revolute", "state_range": [0, 1]}]}, "cycle"),
    ({**HINGE_BOX, "joints": [{**HINGE_BOX["joints"][0], "type": "ball"}]}, "revolute or prismatic"),
    ({**HINGE_BOX, "joints": [{**HINGE_BOX["joints"][0], "pivot": [0, 0, 0]}]}, "unknown key 'pivot'"),
    ({**HINGE_BOX, "name": "laptop"}, "built-in category's name cannot be reused"),
]


@pytest.mark.parametrize("declared, problem", BAD, ids=[problem for _, problem in BAD])
def test_a_bad_category_file_gets_one_line_and_exit_2(cli, declared, problem, ply_dir, tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(declared))
    out = tmp_path / "never.pt"
    line = one_error_line(cli("train", "--category-file", path, "--data", ply_dir, "--out", out))
    assert str(path) in line and problem in line, line
    assert not out.exists()


def test_a_category_file_that_is_not_json_or_without_scans_is_refused(cli, tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{parts: [")
    assert "not readable as JSON" in one_error_line(cli("train", "--category-file", path, "--out", tmp_path / "m.pt"))
    path.write_text(json.dumps(HINGE_BOX))
    line = one_error_line(cli("train", "--category-file", path, "--out", tmp_path / "m.pt"))
    assert "generator makes only the built-in categories" in line and "--data" in line
    line = one_error_line(cli("train", "--category", "laptop", "--category-file", path, "--out", tmp_path / "m.pt"))
    assert "give one of --category" in line


def test_a_cycle_is_told_from_a_part_without_a_parent():
    parts = {**HINGE_BOX, "parts": ["a", "b", "c"], "joints": [
        {"parent": "a", "child": "b", "type": "revolute", "state_range": [0, 1]}]}
    with pytest.raises(BadInputError, match="without a parent: c$"):
        category_from_dict(parts)
    with pytest.raises(BadInputError, match="cannot be a joint's child"):
        category_from_dict({**HINGE_BOX, "joints": [{**HINGE_BOX["joints"][0], "parent": "top", "child": "bottom"}]})


def test_info_describes_a_model_and_its_stages(cli, hinge_box_model):
    proc = cli("info", "--model", hinge_box_model)
    assert proc.returncode == 0, proc.stderr
    lines = dict(line.split(":", 1) for line in proc.stdout.splitlines())
    assert lines["category"].strip() == "hinge box: parts bottom, top; joints bottom -> top (revolute)"
    assert lines["calibration"].strip().startswith("0 labelled scans") and "learned frame" in lines["calibration"]
    assert lines["predict stages"].strip() == "network, part offsets, joint axes"
    assert lines["settings"].strip() == "the defaults (docs/settings.md)"
    assert "opalign train --category-file" in lines["made by"]
